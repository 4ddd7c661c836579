"""The project as a user installs it: the package list of ``pyproject.toml`` matches the tree, and a
built wheel, installed into a fresh venv, runs ``reskill train`` (the recipes and their yamls come with it)."""

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_list_names_every_package_of_the_tree():
    """``[tool.setuptools] packages`` is written out (``reskill_rl.recipes`` lives in ``recipes/``,
    which package discovery cannot map): a new subpackage must be added there, or a wheel lacks it."""
    settings = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {".".join(path.parent.relative_to(ROOT).parts) for path in (ROOT / "reskill_rl").rglob("__init__.py")} | {
        "reskill_rl.recipes"
    }
    assert set(settings["packages"]) == on_disk
    assert settings["package-dir"] == {"reskill_rl.recipes": "recipes"}


def test_a_wheel_in_a_fresh_venv_trains_reskill_from_its_own_recipe(tmp_path):
    """``pip wheel`` of the checkout, installed with ``--no-deps`` into a new venv that sees this
    one's dependencies (a ``.pth`` line: no download, and not this checkout's editable install),
    then a tiny ``reskill train`` run from outside the checkout: the recipe, its yaml and the shipped
    skills must all come from the wheel."""
    source = tmp_path / "source"  # a copy: a build in the checkout would leave build/ there
    for folder in ("reskill_rl", "recipes"):
        shutil.copytree(ROOT / folder, source / folder, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(source),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("reskill_rl-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    fresh_site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(fresh_site, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)], check=True)

    work = tmp_path / "elsewhere"
    work.mkdir()
    (work / "tiny.yaml").write_text(
        "env_steps: 200\nnum_envs: 2\nskills_per_batch: 20\nworkers: 1\neval_every: 200\neval_episodes: 1\n"
        "final_eval_episodes: 2\ncheckpoint_every: 200\nenv: {horizon: 50}\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")} | {"OMP_NUM_THREADS": "1"}
    where = subprocess.run(
        [
            str(python),
            "-c",
            "import reskill_rl.recipes.reskill as r, reskill_rl.training.config as c; "
            "print(r.__file__); print(c.CONFIGS_DIR)",
        ],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert all(path.startswith(fresh_site) for path in where), where
    result = subprocess.run(
        [str(venv / "bin" / "reskill"), "train", "--task", "slippery_push", "--config", "tiny.yaml", "--out", "run"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert (work / "run" / "summary.json").is_file() and (work / "run" / "metrics.csv").read_text().count("\n") == 3
