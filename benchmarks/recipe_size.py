"""How much a reader reads to follow a recipe end to end: the recipe file and what it calls in the package.

    python benchmarks/recipe_size.py                      # every recipe of recipes/
    python benchmarks/recipe_size.py recipes/reskill.py   # one, with the names it reaches

For each ``from reskill_rl.X import a, b`` of the recipe (``reskill_rl.keys``, key names only, left
out), it counts the lines of the definitions imported and of the module-level definitions they use
in turn, within that module (a private helper, a constant and the docstring under it): the code the
loop runs there, not the rest of the file. Classes count whole, methods and docstrings included.
What those definitions import from other modules (TorchRL, the networks, the env) is not followed:
that is the library the recipe builds on, as TorchRL's own modules are for its
``sota-implementations``. Issue 38's target for ReSkill: at most 5 files and 900 lines.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LEFT_OUT = {"reskill_rl", "reskill_rl.keys"}


def _definitions(tree: ast.Module) -> dict[str, tuple[ast.AST, int, int]]:
    """Each module-level name's definition and its line span (a constant with the docstring under it)."""
    spans: dict[str, tuple[ast.AST, int, int]] = {}
    for index, node in enumerate(tree.body):
        start = min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", []))])
        end = node.end_lineno
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            spans[node.name] = (node, start, end)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            following = tree.body[index + 1] if index + 1 < len(tree.body) else None
            if isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant):
                end = following.end_lineno
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for name in ast.walk(target):
                    if isinstance(name, ast.Name):
                        spans[name.id] = (node, start, end)
    return spans


def reached(path: Path, names: list[str]) -> tuple[list[str], int]:
    """The module-level names of ``path`` that ``names`` use, transitively, and their lines."""
    spans = _definitions(ast.parse(path.read_text()))
    seen: set[str] = set()
    todo = [name for name in names if name in spans]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        todo += [n.id for n in ast.walk(spans[name][0]) if isinstance(n, ast.Name) and n.id in spans]
    lines = {line for name in seen for line in range(spans[name][1], spans[name][2] + 1)}
    return sorted(seen), len(lines)


def recipe_size(recipe: Path) -> dict:
    """``{"recipe": lines, "modules": {module: (names, lines, file lines)}, "files", "lines"}``."""
    tree = ast.parse(recipe.read_text())
    modules: dict[str, tuple[list[str], int, int]] = {}
    for node in tree.body:
        if (
            isinstance(node, ast.ImportFrom)
            and (node.module or "").startswith("reskill_rl")
            and node.module not in LEFT_OUT
        ):
            path = Path(importlib.util.find_spec(node.module).origin)
            names, lines = reached(path, [alias.name for alias in node.names])
            modules[node.module] = (names, lines, len(path.read_text().splitlines()))
    own = len(recipe.read_text().splitlines())
    return {
        "recipe": own,
        "modules": modules,
        "files": 1 + len(modules),
        "lines": own + sum(lines for _, lines, _ in modules.values()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("recipes", nargs="*", type=Path)
    args = parser.parse_args()
    recipes = args.recipes or sorted(p for p in (REPO / "recipes").glob("*.py") if p.name != "__init__.py")
    print(f"{'recipe':<24} {'own':>5} {'files':>5} {'lines':>6}")
    for recipe in recipes:
        size = recipe_size(recipe)
        print(f"{recipe.name:<24} {size['recipe']:>5} {size['files']:>5} {size['lines']:>6}")
        if args.recipes:
            for module, (names, lines, whole) in size["modules"].items():
                print(f"    {module}: {lines} of its {whole} lines: {', '.join(names)}")


if __name__ == "__main__":
    main()
