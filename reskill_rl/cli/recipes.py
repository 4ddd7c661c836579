"""Which recipe runs: the algorithms of ``reskill train --algo`` and recipe files given by path (``--recipe``).

A recipe is a module with ``Config`` (a subclass of
:class:`~reskill_rl.training.config.RecipeConfig`) and ``train(config, out, *, resume,
logger, progress_bar, missing_replay_buffer) -> summary``. The built-in ones are the package
``reskill_rl.recipes``, the top-level ``recipes/`` of a checkout. This module is the only place of
the package that imports a recipe (``docs/design.md``): everything else gets what it needs from a
recipe through the CLI, as arguments.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

ALGOS: dict[str, tuple[str, dict[str, Any]]] = {
    "reskill": ("reskill", {}),
    "reskill_no_residual": ("reskill", {"residual": False}),
    "reskill_no_prior": ("reskill", {"prior": False}),
    "ppo": ("ppo", {}),
    "sac": ("sac", {}),
    "spirl": ("spirl", {}),
    "behaviour_prior": ("behaviour_prior", {}),
    "hac": ("hac", {}),
}
"""Algorithm name -> (its module in ``reskill_rl.recipes``, the settings the name fixes)."""
_LOADED: dict[str, ModuleType] = {}
"""Recipe files loaded in this process (:func:`load_recipe`), by their ``Config.ALGO``."""


def recipe(algo: str) -> ModuleType:
    """The recipe module of ``algo`` (a key of :data:`ALGOS`)."""
    if algo not in ALGOS:
        raise ValueError(
            f"unknown algorithm {algo!r}; algorithms: {', '.join(ALGOS)} (or a recipe file: --recipe PATH)"
        )
    return importlib.import_module(f"reskill_rl.recipes.{ALGOS[algo][0]}")


def load_recipe(path: str | Path) -> ModuleType:
    """The recipe file ``path`` as a module (``reskill train --recipe``); ``ValueError`` naming what
    it lacks when it is not a recipe."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recipe file {path}")
    name = f"reskill_user_recipe_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"{path} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look the module up by name
    spec.loader.exec_module(module)
    from reskill_rl.training.config import RecipeConfig

    config = getattr(module, "Config", None)
    if not (isinstance(config, type) and issubclass(config, RecipeConfig)) or not callable(getattr(module, "train", 0)):
        raise ValueError(f"{path} is not a recipe: it needs `Config` (a RecipeConfig subclass) and `train`")
    if not config.ALGO:
        raise ValueError(f"{path}: its Config sets no ALGO (the name its runs are filed under)")
    if config.ALGO in ALGOS:
        raise ValueError(
            f"{path}: its Config.ALGO {config.ALGO!r} is a built-in algorithm's; give it a name of its own"
        )
    _LOADED[config.ALGO] = module
    return module


def config_for(
    algo: str, task: str, overlays: tuple[str | Path, ...] = (), *, module: ModuleType | None = None, **overrides: Any
):
    """``algo``'s config for ``task`` (or the config of the recipe ``module`` given by path): its
    shipped yamls, the ``overlays``, the settings the name fixes (``reskill_no_prior``: ``prior:
    false``), then ``overrides``; ``ValueError`` naming the settings the recipe does not have."""
    if module is not None:
        return module.Config.for_task(task, overlays=overlays, **overrides)
    return recipe(algo).Config.for_task(task, overlays=overlays, **{**ALGOS[algo][1], **overrides})


def config_from_run(run_dir: str | Path, env_steps: int | None = None, module: ModuleType | None = None):
    """The config of the run in ``run_dir`` (its ``config.json``), with ``env_steps`` if given; its
    recipe is the config's ``algo`` (a ReSkill run written before configs named it: ``reskill``) or
    the recipe ``module`` given by path (or loaded before, :func:`load_recipe`)."""
    from reskill_rl.training.runs import CONFIG

    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise FileNotFoundError(
            f"nothing to resume in {run_dir}: no {CONFIG}; start a run there with "
            f"`reskill train --task TASK --out {run_dir}`"
        )
    try:
        values = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(
            f"{path} is not valid JSON ({error}); start a new run with `reskill train --task TASK --out NEWDIR`"
        ) from error
    if env_steps is not None:
        values["env_steps"] = env_steps
    algo = values.get("algo", "reskill")
    module = module or _LOADED.get(algo)
    if module is None:
        if algo not in ALGOS:
            raise ValueError(
                f"{run_dir} was made by the recipe {algo!r}, not a built-in algorithm: "
                f"give its file, `reskill train --resume {run_dir} --recipe PATH`"
            )
        module = recipe(algo)
    elif algo != module.Config.ALGO:
        raise ValueError(f"{run_dir} was made by the recipe {algo!r}; the file given is {module.Config.ALGO!r}")
    return module.Config.from_dict(values, source=str(path))


def train(
    config,
    out: str | Path,
    *,
    module: ModuleType | None = None,
    resume: bool = False,
    logger: str = "csv",
    progress_bar: bool = True,
    missing_replay_buffer: str = "refuse",
    device: str = "cpu",
) -> dict[str, Any]:
    """Train ``config`` with its recipe (``module``, else the built-in of ``config.algo``) into the
    run folder ``out``; returns its summary. ``missing_replay_buffer`` (``"refuse"`` or ``"empty"``,
    :class:`~reskill_rl.training.runs.RunFolder`) is for off-policy recipes (``Config.REPLAY_BUFFER``),
    ``device`` other than the CPU for those whose learner takes one (``Config.LEARNER_DEVICE``)."""
    if missing_replay_buffer != "refuse" and not config.REPLAY_BUFFER:
        off_policy = ", ".join(name for name in ALGOS if recipe(name).Config.REPLAY_BUFFER)
        raise ValueError(f"{config.algo} keeps no replay buffer: missing_replay_buffer is for {off_policy}")
    if device != "cpu" and not config.LEARNER_DEVICE:
        accelerated = ", ".join(name for name in ALGOS if recipe(name).Config.LEARNER_DEVICE)
        raise ValueError(
            f"--device is for {accelerated} and train-skills so far; {config.algo}'s learner runs on the CPU"
        )
    options = {"missing_replay_buffer": missing_replay_buffer} if config.REPLAY_BUFFER else {}
    options.update({"device": device} if config.LEARNER_DEVICE else {})
    module = module or recipe(config.algo)
    return module.train(config, out, resume=resume, logger=logger, progress_bar=progress_bar, **options)
