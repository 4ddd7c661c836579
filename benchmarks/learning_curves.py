"""Learning curves over seeds: ``reskill train`` per (task, seed), then one PNG of success rates.

    python benchmarks/learning_curves.py --tasks slippery_push,table_cleanup --seeds 0,1,2 \\
        --env-steps 300000 --parallel 2 --out runs/curves --png docs/images/learning_curves.png

Runs are separate ``reskill train`` processes (``--parallel`` at a time, one torch thread each). A
run folder whose ``summary.json`` already has the budget is kept, and one with a checkpoint is
resumed, so a killed sweep continues where it stopped and a finished one can be extended. The PNG has one panel per task (mean over seeds, band from the worst to the best seed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def run(task: str, seed: int, env_steps: int, out: Path) -> dict:
    folder = out / f"{task}_seed{seed}"
    summary = folder / "summary.json"
    if not summary.is_file() or json.loads(summary.read_text())["env_steps"] < env_steps:
        env = dict(os.environ, OMP_NUM_THREADS="1")
        command = [sys.executable, "-m", "reskill_rl.cli", "train", "--task", task, "--seed", str(seed),
                   "--env-steps", str(env_steps)]
        command += ["--resume", str(folder)] if (folder / "checkpoint.pt").is_file() else ["--out", str(folder)]
        with open(out / f"{task}_seed{seed}.log", "w") as log:
            subprocess.run(command, check=True, stdout=log, stderr=subprocess.STDOUT, env=env)
    return json.loads((folder / "summary.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="slippery_push,table_cleanup")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--env-steps", type=int, default=300_000)
    parser.add_argument("--parallel", type=int, default=2)
    parser.add_argument("--out", default="runs/curves")
    parser.add_argument("--png", default="docs/images/learning_curves.png")
    args = parser.parse_args()
    tasks, seeds = args.tasks.split(","), [int(s) for s in args.seeds.split(",")]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(task, seed) for task in tasks for seed in seeds]
    with ThreadPoolExecutor(args.parallel) as pool:
        summaries = list(pool.map(lambda job: run(*job, args.env_steps, out), jobs))
    for (task, seed), summary in zip(jobs, summaries):
        print(f"{task} seed {seed}: final success {summary['final_success_rate']:.2f}, best {summary['best_success_rate']:.2f}, "
              f"{summary['env_steps']} env steps in {summary['wall_time_s'] / 60:.1f} min")

    import matplotlib

    matplotlib.use("Agg")
    from reskill_rl.analysis.learning_curves import plot_learning_curves

    for task in tasks:
        plot_learning_curves({"ReSkill": [out / f"{task}_seed{s}" for s in seeds]}, out / f"{task}.png",
                             title=task.replace("_", " "), target=0.9)
    _combine([out / f"{task}.png" for task in tasks], Path(args.png))
    print(f"curves: {args.png}")


def _combine(pngs: list[Path], target: Path) -> None:
    """Side by side, one image."""
    from PIL import Image

    images = [Image.open(p) for p in pngs]
    canvas = Image.new("RGB", (sum(i.width for i in images), max(i.height for i in images)), "white")
    x = 0
    for image in images:
        canvas.paste(image, (x, 0))
        x += image.width
    target.parent.mkdir(parents=True, exist_ok=True)
    canvas.save(target)


if __name__ == "__main__":
    main()
