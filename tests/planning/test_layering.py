"""The planning package's layers: base <- backends <- rewards <- algorithms <- factory, no circle."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import sitcom_gym.planning

PACKAGE = Path(sitcom_gym.planning.__file__).parent
# Each module's layer; a module may import (at its top or inside a function) only modules of
# lower layers, or of its own layer where noted in ALSO.
LAYERS = {"base": 0, "snapshots": 1, "envsim": 1, "imagined": 1, "rewards": 2, "reward_model": 2, "perceived": 2,
          "reward_ranker": 2, "policy_guided": 3, "trajopt": 3, "factory": 4}
ALSO = {("envsim", "snapshots"), ("rewards", "reward_model"), ("rewards", "reward_ranker"),
        ("reward_ranker", "perceived"), ("trajopt", "policy_guided")}


def _planning_imports(path: Path) -> set[str]:
    """The planning modules a file imports anywhere in it (lazy imports inside functions included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 and node.module:
                found.add(node.module.split(".")[0])
            elif node.level == 1:
                found.update(alias.name for alias in node.names)
            elif node.module and node.module.startswith("sitcom_gym.planning."):
                found.add(node.module.split(".")[2])
        elif isinstance(node, ast.Import):
            found.update(a.name.split(".")[2] for a in node.names if a.name.startswith("sitcom_gym.planning."))
    return found


def _graph() -> dict[str, set[str]]:
    return {p.stem: _planning_imports(p) for p in PACKAGE.glob("*.py") if p.stem != "__init__"}


def test_every_planning_module_has_a_layer():
    assert set(_graph()) == set(LAYERS)


def test_imports_point_down_the_layers_only():
    wrong = [(module, target) for module, targets in _graph().items() for target in targets
             if not (LAYERS[target] < LAYERS[module] or (module, target) in ALSO)]
    assert wrong == []


def _circle(graph: dict[str, set[str]]) -> list[str] | None:
    """An import circle of ``graph`` (module -> modules it imports), or ``None``."""
    done, path = set(), []

    def visit(module):
        if module in path:
            return path[path.index(module):] + [module]
        if module in done:
            return None
        path.append(module)
        for target in sorted(graph.get(module, ())):
            found = visit(target)
            if found:
                return found
        path.pop()
        done.add(module)
        return None

    return next((c for c in map(visit, sorted(graph)) if c), None)


def test_the_module_graph_has_no_circle():
    assert _circle(_graph()) is None
    # the circle issue 41 found (envsim -> policy_guided -> rewards -> envsim) would be caught
    old = {**_graph(), "envsim": {"policy_guided"}, "policy_guided": {"rewards"}, "rewards": {"envsim"}}
    assert _circle(old) == ["envsim", "policy_guided", "rewards", "envsim"]


@pytest.mark.parametrize("module", sorted(LAYERS))
def test_each_module_imports_alone_in_a_fresh_interpreter(module):
    result = subprocess.run([sys.executable, "-c", f"import sitcom_gym.planning.{module}"], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
