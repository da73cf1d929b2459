"""The house has floors: no core module imports one above it (docs/architecture.md)."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "rollid"

# floor of each core module (higher = above); same floor: may not import each other
FLOORS = {
    "policy": 0, "record": 0, "model": 1, "lti": 0, "result": 2, "signals": 1, "frames": 2,
    "fits": 3, "preprocess": 4, "identifiability": 4, "conventions": 4, "offline": 4,
    "roll_angle": 5, "identify": 6,
}


def _imports(mod: str) -> set[str]:
    tree = ast.parse((SRC / f"{mod}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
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
            assert dep in ("estimators", "road", "observer_k", "uncertainty"), \
                f"{mod} imports {dep}"
            assert mod in ("identify", "offline"), f"{mod} imports {dep}"
