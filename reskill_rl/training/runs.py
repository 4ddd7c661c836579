"""What every training recipe shares: its run folder, evaluations, checkpoints, resume and summary.

A run folder holds ``config.json`` (the resolved config: the run is repeatable from it),
``checkpoint/`` (TorchRL's checkpoint of the weights, optimisers, progress, RNG states and an
off-policy run's replay buffers, :mod:`~reskill_rl.training.checkpoints`), ``metrics.csv`` (one row
per evaluation: ``env_steps``, ``success_rate``, ``episode_return``, the recipe's extra columns,
``wall_time_s``), ``summary.json`` and the logged scalars (``scalars.csv`` or an offline wandb run).
:class:`RunFolder` keeps that bookkeeping, so that a recipe's file is only its composition and loop.

Every file is written atomically (:mod:`reskill_rl.files`, TorchRL's staged save for the
checkpoint), so a killed run leaves its last checkpoint whole; a folder without a checkpoint
starts from the beginning (no dead end), and a resume drops what the killed run logged past its
checkpoint (docs/reliability.md). A run asked to stop
(:func:`~reskill_rl.training.stop.stop_requests`: SIGTERM, SIGUSR1 or a time limit) checkpoints
after its current batch and raises :class:`TrainingStopped`, so nothing is lost. One process
writes a folder: :class:`RunFolder` holds its lock (:mod:`reskill_rl.folder_lock`) from before
``config.json`` to the end of :meth:`RunFolder.training`.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm

from reskill_rl import keys
from reskill_rl.agent.episodes import finished_episodes
from reskill_rl.envs.registration import check_env_overrides
from reskill_rl.files import remove_stale_tmp, write_json_atomic
from reskill_rl.folder_lock import FolderLock
from reskill_rl.training import checkpoints
from reskill_rl.training.collectors import shut_down, watch_workers
from reskill_rl.training.config import RecipeConfig
from reskill_rl.training.evaluation import FINAL_EVAL, EvaluatorFactory, final_evaluation
from reskill_rl.training.run_logger import RunLogger, decimal
from reskill_rl.training.stop import TrainingStopped, stop_reason

CONFIG, METRICS, SUMMARY = "config.json", "metrics.csv", "summary.json"


def _start_command(config: RecipeConfig, out: Path) -> str:
    algo = getattr(config, "algo", None)
    return f"`reskill train {f'--algo {algo} ' if algo else ''}--task TASK --out {out}`"


def prepare_run(out: Path, config: RecipeConfig, resume: bool, what: str = "ReSkill") -> bool:
    """Check the run folder ``out`` and write its ``config.json``; returns whether there is a
    checkpoint to continue from. ``what`` names the algorithm in the messages.

    A folder with a checkpoint is continued (``resume``, with the same config: all but
    ``env_steps`` must agree; settings a newer version added take their defaults) or refused; a
    folder without one (the run was killed before its first checkpoint, or failed at its start)
    lost nothing, so it starts from the beginning, with this config, and says so on stderr. A
    ``--out`` that is a file is refused. The ``*.tmp`` files and the checkpoint save a killed run
    left are cleared (:func:`~reskill_rl.training.checkpoints.recover_interrupted_save`).
    """
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, not a run folder; choose another --out")
    path = out / CONFIG
    if out.is_dir():
        checkpoints.recover_interrupted_save(out)
    if checkpoints.has_checkpoint(out):
        if not resume:
            raise FileExistsError(
                f"{out} already holds a {what} run; continue it with `reskill train --resume {out}`, "
                "or choose another --out"
            )
        on_disk = type(config).from_dict(json.loads(path.read_text()), source=str(path)).to_dict()  # fills new defaults
        mine = config.to_dict()
        differs = sorted(k for k in mine if k != "env_steps" and on_disk.get(k) != mine[k])
        if differs:
            raise ValueError(
                f"{out} was trained with another config (differs in {differs}); continue it with its own, "
                f"`reskill train --resume {out}`, or choose another --out"
            )
        remove_stale_tmp(out)
        return True
    if resume and not path.is_file():
        raise FileNotFoundError(
            f"nothing to resume in {out}: no {CONFIG}; start a run there with {_start_command(config, out)}"
        )
    if path.is_file():
        print(
            f"{out} holds no checkpoint yet (its run stopped before the first one): starting from the beginning",
            file=sys.stderr,
        )
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_tmp(out)
    (out / SUMMARY).unlink(missing_ok=True)
    write_json_atomic(path, config.to_dict())
    return False


def source_commit() -> str | None:
    """The git commit of the package's checkout (``+dirty`` when tracked files of the package have
    uncommitted changes), or ``None`` for an install outside git: a run's summary names the code
    it started from. (The resolved config is in the run's ``config.json``.)"""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "reskill_rl"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return commit + ("+dirty" if dirty else "")


class RunFolder:
    """One training run's folder and progress: evaluations when due, checkpoints, resume, summary.

    ``progress`` (saved in every checkpoint) holds ``env_steps``, ``updates``, ``wall_time_s``,
    ``evaluations`` (the rows of ``metrics.csv``), ``next_eval``, ``next_checkpoint`` and
    ``commit``. A recipe builds its agent and optimisers, calls :meth:`restore` when resuming,
    :meth:`open_log`, then loops over :meth:`training`'s batches, adding to
    ``progress["env_steps"]`` and calling :meth:`end_batch` after each update, and ends with
    :meth:`finish` inside that ``with``.

    Args:
        out: the run folder. config: the recipe's config (:class:`RecipeConfig`).
        resume: continue the run in ``out`` (:func:`prepare_run` checks the config). A folder
            without a checkpoint starts from the beginning, ``resume`` or not: read
            :attr:`resume` (whether a checkpoint is continued) after construction.
        what: the algorithm's name in messages.
        replay_buffers, missing_replay_buffer: an off-policy run's buffers by name, saved with
            each checkpoint and refilled by :meth:`restore`, and what a resume does without them
            (one of :data:`~reskill_rl.training.checkpoints.MISSING_REPLAY_BUFFER`).
    """

    def __init__(
        self,
        out: str | Path,
        config: RecipeConfig,
        resume: bool,
        what: str = "ReSkill",
        replay_buffers: dict[str, Any] | None = None,
        missing_replay_buffer: str = "refuse",
    ) -> None:
        self.out, self.config, self.what = Path(out), config, what
        if missing_replay_buffer not in checkpoints.MISSING_REPLAY_BUFFER:
            raise ValueError(
                f"missing_replay_buffer is one of {checkpoints.MISSING_REPLAY_BUFFER}; got {missing_replay_buffer!r}"
            )
        self.replay_buffers, self.missing_replay_buffer = dict(replay_buffers or {}), missing_replay_buffer
        check_env_overrides(config.env_id, config.env)
        self.lock = FolderLock(self.out, "run folder")  # one writer: released at the end of training()
        try:
            self.resume = prepare_run(self.out, config, resume, what)
        except BaseException:
            self.lock.release()
            raise
        self.progress: dict[str, Any] = {
            "env_steps": 0,
            "updates": 0,
            "wall_time_s": 0.0,
            "evaluations": [],
            "next_eval": 0,
            "next_checkpoint": config.checkpoint_every,
            "commit": source_commit(),
            "unstable_episodes": 0,
        }
        self.log: RunLogger | None = None
        self.bar: tqdm | None = None
        self._checkpointed_at = -1  # env steps of the last checkpoint this process wrote
        self._started = time.perf_counter()

    def restore(self, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer]) -> dict[str, Any]:
        """Load the last checkpoint into ``agent``, ``optimizers`` and the replay buffers, set the
        RNG states and take its progress, which it returns
        (:func:`~reskill_rl.training.checkpoints.restore_checkpoint`; ``missing_replay_buffer``
        says what happens without the buffers)."""
        try:
            self.progress = checkpoints.restore_checkpoint(
                self.out, agent, optimizers, self.replay_buffers, self.missing_replay_buffer, self.what
            )
        except BaseException:  # refused: the folder is left as it was, for the next command
            self.lock.release()
            raise
        return self.progress

    def replay_ready(self, update_after: int) -> bool:
        """Whether an off-policy update may run: ``update_after`` env steps collected since the
        buffers started empty (the run's start, or its last resume without them)."""
        restarts = self.progress.get("replay_buffer_restarts", [])
        return self.progress["env_steps"] - (restarts[-1] if restarts else 0) >= update_after

    @property
    def episode_seed(self) -> int:
        """Seed of the training envs: the config's, shifted by the step count after a resume, so a
        resumed run starts fresh episodes reproducibly."""
        return self.config.seed + (self.progress["env_steps"] if self.resume else 0)

    def open_log(self, backend: str, exp_name: str) -> RunLogger:
        """TorchRL's logger and ``metrics.csv``, the rows and scalars past the checkpoint dropped (a
        killed run's; all of them when starting from the beginning)."""
        self.log = RunLogger(self.out, backend, exp_name=exp_name)
        self.log.trim("env_steps", self.progress["env_steps"] if self.resume else -1)
        return self.log

    @contextlib.contextmanager
    def training(
        self,
        collector,
        *,
        desc: str,
        progress_bar: bool = True,
        closing: Iterable = (),
        backend: str = "local",
    ) -> Iterator[Iterable]:
        """The frame of every recipe's loop: a progress bar of env steps (``desc``, hidden unless
        ``progress_bar``; :meth:`end_batch` moves it), the wall clock started (:meth:`start_clock`),
        and ``collector``'s batches (none for ``None``: nothing left to collect), a dead worker of
        the ``backend``'s collector named in one line (:func:`~reskill_rl.training.collectors.watch_workers`).
        On the way out, however the loop ends, the bar is closed, the collector shut down
        (:func:`~reskill_rl.training.collectors.shut_down`) and each of ``closing`` closed in order
        (one the collector's shutdown closed already, ``is_closed``, is left alone). Call
        :meth:`finish` inside, while the evaluation env is open."""
        self.bar = tqdm(
            total=self.config.env_steps,
            initial=self.progress["env_steps"],
            unit="step",
            desc=desc,
            disable=not progress_bar,
            dynamic_ncols=True,
        )
        self.start_clock()
        try:
            yield watch_workers(collector, backend, self.out) if collector is not None else ()
        finally:
            try:
                self.bar.close()
                shut_down(collector)
                for thing in closing:
                    if not getattr(thing, "is_closed", False):
                        thing.close()
            finally:
                self.lock.release()

    def start_clock(self) -> None:
        """Count wall time from now, on top of the time the run had taken before a resume."""
        self._started = time.perf_counter() - self.progress["wall_time_s"]
        self._clock_start = (self.progress["env_steps"], self.progress["wall_time_s"])

    def env_steps_per_s(self) -> float:
        """Env steps per wall-clock second since :meth:`start_clock`, updates and evaluations
        included, as of the last :meth:`tick` (the progress bars show it)."""
        steps, seconds = self._clock_start
        elapsed = self.progress["wall_time_s"] - seconds
        return (self.progress["env_steps"] - steps) / elapsed if elapsed > 0 else 0.0

    def batch_scalars(self, data) -> dict[str, float]:
        """What every recipe logs of a collected batch ``data``: ``train/unstable_episodes``, the
        episodes a simulator blow-up cut short (``("next", "sim_unstable")``, which the task and
        skill envs report; also added to ``progress["unstable_episodes"]``, the summary's count),
        and ``train/success_rate`` and ``train/episode_return`` of the episodes that ended in it."""
        flags = data.get(("next", keys.UNSTABLE), None)
        unstable = int(flags.sum()) if flags is not None else 0
        self.progress["unstable_episodes"] = self.progress.get("unstable_episodes", 0) + unstable
        scalars = {"train/unstable_episodes": float(unstable)}
        ended = finished_episodes(data)
        if ended["success"].numel():
            scalars.update(
                {
                    "train/success_rate": float(ended["success"].float().mean()),
                    "train/episode_return": float(ended["episode_return"].mean()),
                }
            )
        return scalars

    def tick(self, updated: bool = True) -> None:
        """One batch done: count the wall time, and the update if ``updated``."""
        self.progress["updates"] += int(updated)
        self.progress["wall_time_s"] = time.perf_counter() - self._started

    def evaluate_if_due(
        self,
        evaluate: Callable[[], dict[str, float]],
        extra: Callable[[], dict[str, float]] | None = None,
        force: bool = False,
    ) -> None:
        """When ``force`` or ``eval_every`` env steps have passed: run ``evaluate`` (``success_rate``,
        ``episode_return``), add the row ``{env_steps, **result, **extra(), wall_time_s}`` to the
        progress and ``metrics.csv``, and log ``eval/*``."""
        progress = self.progress
        if not force and progress["env_steps"] < progress["next_eval"]:
            return
        result = evaluate()
        row = {
            "env_steps": progress["env_steps"],
            **result,
            **(extra() if extra else {}),
            "wall_time_s": round(progress["wall_time_s"], 2),
        }
        progress["evaluations"].append(row)
        progress["next_eval"] = progress["env_steps"] + self.config.eval_every
        self.log.row(row)
        self.log.scalars({f"eval/{k}": v for k, v in result.items()}, step=progress["env_steps"])

    def end_batch(
        self,
        data,
        scalars: dict[str, float],
        env_steps: int,
        evaluate: Callable[[], dict[str, float]],
        agent: nn.Module,
        optimizers: dict[str, torch.optim.Optimizer],
        updated: bool = True,
        extra_row: Callable[[], dict[str, float]] | None = None,
        postfix: dict[str, str] | None = None,
    ) -> None:
        """What every recipe's loop does after a batch of ``env_steps`` env steps: count it
        (:meth:`tick`), log ``scalars`` with the batch's own (:meth:`batch_scalars`), evaluate when
        due (``extra_row`` as in :meth:`evaluate_if_due`), move :meth:`training`'s progress bar,
        showing the last evaluation's success, the batch's training success (nan where no episode
        ended), env steps/s and ``postfix``, and checkpoint when due; once a stop was requested
        (:func:`~reskill_rl.training.stop.stop_requests`) and the budget is not reached, checkpoint and raise
        :class:`TrainingStopped`."""
        self.tick(updated)
        batch = self.batch_scalars(data)
        self.log.scalars({**scalars, **batch}, step=self.progress["env_steps"])
        self.evaluate_if_due(evaluate, extra_row)
        self.bar.update(env_steps)
        self.bar.set_postfix(
            success=f"{self.progress['evaluations'][-1]['success_rate']:.2f}",
            train_success=f"{batch.get('train/success_rate', float('nan')):.2f}",
            steps_per_s=f"{self.env_steps_per_s():.0f}",
            **(postfix or {}),
        )
        self.checkpoint_if_due(agent, optimizers)
        reason = stop_reason()
        if reason is not None and self.progress["env_steps"] < self.config.env_steps:
            if self._checkpointed_at != self.progress["env_steps"]:
                self.checkpoint(agent, optimizers)
            raise TrainingStopped(self.out, self.progress["env_steps"], self.config.env_steps, reason)

    def checkpoint(self, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer]) -> None:
        checkpoints.save_checkpoint(
            self.out, agent, optimizers, self.config.to_dict(), self.progress, self.replay_buffers
        )
        self._checkpointed_at = self.progress["env_steps"]

    def checkpoint_if_due(self, agent: nn.Module, optimizers: dict[str, torch.optim.Optimizer]) -> None:
        if self.progress["env_steps"] >= self.progress["next_checkpoint"]:
            self.checkpoint(agent, optimizers)
            self.progress["next_checkpoint"] = self.progress["env_steps"] + self.config.checkpoint_every

    def finish(
        self,
        agent: nn.Module,
        optimizers: dict[str, torch.optim.Optimizer],
        evaluate: Callable[[], dict[str, float]],
        extra_row: Callable[[], dict[str, float]] | None = None,
        evaluator: EvaluatorFactory | None = None,
        **summary: Any,
    ) -> dict[str, Any]:
        """Evaluate at the last step unless done there, checkpoint, close the log and write
        ``summary.json``: ``task``, ``env_steps``, ``final_success_rate``, ``best_success_rate``,
        ``wall_time_s``, ``updates``, then ``summary``'s entries (``seed``, ...), ``commit`` and
        ``unstable_episodes`` (episodes cut by a simulator blow-up, :meth:`batch_scalars`),
        ``replay_buffer_restarts`` where a resume started the replay buffers empty (:meth:`restore`),
        and ``final_eval``: with the recipe's ``evaluator``, :func:`final_evaluation` of the
        checkpointed agent on ``config.final_eval_episodes`` episodes, run after the checkpoint
        and ``metrics.csv`` are written, so it changes neither (nor the run's RNG stream)."""
        progress = self.progress
        if progress["evaluations"][-1]["env_steps"] != progress["env_steps"]:
            self.evaluate_if_due(evaluate, extra_row, force=True)
        progress["wall_time_s"] = time.perf_counter() - self._started
        self.checkpoint(agent, optimizers)
        self.log.close()
        final = None
        if evaluator is not None:
            final = final_evaluation(
                evaluator, self.config, agent.state_dict(), progress["env_steps"], self.config.final_eval_episodes
            )
        rates = [row["success_rate"] for row in progress["evaluations"]]
        result = {
            "task": self.config.task,
            "env_steps": progress["env_steps"],
            "final_success_rate": float(decimal(rates[-1])),  # as metrics.csv writes it: 0.55, not float32's
            "best_success_rate": float(decimal(max(rates))),
            "wall_time_s": round(progress["wall_time_s"], 2),
            "updates": progress["updates"],
            **summary,
            "commit": progress.get("commit"),
            "unstable_episodes": progress.get("unstable_episodes", 0),
        }
        if progress.get("replay_buffer_restarts"):
            result["replay_buffer_restarts"] = progress["replay_buffer_restarts"]
        if final is not None:
            result[FINAL_EVAL] = final
        write_json_atomic(self.out / SUMMARY, result)
        return result
