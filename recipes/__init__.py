"""Training recipes, one per algorithm: ``reskill train --algo NAME --task TASK`` picks one.

Each recipe is a module of this package, so the command works from any install: its file reads
as the algorithm's composition (env, modules, collector or replay buffer, losses, loop) and
defines ``Config`` (a dataclass of its settings, with ``for_task``, ``from_dict``, ``to_dict``)
and ``train(config, out, *, resume, logger, progress_bar) -> summary``. Its settings are yamls
beside it: ``<task>.yaml`` for ReSkill, ``<algo>.yaml`` for the others. What recipes share (run
folder, evaluation schedule, checkpoints, resume, summary) is :mod:`reskill_rl.training.runs`.
``python -m reskill_rl.recipes.<module> ARGS`` is ``reskill train --algo <algo> ARGS``.
"""

from __future__ import annotations

import importlib
import inspect
import json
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
"""Algorithm name -> (its recipe module in this package, the settings the name fixes)."""


def recipe(algo: str) -> ModuleType:
    """The recipe module of ``algo`` (a key of :data:`ALGOS`)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; algorithms: {', '.join(ALGOS)}")
    return importlib.import_module(f"{__name__}.{ALGOS[algo][0]}")


def config_for(algo: str, task: str, overlays: tuple[str | Path, ...] = (), **overrides: Any):
    """``algo``'s config for ``task``: its shipped yaml, the ``overlays``, the settings the name
    fixes (``reskill_no_prior``: ``prior: false``), then ``overrides``; ``ValueError`` naming the
    settings the recipe does not have (``--workers`` for PPO, ...)."""
    return recipe(algo).Config.for_task(task, overlays=overlays, **{**ALGOS[algo][1], **overrides})


def algo_of(values: dict[str, Any]) -> str:
    """The algorithm of a run's resolved config (its ``config.json``): the ``algo`` entry, or for a
    ReSkill config (which has none) the variant its ``residual`` and ``prior`` switches make."""
    if "algo" in values:
        return values["algo"]
    if values.get("residual", True) is False:
        return "reskill_no_residual"
    if values.get("prior", True) is False:
        return "reskill_no_prior"
    return "reskill"


def config_from_run(run_dir: str | Path, env_steps: int | None = None):
    """The config of the run in ``run_dir`` (from its ``config.json``), with ``env_steps`` if given."""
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
    return recipe(algo_of(values)).Config.from_dict(values, source=str(path))


def train(
    config,
    out: str | Path,
    *,
    resume: bool = False,
    logger: str = "csv",
    progress_bar: bool = True,
    missing_replay_buffer: str = "refuse",
) -> dict[str, Any]:
    """Train ``config``'s algorithm into the run folder ``out``; returns its summary.
    ``missing_replay_buffer`` (``"refuse"`` or ``"empty"``, :class:`~reskill_rl.training.runs.RunFolder`)
    is for the off-policy recipes, whose ``train`` takes it; ``ValueError`` for the others."""
    algo = algo_of(config.to_dict())
    options = {}
    if missing_replay_buffer != "refuse":
        if not keeps_replay_buffer(algo):
            off_policy = ", ".join(name for name in ALGOS if keeps_replay_buffer(name))
            raise ValueError(f"{algo} keeps no replay buffer: missing_replay_buffer is for {off_policy}")
        options["missing_replay_buffer"] = missing_replay_buffer
    return recipe(algo).train(config, out, resume=resume, logger=logger, progress_bar=progress_bar, **options)


def keeps_replay_buffer(algo: str) -> bool:
    """Whether ``algo``'s recipe is off-policy: its run folder holds a replay buffer, and its
    ``train`` takes ``missing_replay_buffer``."""
    return "missing_replay_buffer" in inspect.signature(recipe(algo).train).parameters


def recipe_main(algo: str) -> int:
    """``reskill train --algo algo`` with this process's arguments: a recipe file's ``__main__``."""
    import sys

    from reskill_rl.cli import main

    return main(["train", "--algo", algo, *sys.argv[1:]])
