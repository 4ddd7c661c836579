"""What every training recipe shares: its run folder, evaluations, checkpoints, resume and summary.

A run folder holds ``config.json`` (the resolved config: the run is repeatable from it),
``checkpoint.pt`` (all weights, optimisers, the step count and torch's RNG state; loads with
``weights_only=True``), ``metrics.csv`` (one row per evaluation: ``env_steps``, ``success_rate``,
``episode_return``, the recipe's extra columns, ``wall_time_s``), ``summary.json`` and TorchRL's
logger folder (``logs/`` or an offline wandb run). :class:`RunFolder` keeps that bookkeeping, so
that a recipe's file is only its composition and loop.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import torch
from torch import nn

from reskill_rl.training.run_logger import RunLogger

CHECKPOINT, CONFIG, METRICS, SUMMARY = "checkpoint.pt", "config.json", "metrics.csv", "summary.json"
EVAL_SEED_OFFSET = 1_000_003
"""Evaluation episodes are seeded ``seed + EVAL_SEED_OFFSET + i``, apart from training's."""


class RunConfig(Protocol):
    """What the bookkeeping reads from a recipe's config (a dataclass)."""

    task: str
    seed: int
    env_steps: int
    eval_every: int
    checkpoint_every: int

    def to_dict(self) -> dict[str, Any]: ...

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "config") -> RunConfig: ...


def prepare_run(out: Path, config: RunConfig, resume: bool, what: str = "ReSkill") -> None:
    """Write ``out/config.json``; refuse to overwrite a run unless ``resume``, and to resume one
    made with another config (all but ``env_steps`` must agree; settings a newer version added
    take their defaults). ``what`` names the algorithm in the messages."""
    path = out / CONFIG
    if path.exists():
        if not resume:
            raise FileExistsError(f"{out} already holds a {what} run; pass --resume to continue it, or choose another --out")
        on_disk = type(config).from_dict(json.loads(path.read_text()), source=str(path)).to_dict()  # fills new defaults
        mine = config.to_dict()
        differs = sorted(k for k in mine if k != "env_steps" and on_disk.get(k) != mine[k])
        if differs:
            raise ValueError(f"{out} was trained with another config (differs in {differs}); resume with the same one")
    elif resume:
        raise FileNotFoundError(f"nothing to resume in {out}: no {CONFIG}")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(config.to_dict(), indent=2, sort_keys=True))


def save_checkpoint(path: Path, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer], config: RunConfig,
                    progress: dict[str, Any]) -> None:
    """``{config, agent, optimizers, progress, torch RNG}``, written atomically (every random draw of
    training is torch's; the envs draw from their own seeded gymnasium RNGs)."""
    payload = {
        "config": config.to_dict(),
        "agent": agent.state_dict(),
        "optimizers": {name: opt.state_dict() for name, opt in optimizers.items()},
        "progress": progress,
        "torch_rng_state": torch.get_rng_state(),
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def read_checkpoint(path: Path, what: str = "ReSkill") -> dict[str, Any]:
    """A checkpoint of :func:`save_checkpoint`; ``ValueError`` naming the file if it is unreadable."""
    if not path.is_file():
        raise FileNotFoundError(f"no {what} checkpoint at {path}")
    try:
        payload = torch.load(path, weights_only=True)
    except Exception as error:  # truncated zip, foreign pickle: torch raises several types
        raise ValueError(f"cannot read the {what} checkpoint {path}: {type(error).__name__}: {error}") from error
    if not isinstance(payload, dict) or not {"config", "agent", "progress"} <= set(payload):
        raise ValueError(f"{path} is not a {what} checkpoint (no config/agent/progress entries)")
    return payload


def source_commit() -> str | None:
    """The git commit of the package's checkout (``+dirty`` when tracked files of the package have
    uncommitted changes), or ``None`` for an install outside git: a run's summary names the code
    it started from. (The resolved config is in the run's ``config.json``.)"""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "reskill_rl"], cwd=root, capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


class RunFolder:
    """One training run's folder and progress: evaluations when due, checkpoints, resume, summary.

    ``progress`` (saved in every checkpoint) holds ``env_steps``, ``updates``, ``wall_time_s``,
    ``evaluations`` (the rows of ``metrics.csv``), ``next_eval``, ``next_checkpoint`` and
    ``commit``. A recipe builds its agent and optimisers, calls :meth:`restore` when resuming,
    :meth:`open_log`, then per update adds to ``progress["env_steps"]`` and calls
    :meth:`evaluate_if_due` and :meth:`checkpoint_if_due`, and ends with :meth:`finish`.

    Args:
        out: the run folder. config: the recipe's config (:class:`RunConfig`).
        resume: continue the run in ``out`` (:func:`prepare_run` checks the config).
        what: the algorithm's name in messages.
        on_checkpoint: called with ``out`` before each checkpoint is written, to save what the
            checkpoint file does not hold (SAC's replay buffer).
    """

    def __init__(self, out: str | Path, config: RunConfig, resume: bool, what: str = "ReSkill",
                 on_checkpoint: Callable[[Path], None] | None = None) -> None:
        self.out, self.config, self.resume, self.what = Path(out), config, resume, what
        self.on_checkpoint = on_checkpoint
        prepare_run(self.out, config, resume, what)
        self.progress: dict[str, Any] = {"env_steps": 0, "updates": 0, "wall_time_s": 0.0, "evaluations": [], "next_eval": 0,
                                         "next_checkpoint": config.checkpoint_every, "commit": source_commit()}
        self.log: RunLogger | None = None
        self._started = time.perf_counter()

    def restore(self, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer]) -> dict[str, Any]:
        """Load the last checkpoint into ``agent`` and ``optimizers``, take its progress and torch RNG
        state; returns the checkpoint's payload."""
        payload = read_checkpoint(self.out / CHECKPOINT, self.what)
        agent.load_state_dict(payload["agent"])
        for name, opt in optimizers.items():
            opt.load_state_dict(payload["optimizers"][name])
        self.progress = payload["progress"]
        torch.set_rng_state(payload["torch_rng_state"])
        return payload

    @property
    def episode_seed(self) -> int:
        """Seed of the training envs: the config's, shifted by the step count after a resume, so a
        resumed run starts fresh episodes reproducibly."""
        return self.config.seed + (self.progress["env_steps"] if self.resume else 0)

    def open_log(self, backend: str, exp_name: str) -> RunLogger:
        """TorchRL's logger and ``metrics.csv``, the rows past the checkpoint dropped (a killed run's)."""
        self.log = RunLogger(self.out, backend, exp_name=exp_name)
        self.log.trim("env_steps", self.progress["env_steps"])
        return self.log

    def start_clock(self) -> None:
        """Count wall time from now, on top of the time the run had taken before a resume."""
        self._started = time.perf_counter() - self.progress["wall_time_s"]

    def tick(self, updated: bool = True) -> None:
        """One batch done: count the wall time, and the update if ``updated``."""
        self.progress["updates"] += int(updated)
        self.progress["wall_time_s"] = time.perf_counter() - self._started

    def evaluate_if_due(self, evaluate: Callable[[], dict[str, float]], extra: Callable[[], dict[str, float]] | None = None,
                        force: bool = False) -> None:
        """When ``force`` or ``eval_every`` env steps have passed: run ``evaluate`` (``success_rate``,
        ``episode_return``), add the row ``{env_steps, **result, **extra(), wall_time_s}`` to the
        progress and ``metrics.csv``, and log ``eval/*``."""
        progress = self.progress
        if not force and progress["env_steps"] < progress["next_eval"]:
            return
        result = evaluate()
        row = {"env_steps": progress["env_steps"], **result, **(extra() if extra else {}),
               "wall_time_s": round(progress["wall_time_s"], 2)}
        progress["evaluations"].append(row)
        progress["next_eval"] = progress["env_steps"] + self.config.eval_every
        self.log.row(row)
        self.log.scalars({f"eval/{k}": v for k, v in result.items()}, step=progress["env_steps"])

    def checkpoint(self, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer]) -> None:
        if self.on_checkpoint is not None:
            self.on_checkpoint(self.out)
        save_checkpoint(self.out / CHECKPOINT, agent, optimizers, self.config, self.progress)

    def checkpoint_if_due(self, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer]) -> None:
        if self.progress["env_steps"] >= self.progress["next_checkpoint"]:
            self.checkpoint(agent, optimizers)
            self.progress["next_checkpoint"] = self.progress["env_steps"] + self.config.checkpoint_every

    def finish(self, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer], evaluate: Callable[[], dict[str, float]],
               extra_row: Callable[[], dict[str, float]] | None = None, **summary: Any) -> dict[str, Any]:
        """Evaluate at the last step unless done there, checkpoint, close the log and write
        ``summary.json``: ``task``, ``env_steps``, ``final_success_rate``, ``best_success_rate``,
        ``wall_time_s``, ``updates``, then ``summary``'s entries (``seed``, ...) and ``commit``."""
        progress = self.progress
        if progress["evaluations"][-1]["env_steps"] != progress["env_steps"]:
            self.evaluate_if_due(evaluate, extra_row, force=True)
        progress["wall_time_s"] = time.perf_counter() - self._started
        self.checkpoint(agent, optimizers)
        self.log.close()
        rates = [row["success_rate"] for row in progress["evaluations"]]
        result = {"task": self.config.task, "env_steps": progress["env_steps"], "final_success_rate": rates[-1],
                  "best_success_rate": max(rates), "wall_time_s": round(progress["wall_time_s"], 2),
                  "updates": progress["updates"], **summary, "commit": progress.get("commit")}
        (self.out / SUMMARY).write_text(json.dumps(result, indent=2))
        return result
