"""The house has floors: no core module imports one above it (docs/architecture.md)."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "rollid"

# floor of each core module (higher = above); same floor: may not import each other
FLOORS = {
    "errors": -1, "policy": 0, "record": 0, "model": 1, "lti": 0, "result": 2, "signals": 1,
    "frames": 2,
    "fits": 3, "preprocess": 4, "identifiability": 4, "conventions": 4, "offline": 4,
    "roll_angle": 5, "identify": 6, "stream": 1, "scores": 3,
}


def _imports(mod: str) -> set[str]:
    tree = ast.parse((SRC / f"{mod}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module and node.module.startswith("estimators._kernels"):
                out.add("estimators._kernels")     # compiled loops only, no estimator
            elif node.module:
                out.add(node.module.split(".")[0])
            else:
                out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and \
                node.module.startswith("rollid."):
            out.add(node.module.split(".")[1])
    return out


@pytest.mark.parametrize("mod", sorted(FLOORS))
def test_no_module_imports_one_above_or_beside_it(mod):
    for dep in _imports(mod):
        if dep in FLOORS:
            assert FLOORS[dep] < FLOORS[mod], f"{mod} (floor {FLOORS[mod]}) imports {dep} " \
                f"(floor {FLOORS[dep]})"
        else:
            # outside these floors only identify reaches: the estimators and the road step
            # sit between it and the ground floor; nothing imports io, sim, report or cli
            assert dep in ("estimators", "estimators._kernels", "road", "observer_k",
                           "uncertainty"), f"{mod} imports {dep}"
            if dep == "estimators._kernels" and mod == "fits":
                # the output-error fit of the model check simulates with Method 3's exact
                # sensitivity recursion (a compiled loop of arrays, no estimator class)
                continue
            assert mod in ("identify", "offline"), f"{mod} imports {dep}"


def _absolute_imports(source: str, module: str) -> set[str]:
    """Every module that ``source`` (the text of ``module``, e.g. "rollid.io.units")
    imports, at the top or late inside a function, as absolute names."""
    package = module.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                mod = ".".join([*base, *([node.module] if node.module else [])])
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


def _imports_cli(source: str, module: str) -> list[str]:
    return sorted(m for m in _absolute_imports(source, module)
                  if m == "rollid.cli" or m.startswith("rollid.cli."))


def test_nothing_outside_the_cli_imports_it():
    # The CLI is the top floor: the library (batch, io, report, live, sim, the core) never
    # reaches up into it, not even late inside a function. Only the entry point
    # ``python -m rollid`` (``__main__``) starts it.
    offenders = {}
    n = 0
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        if rel.parts[1] == "cli" or rel.name == "__main__":
            continue
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        # a package's __init__ resolves its relative imports against itself
        module = ".".join([*parts, "__init__"] if rel.name == "__init__" else parts)
        n += 1
        if found := _imports_cli(path.read_text(), module):
            offenders[str(path.relative_to(SRC))] = found
    assert n > 40
    assert offenders == {}


@pytest.mark.parametrize(("module", "source"), [
    ("rollid.batch", "def f():\n    from .cli.identify import apply_flips\n"),
    ("rollid.io.orientation", "from ..cli import printable\n"),
    ("rollid.report.html", "from .. import cli\n"),
    ("rollid.live.__init__", "from ..cli._common import identifier\n"),
    ("rollid.sim.run", "import rollid.cli.identify\n"),
])
def test_the_cli_check_sees_every_way_in(module, source):
    # the check above can fail: each of these reaches the CLI
    assert _imports_cli(source, module)
    assert not _imports_cli("from .cli_like import x\nfrom . import clinic\n", module)
