"""Learning runs over seeds into ``benchmarks/results/<task>/<setting>/seed<N>/``, resumable.

    python benchmarks/learning_curves.py table_cleanup/block:0,1,2 pyramid_stack/block_ref:0,1,2 \\
        --env-steps 1000000 --parallel 2
    python benchmarks/plot_results.py          # the curves and the table, from the same folders

A setting is ``SKILLS[+OVERLAY...]`` or ``ALGO[+OVERLAY...]``: a shipped skill model's name
(``block``, ``block_ref``, ``hook``) passed to ReSkill as ``--skills``, or an algorithm of
``reskill train --algo`` (``spirl``, ``ppo``, ``reskill_no_residual``, ...: a baseline of Figure 5,
with its recipe's default skills), then yaml overlays of ``recipes/overlays/`` (e.g.
``block+correlated_residual`` adds ``--config recipes/overlays/correlated_residual.yaml``), so a
run differs from its recipe in exactly the setting it is filed under:

    python benchmarks/learning_curves.py slippery_push/spirl:0,1,2 slippery_push/reskill_no_residual:0

Every run is a separate ``reskill train`` process (``--parallel`` at a time, one torch thread
and, for the ReSkill recipes, one collector process each: ``--workers 1``, since the runs already
share the cores; a run started with another worker count keeps its own on resume). A run whose
``summary.json`` already has the budget is skipped and one with a checkpoint is resumed with the
new budget, so a killed sweep continues where it stopped and a finished one can be extended
(``--env-steps 2000000``). A run that finishes is slimmed for the store
(:func:`~reskill_rl.analysis.results_store.slim_run`: its scalars as means over 20,000 env steps,
its checkpoint and replay buffer removed unless it is a headline run), so extending a finished run
of another setting trains it again from the start. Each run's log is ``<run folder>.log``. With
``--time-limit 170m`` the sweep ends by then: the running runs checkpoint and stop (``reskill train
--time-limit``), the unstarted ones wait, and the same command later goes on. The replay
buffer of a SAC, SPiRL or HAC run is not in git: from another checkout, its resume is refused unless
``--missing-replay-buffer empty`` (the run goes on with an empty buffer; its summary records where).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from reskill_rl.analysis.results_store import slim_run
from reskill_rl.cli import sweep
from reskill_rl.cli.recipes import ALGOS, recipe
from reskill_rl.cli.train import STOPPED, duration_s
from reskill_rl.envs.registration import task_names
from reskill_rl.training.checkpoints import has_checkpoint


def setting_arguments(setting: str) -> list[str]:
    """``reskill train`` arguments of a setting name ``SKILLS[+OVERLAY...]`` or ``ALGO[+OVERLAY...]``,
    ``--workers 1`` included where the recipe has collector workers (``reskill sweep``'s parsing,
    :func:`reskill_rl.cli.sweep.setting_arguments`); an unknown overlay ends the script in one line."""
    try:
        return sweep.setting_arguments(setting)
    except ValueError as error:
        raise SystemExit(str(error)) from None


def run(
    task: str,
    setting: str,
    seed: int,
    env_steps: int,
    root: Path,
    missing_replay_buffer: str = "refuse",
    deadline: float | None = None,
) -> dict | None:
    """Train (or resume, or skip) one run; returns its summary, or ``None`` if it stopped at the
    sweep's ``deadline`` (``time.monotonic()``; passed on as ``--time-limit``, so the run checkpoints
    first) or was not started for want of time. ``missing_replay_buffer`` is passed to the resume of
    an off-policy algorithm's run (``reskill train --missing-replay-buffer``)."""
    folder = root / task / setting / f"seed{seed}"
    summary = folder / "summary.json"
    if not summary.is_file() or json.loads(summary.read_text())["env_steps"] < env_steps:
        if has_checkpoint(folder):
            command = ["--resume", str(folder)]
            algo = setting.split("+")[0]
            if algo in ALGOS and recipe(algo).Config.REPLAY_BUFFER:
                command += ["--missing-replay-buffer", missing_replay_buffer]
        else:
            command = ["--task", task, "--seed", str(seed), "--out", str(folder), *setting_arguments(setting)]
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            command += ["--time-limit", f"{left:.0f}"]
        folder.parent.mkdir(parents=True, exist_ok=True)
        with open(f"{folder}.log", "a") as log:
            code = subprocess.run(
                [sys.executable, "-m", "reskill_rl.cli", "train", *command, "--env-steps", str(env_steps)],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=dict(os.environ, OMP_NUM_THREADS="1"),
            ).returncode
        if code == STOPPED:
            return None
        if code:
            raise SystemExit(f"{task}/{setting} seed {seed}: reskill train exited with {code}; see {folder}.log")
        slim_run(folder)
    return json.loads(summary.read_text())


def parse_job(spec: str) -> list[tuple[str, str, int]]:
    """``task/setting:0,1,2`` -> ``[(task, setting, 0), ...]``."""
    try:
        path, seeds = spec.split(":")
        task, setting = path.split("/")
    except ValueError:
        raise SystemExit(f"a run is TASK/SETTING:SEEDS, e.g. table_cleanup/block:0,1,2; got {spec!r}") from None
    if task not in task_names():
        raise SystemExit(f"unknown task {task!r}; tasks: {', '.join(task_names())}")
    setting_arguments(setting)
    return [(task, setting, int(seed)) for seed in seeds.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="TASK/SETTING:SEEDS, e.g. table_cleanup/block:0,1,2")
    parser.add_argument("--env-steps", type=int, default=1_000_000)
    parser.add_argument("--parallel", type=int, default=2)
    parser.add_argument("--root", type=Path, default=Path("benchmarks/results"))
    parser.add_argument(
        "--missing-replay-buffer",
        choices=("refuse", "empty"),
        default="refuse",
        help="resuming sac, spirl or hac without the replay buffer (git-ignored): refuse, or go on "
        "with an empty one, recorded in summary.json",
    )
    parser.add_argument(
        "--time-limit",
        metavar="DURATION",
        type=duration_s,
        default=None,
        help="stop the whole sweep after this long (90m, 2h): running runs checkpoint and stop, "
        "the rest wait for the next call of the same command",
    )
    args = parser.parse_args()
    deadline = None if args.time_limit is None else time.monotonic() + args.time_limit
    jobs = [job for spec in args.runs for job in parse_job(spec)]
    with ThreadPoolExecutor(args.parallel) as pool:
        summaries = list(
            pool.map(lambda job: run(*job, args.env_steps, args.root, args.missing_replay_buffer, deadline), jobs)
        )
    for (task, setting, seed), summary in zip(jobs, summaries, strict=True):
        if summary is None:
            print(f"{task}/{setting} seed {seed}: stopped at the time limit; the same command continues it")
            continue
        print(
            f"{task}/{setting} seed {seed}: final success {summary['final_success_rate']:.2f}, best "
            f"{summary['best_success_rate']:.2f}, {summary['env_steps']} env steps in "
            f"{summary['wall_time_s'] / 60:.1f} min"
        )


if __name__ == "__main__":
    main()
