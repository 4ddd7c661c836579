"""The code's style: ``ruff check`` and ``ruff format --check`` pass on the whole repository, with the
settings of ``pyproject.toml`` ([tool.ruff]), ruff pinned in the dev extra so every machine reads the
same rules; and the recipes stay short enough to read end to end (benchmarks/recipe_size.py)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def ruff_command() -> list[str] | None:
    """The ruff installed with this interpreter: the executable next to ``sys.executable`` (a venv's
    ``bin/``), else ``python -m ruff``; ``None`` when neither is there."""
    executable = Path(sys.executable).parent / ("ruff.exe" if os.name == "nt" else "ruff")
    if executable.is_file():
        return [str(executable)]
    if importlib.util.find_spec("ruff") is not None:
        return [sys.executable, "-m", "ruff"]
    return None


RUFF = ruff_command()
needs_ruff = pytest.mark.skipif(RUFF is None, reason='ruff is not installed: pip install -e ".[dev]"')


def ruff(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*RUFF, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


@needs_ruff
def test_ruff_check_passes():
    result = ruff("check", "--output-format", "concise", "--no-fix", ".")
    assert result.returncode == 0, f"ruff check . found problems:\n{result.stdout}{result.stderr}"


@needs_ruff
def test_ruff_format_leaves_every_file_as_it_is():
    result = ruff("format", "--check", "--diff", ".")
    message = "ruff format --check .: these files are not formatted (run `ruff format FILE`):"
    assert result.returncode == 0, f"{message}\n{result.stdout}{result.stderr}"


def _recipe_size():
    spec = importlib.util.spec_from_file_location("recipe_size", ROOT / "benchmarks" / "recipe_size.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_reskill_reads_end_to_end_in_five_files_and_900_lines():
    """Issue 38's target, kept: the ReSkill recipe plus the definitions its loop reaches in the
    package (benchmarks/recipe_size.py) fit 5 files and 900 lines; every recipe file 300 lines."""
    sizes = _recipe_size()
    reskill = sizes.recipe_size(ROOT / "recipes" / "reskill.py")
    assert reskill["files"] <= 5 and reskill["lines"] <= 900, reskill
    for recipe in sorted((ROOT / "recipes").glob("*.py")):
        assert len(recipe.read_text().splitlines()) <= 300, recipe.name


def test_the_size_counts_what_a_recipe_reaches_and_nothing_else(tmp_path):
    """A definition the imported one uses is counted (with a constant's docstring); an unused one is not."""
    sizes = _recipe_size()
    module = tmp_path / "module.py"
    module.write_text('LIMIT = 3\n"""Doc."""\n\n\ndef used():\n    return LIMIT\n\n\ndef unused():\n    return 0\n')
    names, lines = sizes.reached(module, ["used"])
    assert names == ["LIMIT", "used"] and lines == 4
