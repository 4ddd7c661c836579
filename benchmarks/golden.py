"""Behaviour must not change: the same short seeded runs at a base commit and in this checkout, compared exactly.

    python benchmarks/golden.py --base a905cb1          # about 5-10 minutes on 2 cores
    python benchmarks/golden.py --base a905cb1 --only reskill

The base commit is checked out into a git worktree (``--work``/base) and imported from there
(``PYTHONPATH``), so both sides run on the same machine with the same installed packages; the other
side is this checkout's working tree, uncommitted changes included (or ``--head COMMIT``, checked out
the same way). Each run trains on Slippery
Push with seed 0 (ReSkill 20k env steps with 1 collector worker; SAC and SPiRL 4k) and is compared
on three things, each exactly:

- ``metrics.csv``: every evaluation row, wall-clock columns left out, values compared as float32
  (so ``0.05`` and float32's ``0.05000000074505806`` are the same number);
- the logged scalars (TorchRL's CSV logger folder ``logs/`` or one ``scalars.csv`` of
  ``env_steps,key,value`` rows), timing keys left out;
- a digest of the final weights: SHA-256 over the sorted SHA-256s of every tensor (dtype, shape,
  bytes) of the checkpoint's agent, so renamed keys or a new checkpoint layout do not matter but
  any changed number does.

Compare on one machine only: contacts amplify float rounding, so a golden file from another CPU
can differ. Exits 1 on any difference, naming the first differing row, key or digest.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
RUNS = {
    "reskill": ["--task", "slippery_push", "--env-steps", "20000", "--workers", "1"],
    "sac": ["--algo", "sac", "--task", "slippery_push", "--env-steps", "4000"],
    "spirl": ["--algo", "spirl", "--task", "slippery_push", "--env-steps", "4000"],
}
"""Golden run name -> its ``reskill train`` arguments (seed 0 is added)."""
BOOTSTRAP = """
import importlib.util, pathlib, sys
source = pathlib.Path(sys.argv[1])
init = source / "recipes" / "__init__.py"
if init.is_file():  # a tree whose recipes are top-level: map them to reskill_rl.recipes, as its install does
    locations = [str(init.parent)]
    spec = importlib.util.spec_from_file_location("reskill_rl.recipes", init, submodule_search_locations=locations)
    sys.modules[spec.name] = module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
from reskill_rl.cli import main
sys.exit(main(sys.argv[2:]))
"""
"""``reskill train`` with the package of the tree ``argv[1]`` (on ``PYTHONPATH``), whichever layout it has."""
TIMING = ("wall_time", "per_s", "time_s", "duration")
"""A metrics column or scalar key containing one of these is a clock reading: left out."""


def checkout(base: str, where: Path) -> Path:
    """A detached git worktree of ``base`` at ``where`` (reused when it is already at ``base``)."""
    commit = subprocess.run(["git", "rev-parse", base], cwd=REPO, check=True, capture_output=True, text=True).stdout
    if (where / ".git").exists():
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, check=True, capture_output=True, text=True)
        if head.stdout == commit:
            return where
        subprocess.run(["git", "worktree", "remove", "--force", str(where)], cwd=REPO, check=True)
    subprocess.run(
        ["git", "worktree", "add", "--detach", "--force", str(where), commit.strip()],
        cwd=REPO,
        check=True,
        capture_output=True,
    )
    return where


def train(source: Path, name: str, out: Path) -> Path:
    """Run golden run ``name`` with the package of ``source`` into ``out`` (made afresh); returns ``out``."""
    if out.exists():
        subprocess.run(["rm", "-rf", str(out)], check=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(source), OMP_NUM_THREADS="1")
    command = [sys.executable, "-c", BOOTSTRAP, str(source), "train", *RUNS[name], "--seed", "0", "--out", str(out)]
    with open(f"{out}.log", "w") as log:
        code = subprocess.run(command, cwd=source, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    if code:
        raise SystemExit(f"{name} at {source} exited with {code}; see {out}.log")
    return out


def is_timing(name: str) -> bool:
    return any(word in name for word in TIMING)


def metrics_rows(run: Path) -> list[dict[str, np.float32]]:
    """``metrics.csv`` as rows of float32 values, clock columns left out."""
    with open(run / "metrics.csv", newline="") as file:
        return [
            {key: np.float32(value) for key, value in row.items() if not is_timing(key) and value != ""}
            for row in csv.DictReader(file)
        ]


def scalars(run: Path) -> dict[str, list[tuple[int, np.float32]]]:
    """Every logged scalar as ``key -> [(step, value), ...]``, from ``scalars.csv`` or the ``logs/`` folder."""
    found: dict[str, list[tuple[int, np.float32]]] = {}
    if (run / "scalars.csv").is_file():
        with open(run / "scalars.csv", newline="") as file:
            for row in csv.DictReader(file):
                found.setdefault(row["key"], []).append((int(row["env_steps"]), np.float32(row["value"])))
    for folder in sorted(run.glob("logs/*/scalars")):
        for path in sorted(folder.rglob("*.csv")):
            key = str(path.relative_to(folder).with_suffix(""))
            with open(path, newline="") as file:
                found[key] = [(int(float(step)), np.float32(value)) for step, value in csv.reader(file)]
    return {key: values for key, values in found.items() if not is_timing(key)}


def weights_digest(run: Path) -> tuple[str, int]:
    """SHA-256 over the sorted per-tensor SHA-256s of the final checkpoint's agent, and the tensor count."""
    from reskill_rl.training.checkpoints import read_checkpoint  # either checkpoint format, base's or head's

    payload = read_checkpoint(run)
    tensors: list[torch.Tensor] = []

    def walk(value) -> None:
        if isinstance(value, torch.Tensor):
            tensors.append(value)
        elif isinstance(value, dict):
            for item in value.values():
                walk(item)
        elif isinstance(value, list | tuple):
            for item in value:
                walk(item)

    walk(payload.get("agent", payload))
    digests = sorted(
        hashlib.sha256(f"{t.dtype}{tuple(t.shape)}".encode() + t.detach().contiguous().numpy().tobytes()).hexdigest()
        for t in tensors
    )
    return hashlib.sha256("".join(digests).encode()).hexdigest(), len(tensors)


def first_difference(base, head, what: str) -> str | None:
    """A sentence naming the first place where ``base`` and ``head`` differ, or ``None``."""
    if isinstance(base, dict):
        if set(base) != set(head):
            return f"{what}: keys differ ({sorted(set(base) ^ set(head))})"
        return next((d for key in base if (d := first_difference(base[key], head[key], f"{what}[{key}]"))), None)
    if isinstance(base, list):
        if len(base) != len(head):
            return f"{what}: {len(base)} rows at the base, {len(head)} here"
        return next(
            (
                d
                for i, (b, h) in enumerate(zip(base, head, strict=True))
                if (d := first_difference(b, h, f"{what}[{i}]"))
            ),
            None,
        )
    return None if base == head else f"{what}: {base} at the base, {head} here"


def compare(name: str, base: Path, head: Path) -> list[str]:
    """The differences of golden run ``name`` (empty when equal); prints one line per check."""
    problems = []
    for check, read in (("metrics", metrics_rows), ("scalars", scalars), ("weights", weights_digest)):
        b, h = read(base), read(head)
        difference = first_difference(
            list(b) if check == "weights" else b, list(h) if check == "weights" else h, f"{name} {check}"
        )
        size = (
            f"{b[1]} tensors {b[0][:12]}"
            if check == "weights"
            else f"{len(b)} {'rows' if check == 'metrics' else 'keys'}"
        )
        print(f"{name:8s} {check:8s} {'equal' if difference is None else 'DIFFERENT':9s} {size}")
        if difference:
            problems.append(difference)
    return problems


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", required=True, help="the commit to compare against (before the change)")
    parser.add_argument(
        "--head",
        default=None,
        help="a commit (or a folder holding a copy of the tree) to compare instead of this working tree",
    )
    parser.add_argument("--only", default=",".join(RUNS), help=f"comma-separated runs of {', '.join(RUNS)}")
    parser.add_argument("--compare-only", action="store_true", help="compare the runs already in --work, train none")
    parser.add_argument("--work", type=Path, default=Path("/tmp/reskill_golden"), help="worktree and run folders")
    args = parser.parse_args()
    names = args.only.split(",")
    unknown = set(names) - set(RUNS)
    if unknown:
        raise SystemExit(f"unknown golden runs {sorted(unknown)}; runs: {', '.join(RUNS)}")
    base = checkout(args.base, args.work / "base")
    if args.head is None or Path(args.head).is_dir():
        head = REPO if args.head is None else Path(args.head).resolve()
    else:
        head = checkout(args.head, args.work / "head")
    jobs = [
        (source, name, args.work / "runs" / side / name)
        for name in names
        for side, source in (("base", base), ("head", head))
    ]
    if not args.compare_only:
        with ThreadPoolExecutor(2) as pool:
            list(pool.map(lambda job: train(*job), jobs))
    problems = [
        p
        for name in names
        for p in compare(name, args.work / "runs" / "base" / name, args.work / "runs" / "head" / name)
    ]
    for problem in problems:
        print(problem)
    print("golden runs equal" if not problems else f"{len(problems)} difference(s)")
    raise SystemExit(1 if problems else 0)


if __name__ == "__main__":
    main()
