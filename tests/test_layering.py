"""The package's layering rules, checked on the source with ``ast``.

* No private name (or private module) of one package of ``evorl_deap`` is imported by another:
  ``evorl_deap/<pkg>/...`` may import ``_name`` from ``evorl_deap.<pkg>...`` only; tests,
  benchmarks and examples are never the same package. ruff's ``PLC2701`` catches the imports
  from outside the library; this test also catches those between its subpackages.
* No module of ``evorl_deap/`` is over :data:`MAX_MODULE_LINES` lines, no function over
  :data:`MAX_FUNCTION_LINES`. Today's offenders are listed as known debt: the lists may only
  shrink (a new offender fails, and so does a listed one that is now within the limits).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TREES = ("evorl_deap", "tests", "benchmarks", "examples")
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80

#: Private imports across packages still to remove: ``(importing file, module.name)``.
PRIVATE_IMPORT_DEBT: set[tuple[str, str]] = set()

#: Modules of ``evorl_deap/`` over :data:`MAX_MODULE_LINES` lines (issue 13).
LONG_MODULE_DEBT: set[str] = set()

#: Functions of ``evorl_deap/`` over :data:`MAX_FUNCTION_LINES` lines, as ``file:qualname``.
LONG_FUNCTION_DEBT: set[str] = set()


def _sources(*trees: str) -> list[Path]:
    return sorted(p for t in trees for p in (ROOT / t).rglob("*.py"))


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def owner(rel: str) -> str | None:
    """The package a file belongs to: ``evorl_deap.<pkg>`` for a subpackage's files,
    ``evorl_deap`` for the top-level modules, ``None`` outside the library."""
    parts = rel.split("/")
    if parts[0] != "evorl_deap":
        return None
    return "evorl_deap" if len(parts) == 2 else f"evorl_deap.{parts[1]}"


def _package_of(module: str) -> str:
    """``evorl_deap.<pkg>`` for a subpackage or a module in one, else ``evorl_deap``."""
    parts = module.split(".")
    if len(parts) > 2 or (ROOT.joinpath(*parts) / "__init__.py").exists():
        return ".".join(parts[:2])
    return parts[0]


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(rel: str, source: str) -> list[str]:
    """``module.name`` for each private name or module of another package that ``source``
    (the file ``rel``) imports from ``evorl_deap``."""
    mine = owner(rel)
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            targets = [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [tuple(a.name.rsplit(".", 1)) for a in node.names if "." in a.name]
        else:
            continue
        for module, name in targets:
            parts = module.split(".")
            if parts[0] != "evorl_deap" or _package_of(module) == mine:
                continue
            if _private(name) or any(_private(p) for p in parts):
                found.append(f"{module}.{name}")
    return found


@pytest.mark.parametrize(("rel", "source", "expected"), [
    ("tests/x.py", "from evorl_deap.evolution.loop import _chunks, same_agent", ["_chunks"]),
    ("benchmarks/x.py", "from evorl_deap.evolution import evaluate_generation", []),
    ("evorl_deap/evolution/x.py", "from evorl_deap.evolution.evaluate import _evaluate", []),
    ("evorl_deap/evolution/x.py", "from evorl_deap.learners.base import _lr", ["_lr"]),
    ("evorl_deap/cli/run.py", "from evorl_deap.evolution.loop import _stable_repr",
     ["_stable_repr"]),
    ("evorl_deap/algorithms.py", "from evorl_deap.version import _x", []),  # both top level
    ("evorl_deap/cli/run.py", "from evorl_deap.cli.options import _value", []),
    ("tests/x.py", "from evorl_deap.learners._torch import forward_np", ["forward_np"]),
    ("tests/x.py", "import evorl_deap.learners._torch", ["_torch"]),
    ("tests/x.py", "from evorl_deap import __version__", []),
    ("tests/bt/x.py", "from .test_compile import _helper", []),  # not the library
    ("examples/x.py", "def f():\n    from evorl_deap.bt.nodes import _fn\n", ["_fn"]),
])
def test_the_private_import_rule(rel, source, expected):
    assert [f.rsplit(".", 1)[1] for f in private_imports(rel, source)] == expected


def test_no_private_name_is_imported_across_packages():
    found = {(_rel(p), f) for p in _sources(*TREES) for f in private_imports(_rel(p),
                                                                             p.read_text())}
    assert sorted(found - PRIVATE_IMPORT_DEBT) == [], "private names imported across packages"
    assert sorted(PRIVATE_IMPORT_DEBT - found) == [], "fixed: remove from PRIVATE_IMPORT_DEBT"


def long_functions(rel: str, source: str, limit: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    """``file:qualname -> lines`` (``def`` line to last line) of functions over ``limit``."""
    out = {}

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = child.end_lineno - child.lineno + 1
                if lines > limit:
                    out[f"{rel}:{prefix}{child.name}"] = lines
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return out


def test_long_functions_are_found_with_their_qualified_names():
    body = "\n".join(f"        x{i} = {i}" for i in range(4))
    source = (f"class A:\n    def m(self):\n{body}\n\n"
              f"def f():\n    def inner():\n{body}\n    return inner\n")
    assert long_functions("m.py", source, limit=3) == {
        "m.py:A.m": 5, "m.py:f": 7, "m.py:f.inner": 5}
    assert long_functions("m.py", source, limit=7) == {}


def _over_limits() -> tuple[dict[str, int], dict[str, int]]:
    modules, functions = {}, {}
    for path in _sources("evorl_deap"):
        source = path.read_text()
        if (n := len(source.splitlines())) > MAX_MODULE_LINES:
            modules[_rel(path)] = n
        functions.update(long_functions(_rel(path), source))
    return modules, functions


def test_no_new_module_or_function_over_the_line_limits():
    modules, functions = _over_limits()
    assert {m: n for m, n in modules.items() if m not in LONG_MODULE_DEBT} == {}, \
        f"modules over {MAX_MODULE_LINES} lines: split them"
    assert {f: n for f, n in functions.items() if f not in LONG_FUNCTION_DEBT} == {}, \
        f"functions over {MAX_FUNCTION_LINES} lines: split them"


def test_the_known_debt_lists_only_shrink():
    modules, functions = _over_limits()
    assert sorted(LONG_MODULE_DEBT - modules.keys()) == [], \
        "within the limit now (or gone): remove from LONG_MODULE_DEBT"
    assert sorted(LONG_FUNCTION_DEBT - functions.keys()) == [], \
        "within the limit now (or gone): remove from LONG_FUNCTION_DEBT"
