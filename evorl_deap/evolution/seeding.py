"""Seeds for every evaluation, derived from (run seed, generation, index).

Deriving each evaluation's seed from its coordinates, not from a shared stream, is what makes a
run independent of the map that executes it: serial, process pool and Ray give one logbook.
"""

from __future__ import annotations

import numpy as np

__all__ = ["derive_seed"]


def derive_seed(*coords: int) -> int:
    """A 63-bit seed from integer coordinates, e.g. ``derive_seed(run_seed, gen, index)``.

    :param coords: non-negative integers; the same coordinates always give the same seed.
    """
    for c in coords:
        if int(c) != c or c < 0:
            raise ValueError(f"seed coordinates must be non-negative integers; got {coords!r}")
    state = np.random.SeedSequence([int(c) for c in coords]).generate_state(2, dtype=np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1]))
