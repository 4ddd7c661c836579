"""The code's style: ``ruff check`` and ``ruff format --check`` pass on the whole repository, with the
settings of ``pyproject.toml`` ([tool.ruff]). Ruff is pinned in the dev extra, so every machine
reads the same rules."""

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
