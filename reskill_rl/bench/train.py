"""Stage ``train``: ReSkill training (collection plus both PPO updates) in env steps per second of wall time.

Each round trains a fresh run of the ``slippery_push`` recipe for a few PPO batches (4,000 env
steps each), with one final one-episode evaluation and no evaluations in between, and reads
``env_steps / wall_time_s`` from its summary (the clock starts once the collector's workers are
up). The baseline is the raw step measured just before and just after that run, times the run's
collector workers. Stage ``train_async`` does the same with ``collector="async"``
(``ReSkillConfig.collector``).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

from reskill_rl.bench.envs import CHUNK_STEPS, TASK, RawStepper
from reskill_rl.bench.timing import Rates, result_row, rounds, timed

RECIPE = "slippery_push"


TrainFn = Callable[..., dict]
"""The ReSkill recipe's ``train(config, out, *, progress_bar)``, given by the CLI (the package imports no recipe)."""


def train_once(train: TrainFn, env_steps: int, out: Path, workers: int = 1, collector: str = "sync") -> dict:
    """Train ``RECIPE`` with ``train`` for ``env_steps`` (seed 0) with ``workers`` collector processes
    (``collector``: ``ReSkillConfig.collector``) into ``out``;
    the trainer's summary, plus ``outer_wall_s``, the whole call's seconds (set-up, worker start-up
    and the first evaluation included)."""
    from reskill_rl.training.reskill_config import ReSkillConfig

    config = ReSkillConfig.for_task(
        RECIPE,
        env_steps=env_steps,
        seed=0,
        eval_every=env_steps,
        eval_episodes=1,
        checkpoint_every=env_steps,
        workers=workers,
        collector=collector,
    )
    summary, seconds = timed(lambda: train(config, out, progress_bar=False))
    return {**summary, "outer_wall_s": seconds}


def bench_train(
    train: TrainFn, budget_s: float, env_steps: int = 4000, workers: int = 1, collector: str = "sync"
) -> dict[str, dict]:
    """Rounds of (raw chunk, training run of ``env_steps`` with ``workers`` collector processes, raw
    chunk) until ``budget_s`` is spent (at least one round). The row is ``train`` for one worker,
    ``train[workers=N]`` otherwise; ``train_async`` and ``train_async[workers=N]`` with
    ``collector="async"``."""
    raw = RawStepper(TASK)
    raw()  # warm-up
    subject, baseline = Rates(), Rates()
    summaries = []
    with tempfile.TemporaryDirectory(prefix="reskill-bench-") as tmp:
        for index in rounds(budget_s, min_rounds=1):
            before = raw()
            summary = train_once(train, env_steps, Path(tmp) / f"run{index}", workers, collector)
            after = raw()
            subject.add(summary["env_steps"], summary["wall_time_s"])
            baseline.add(2 * CHUNK_STEPS * summary["workers"], before + after)
            summaries.append(summary)
    last = summaries[-1]
    workers = last["workers"]
    row = result_row(
        subject,
        baseline,
        f"env_raw x {workers}",
        recipe=RECIPE,
        workers=workers,
        env_steps=last["env_steps"],
        updates=last["updates"],
        wall_time_s=last["wall_time_s"],
        outer_wall_s=last["outer_wall_s"],
    )
    name = "train" if collector == "sync" else f"train_{collector}"
    return {name if workers == 1 else f"{name}[workers={workers}]": row}
