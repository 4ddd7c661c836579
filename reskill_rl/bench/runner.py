"""Run the stages in one sitting, describe the machine, and format the results as a table."""

from __future__ import annotations

import dataclasses
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch

from reskill_rl.bench.collect import bench_collect
from reskill_rl.bench.envs import bench_env_raw, bench_env_torchrl
from reskill_rl.bench.offpolicy import SACFactory, bench_offpolicy
from reskill_rl.bench.skill_env import bench_skill_env
from reskill_rl.bench.skills_fit import bench_skills_fit
from reskill_rl.bench.timing import timed
from reskill_rl.bench.train import TrainFn, bench_train

STAGES = ("env_raw", "env_torchrl", "skill_env", "collect", "train", "train_async", "skills_fit", "offpolicy")


@dataclass(frozen=True)
class Plan:
    """How much each stage measures.

    Attributes:
        seconds: stage -> seconds of measurement rounds (each stage also runs at least
            ``min_rounds`` rounds, and ``train`` at least one training run, so a stage may take longer).
        collect_episodes: episodes per worker in one collection round.
        train_env_steps: env steps of one training run (a multiple of 4,000, one PPO batch).
        train_all_workers: also train with one collector worker per core (``train[workers=N]``).
    """

    seconds: dict[str, float]
    collect_episodes: int
    train_env_steps: int
    train_all_workers: bool = False

    def scaled(self, factor: float) -> Plan:
        """This plan with every stage's seconds multiplied by ``factor``."""
        return dataclasses.replace(self, seconds={k: v * factor for k, v in self.seconds.items()})


QUICK = Plan(
    {
        "env_raw": 2,
        "env_torchrl": 2,
        "skill_env": 6,
        "collect": 3,
        "train": 0,
        "train_async": 0,
        "skills_fit": 2,
        "offpolicy": 2,
    },
    collect_episodes=40,
    train_env_steps=4000,
)
"""About a minute on 2 cores."""

FULL = Plan(
    {
        "env_raw": 20,
        "env_torchrl": 20,
        "skill_env": 90,
        "collect": 90,
        "train": 60,
        "train_async": 40,
        "skills_fit": 20,
        "offpolicy": 30,
    },
    collect_episodes=400,
    train_env_steps=12_000,
    train_all_workers=True,
)
"""About 8-9 minutes on 2 cores (train_async adds 1.5); at most 10."""


def stage_functions(
    plan: Plan, min_rounds: int, train: TrainFn | None = None, make_sac: SACFactory | None = None
) -> dict[str, Callable[[float], dict[str, dict]]]:
    """Stage -> ``fn(budget_s) -> {row name: row}``; ``train`` is the ReSkill recipe's (the train
    stages), ``make_sac`` the SAC recipe's learner (``offpolicy``)."""
    return {
        "env_raw": lambda budget_s: bench_env_raw(budget_s, min_rounds),
        "env_torchrl": lambda budget_s: bench_env_torchrl(budget_s, min_rounds),
        "skill_env": lambda budget_s: bench_skill_env(budget_s, min_rounds),
        "collect": lambda budget_s: bench_collect(budget_s, min_rounds, episodes=plan.collect_episodes),
        "train": lambda budget_s: _train_rows(train, budget_s, plan),
        "train_async": lambda budget_s: _train_rows(train, budget_s, plan, collector="async"),
        "skills_fit": lambda budget_s: bench_skills_fit(budget_s, min_rounds),
        "offpolicy": lambda budget_s: bench_offpolicy(budget_s, _given(make_sac, "make_sac"), min_rounds),
    }


def _given(piece, name: str):
    """``piece``, which the CLI passes from a recipe; ``ValueError`` naming ``name`` without it."""
    if piece is None:
        raise ValueError(f"this stage needs a recipe's piece: run_bench({name}=...)")
    return piece


def _train_rows(train: TrainFn | None, budget_s: float, plan: Plan, collector: str = "sync") -> dict[str, dict]:
    if train is None:
        raise ValueError("the train stages need the ReSkill recipe's train: run_bench(train=...)")
    rows = bench_train(train, budget_s, env_steps=plan.train_env_steps, collector=collector)
    cores = os.cpu_count() or 1
    if plan.train_all_workers and cores > 1:  # worker start-up (seconds) would dominate a quick run
        rows.update(bench_train(train, budget_s, 2 * plan.train_env_steps, workers=cores, collector=collector))
    return rows


def run_bench(
    quick: bool = False,
    budget_scale: float = 1.0,
    min_rounds: int = 3,
    stages: Sequence[str] | None = None,
    log: Callable[[str], None] | None = None,
    train: TrainFn | None = None,
    make_sac: SACFactory | None = None,
) -> dict[str, Any]:
    """Measure ``stages`` (default all; run in :data:`STAGES` order) with the quick or the full :class:`Plan`.

    Returns ``{"meta": {...}, "stages": {row name: row}}``; every row has ``steps_per_s``,
    ``baseline_steps_per_s`` and ``ratio`` (see :func:`reskill_rl.bench.timing.result_row`).
    Progress goes to ``log`` (default: one line per stage on stderr). Torch runs one thread. The
    train stages run ``train``, the ReSkill recipe's, and ``offpolicy`` the SAC recipe's learner
    ``make_sac`` (``reskill bench`` passes both).

    Raises:
        ValueError: an unknown stage, ``budget_scale < 0`` or ``min_rounds < 1``.
    """
    stages = STAGES if stages is None else stages
    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        raise ValueError(f"unknown stage(s) {', '.join(unknown)}; stages: {', '.join(STAGES)}")
    if budget_scale < 0 or min_rounds < 1:
        raise ValueError(f"need budget_scale >= 0 and min_rounds >= 1, got {budget_scale} and {min_rounds}")
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    plan = (QUICK if quick else FULL).scaled(budget_scale)
    functions = stage_functions(plan, min_rounds, train, make_sac)
    chosen = [stage for stage in STAGES if stage in stages]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    meta = {
        **describe_machine(),
        "quick": quick,
        "budget_scale": budget_scale,
        "min_rounds": min_rounds,
        "torch_threads": 1,
        "loadavg_start": os.getloadavg(),
    }
    rows: dict[str, dict] = {}
    started = time.perf_counter()
    try:
        for index, stage in enumerate(chosen, 1):
            log(f"[bench {index}/{len(chosen)}] {stage}: measuring (budget {plan.seconds[stage]:.0f} s)")
            stage_rows, seconds = timed(lambda stage=stage: functions[stage](plan.seconds[stage]))
            rows.update(stage_rows)
            ratios = ", ".join(f"{name} {row['ratio']:.2f}" for name, row in stage_rows.items())
            log(f"[bench {index}/{len(chosen)}] {stage}: done in {seconds:.0f} s; ratio {ratios}")
    finally:
        torch.set_num_threads(threads)
    meta.update(seconds=round(time.perf_counter() - started, 1), loadavg_end=os.getloadavg())
    return {"meta": meta, "stages": add_ceiling_ratios(rows)}


def add_ceiling_ratios(rows: dict[str, dict]) -> dict[str, dict]:
    """Give each ``train`` row its ratio against the zero-cost ceiling, when the same run measured
    ``skill_env``: ``ceiling = skill_env ratio / its ratio_same_actions_interleaved``, the fraction
    of random-action raw steps a skill env that cost nothing would reach (the skills' contacts
    slow the simulator, and 8 simulations stepped in turn share the caches), and
    ``ratio_vs_ceiling = ratio / ceiling``, per worker as ``ratio`` is. Returns ``rows``."""
    skill_env = rows.get("skill_env", {})
    if not skill_env.get("ratio_same_actions_interleaved"):
        return rows
    ceiling = skill_env["ratio"] / skill_env["ratio_same_actions_interleaved"]
    for name, row in rows.items():
        if name.split("[")[0] in ("train", "train_async"):
            row.update(ceiling=ceiling, ratio_vs_ceiling=row["ratio"] / ceiling)
    return rows


def describe_machine() -> dict[str, Any]:
    """Date (UTC), git commit of this checkout, CPU, core count and library versions."""
    import gymnasium
    import mujoco
    import torchrl

    return {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "commit": _git("rev-parse", "--short", "HEAD"),
        "uncommitted_changes": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "cpu": _cpu_model(),
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
        "mujoco": mujoco.__version__,
        "gymnasium": gymnasium.__version__,
    }


def _git(*args: str) -> str | None:
    """Output of ``git args`` in this package's checkout; ``None`` outside one."""
    try:
        done = subprocess.run(["git", *args], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def format_table(result: dict[str, Any]) -> str:
    """The rows of :func:`run_bench` as an aligned text table, with the machine on top."""
    meta = result["meta"]
    lines = [
        f"reskill bench ({'quick' if meta['quick'] else 'full'}), {meta['date']}, commit {meta['commit']}"
        f"{' + uncommitted changes' if meta['uncommitted_changes'] else ''}",
        f"{meta['cpus']} x {meta['cpu']}; load average at start {meta['loadavg_start'][0]:.2f}; torch threads 1",
        "",
    ]
    header = ("row", "steps/s", "baseline", "ratio", "baseline is", "notes")
    table = [header] + [
        (
            name,
            f"{row['steps_per_s']:.0f}",
            f"{row['baseline_steps_per_s']:.0f}",
            f"{row['ratio']:.2f}",
            row["baseline"],
            _notes(row),
        )
        for name, row in result["stages"].items()
    ]
    widths = [max(len(line[i]) for line in table) for i in range(len(header))]
    for i, line in enumerate(table):
        cells = [
            cell.rjust(w) if 0 < j < 4 else cell.ljust(w) for j, (cell, w) in enumerate(zip(line, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    lines.append(
        "steps/s and baseline: medians over rounds; ratio: median of the per-round ratios (subject and baseline"
    )
    lines.append(
        "measured back to back), so it can differ from steps/s / baseline when other processes share the machine"
    )
    return "\n".join(lines)


def _notes(row: dict[str, Any]) -> str:
    """The row's extra measurements in a few words."""
    notes = []
    if row["unit"] != "env steps/s":
        notes.append(row["unit"])
    if "ratio_same_actions" in row:
        notes.append(f"same actions: {row['same_actions_steps_per_s']:.0f}/s, ratio {row['ratio_same_actions']:.2f}")
    if "ratio_same_actions_interleaved" in row:
        notes.append(
            f"interleaved {row['same_actions_interleaved_steps_per_s']:.0f}/s, "
            f"ratio {row['ratio_same_actions_interleaved']:.2f}"
        )
    if "steady_ratio" in row:
        notes.append(f"steady {row['steady_per_worker_steps_per_s']:.0f}/s per worker, ratio {row['steady_ratio']:.2f}")
        notes.append(f"{row['not_collecting_s']:.1f} s not collecting")
    if "speedup_vs_1_worker" in row:
        notes.append(f"{row['speedup_vs_1_worker']:.2f}x 1 worker")
    if "ratio_vs_ceiling" in row:
        notes.append(f"{row['ratio_vs_ceiling']:.2f} of the zero-cost ceiling ({row['ceiling']:.2f} of raw)")
    if "updates" in row:
        notes.append(f"{row['env_steps']} steps, {row['updates']} PPO updates in {row['wall_time_s']:.1f} s")
    if "time_ratio" in row:
        notes.append(f"{row['time_ratio']:.2f}x the plain update's time, batch {row['batch_size']}")
    if "epoch_minutes" in row:
        notes.append(f"1.2M-window epoch {row['epoch_minutes']:.1f} min")
    return "; ".join(notes)
