"""The layers of ``docs/design.md``, checked on the code: every import runs down, and only the CLI's
dispatcher (``reskill_rl/cli/recipes.py``) names the recipes, which it imports by name at run time."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLOORS = {
    "keys": 0,
    "files": 0,
    "ray_backend": 0,
    "sweep": 0,  # Ray Tune's trials of reskill train processes: a trial's process loads no torch (cli/sweep.py)
    "deploy": 0,  # the exported policy's runner: nothing of reskill_rl below it to import (docs/deploy.md)
    "folder_lock": 1,
    "envs": 2,
    "modules": 2,
    "controllers": 3,
    "objectives": 3,
    "shipped": 3,
    "reskill_rl": 3,  # the package's __init__: registers the envs
    "data": 4,
    "agent": 5,
    "training": 6,
    "analysis": 7,
    "bench": 7,
    "cli": 8,
    "recipes": 9,
}
"""Room (a subpackage or top-level module of ``reskill_rl``, or the top-level ``recipes/``) ->
floor: a room imports only rooms on lower floors (docs/design.md draws the same table)."""


def room_of_file(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[0] == "recipes":
        return "recipes"
    return "reskill_rl" if parts[1] == "__init__" else parts[1]


def room_of_module(name: str) -> str | None:
    parts = name.split(".")
    if parts[0] != "reskill_rl":
        return None
    return "reskill_rl" if len(parts) == 1 else parts[1]


def imports(source: str) -> set[str]:
    """Every ``reskill_rl`` module the Python ``source`` imports, function-level imports included;
    ``from reskill_rl import keys`` counts as ``reskill_rl.keys``."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "reskill_rl":
                found |= {f"reskill_rl.{alias.name}" for alias in node.names}
            else:
                found.add(node.module)
    return {name for name in found if name.startswith("reskill_rl")}


def violations(here: str, names: set[str], label: str) -> list[str]:
    """``label imports module`` for every name of ``names`` that is not in a lower room than ``here``."""
    problems = []
    for name in sorted(names):
        there = room_of_module(name)
        if there == here:
            continue
        if there not in FLOORS:
            problems.append(f"{label} imports {name}: a room not in FLOORS")
        elif FLOORS[there] >= FLOORS[here]:
            problems.append(f"{label} ({here}, floor {FLOORS[here]}) imports {name} ({there}, floor {FLOORS[there]})")
    return problems


SOURCES = sorted((ROOT / "reskill_rl").rglob("*.py")) + sorted((ROOT / "recipes").rglob("*.py"))


def test_every_room_has_a_floor():
    rooms = {room_of_file(path) for path in SOURCES}
    assert rooms <= set(FLOORS), sorted(rooms - set(FLOORS))


def test_every_import_runs_down_a_floor():
    problems = [
        problem
        for path in SOURCES
        for problem in violations(room_of_file(path), imports(path.read_text()), str(path.relative_to(ROOT)))
    ]
    assert problems == []


def test_the_check_catches_an_import_that_runs_up():
    (problem,) = violations("envs", imports("from reskill_rl.training.runs import RunFolder\n"), "probe.py")
    assert problem == "probe.py (envs, floor 2) imports reskill_rl.training.runs (training, floor 6)"
    assert violations("training", imports("from reskill_rl import keys\nimport torch\n"), "ok.py") == []


def test_only_the_dispatcher_names_the_recipes():
    """No module of the package imports a recipe; the dispatcher loads them by name
    (``importlib``), so a static import anywhere else is a layer broken."""
    importers = [
        str(path.relative_to(ROOT))
        for path in (ROOT / "reskill_rl").rglob("*.py")
        if any(name.startswith("reskill_rl.recipes") for name in imports(path.read_text()))
    ]
    assert importers == []
    assert 'f"reskill_rl.recipes.' in (ROOT / "reskill_rl" / "cli" / "recipes.py").read_text()
