"""The final evaluation of every finished run under ``benchmarks/results/``, resumable.

    nohup nice -n 5 python benchmarks/final_eval.py --parallel 2 >> benchmarks/results/final_eval.log 2>&1 &

A finished run is a folder with ``summary.json`` and a checkpoint (a run in progress has no
summary yet and is left alone). Each one gets ``reskill evaluate RUN --final --episodes N`` (100
deterministic episodes on seeds apart from training's, written into its ``summary.json`` as
``final_eval``), in a separate process, ``--parallel`` at a time, one torch thread each. A run
whose summary already has a ``final_eval`` of ``N`` episodes at its env steps is skipped, so a
killed sweep continues where it stopped. One line per run: its result and time, or why it failed.
A stored run is then slimmed (:func:`~reskill_rl.analysis.results_store.slim_run`): its checkpoint
goes unless it is a headline run, since the store keeps a checkpoint only until this has read it.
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
from reskill_rl.training.checkpoints import has_checkpoint

ROOT = Path(__file__).resolve().parent / "results"


def finished_runs(root: Path) -> list[Path]:
    """Run folders under ``root`` that hold both ``summary.json`` and a checkpoint, sorted."""
    return sorted(path.parent for path in root.rglob("summary.json") if has_checkpoint(path.parent))


def done(run: Path, episodes: int) -> bool:
    """Whether ``run``'s summary already has a final evaluation of ``episodes`` at its env steps."""
    try:
        summary = json.loads((run / "summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    final = summary.get("final_eval") or {}
    return final.get("episodes") == episodes and final.get("env_steps") == summary.get("env_steps")


def evaluate(run: Path, episodes: int, index: int, total: int) -> bool:
    """``reskill evaluate RUN --final`` in its own process; logs one line; whether it succeeded."""
    started = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-m", "reskill_rl.cli", "evaluate", str(run), "--final", "--episodes", str(episodes)],
        capture_output=True,
        text=True,
        env=dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1"),
    )
    seconds = time.perf_counter() - started
    name = run.relative_to(ROOT) if run.is_relative_to(ROOT) else run
    if result.returncode == 0:
        final = json.loads((run / "summary.json").read_text())["final_eval"]
        words = f"success {final['success_rate']:.2f} +- {final['stderr']:.2f}, return {final['episode_return']:.1f}"
        if run.is_relative_to(ROOT):  # a stored run keeps its checkpoint only while it awaits this
            removed = slim_run(run)
            words += f"; removed {', '.join(removed)}" if removed else ""
    else:
        words = f"FAILED ({result.returncode}): {(result.stderr.strip().splitlines() or ['?'])[-1]}"
    print(f"[{index}/{total}] {name} at {_steps(run)} env steps: {words} ({seconds:.0f} s)", flush=True)
    return result.returncode == 0


def _steps(run: Path) -> str:
    try:
        return str(json.loads((run / "summary.json").read_text()).get("env_steps"))
    except (OSError, json.JSONDecodeError):
        return "?"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--root", type=Path, default=ROOT, help="where the run folders are (default: benchmarks/results)"
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--parallel", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=None, help="run folders to evaluate (default: all under --root)")
    args = parser.parse_args(argv)
    runs = [Path(p).resolve() for p in args.only] if args.only else finished_runs(args.root.resolve())
    todo = [run for run in runs if not done(run, args.episodes)]
    print(f"{len(runs)} finished runs, {len(runs) - len(todo)} already evaluated, {len(todo)} to go", flush=True)
    with ThreadPoolExecutor(args.parallel) as pool:
        ok = list(pool.map(lambda item: evaluate(item[1], args.episodes, item[0], len(todo)), enumerate(todo, 1)))
    print(f"done: {sum(ok)} evaluated, {len(ok) - sum(ok)} failed", flush=True)
    return 0 if all(ok) else 1


if __name__ == "__main__":
    raise SystemExit(main())
