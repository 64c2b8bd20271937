"""The hostile inputs the safety tests feed in: code-running tree text and pickles."""

from __future__ import annotations

import hashlib
import pickle


def tree_payload(sentinel) -> str:
    """The issue's payload class: one token without spaces, brackets or commas that rebinds a
    name in ``deap.gp`` to ``exec`` and carries its code (creating ``sentinel``) as ``\\x``
    escapes. DEAP's ``PrimitiveTree.from_string`` runs it."""
    code = f"open({str(sentinel)!r},'w').write('ran')"
    escaped = "".join(f"\\x{ord(c):02x}" for c in code)
    return f"['{escaped}'for[sys.modules['deap.gp'].type]in[[exec]]][0]"


class Payload:
    """Unpickling this creates ``path``: the proof that code ran."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def forge_checkpoint(path, body_object, digest="d", version=2, mac=b"0" * 64) -> None:
    """A checkpoint as an attacker writes it from the public code: magic, fingerprint and an
    honest SHA-256 of the pickle, but no key."""
    body = pickle.dumps(body_object)
    lines = [f"EVORL-DEAP-CHECKPOINT {version}".encode(), digest.encode(),
             hashlib.sha256(body).hexdigest().encode()]
    if version == 2:
        lines.append(mac)
    path.write_bytes(b"\n".join(lines) + b"\n" + body)
