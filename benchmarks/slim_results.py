"""Slim run folders for the results store (``reskill_rl.analysis.results_store``), and say its size.

    python benchmarks/slim_results.py                      # every run folder under benchmarks/results
    python benchmarks/slim_results.py --keep-checkpoints   # the same, every checkpoint left in place
    python benchmarks/slim_results.py benchmarks/results/slippery_push/sac/seed0

Each folder gets one ``scalars.csv`` of per-key means over 20,000 env steps (from ``scalars.csv`` or
TorchRL's older ``logs/``), a ``metrics.csv`` in float32 decimals, and loses everything else but
``config.json``, ``summary.json`` and the checkpoint of a headline or unfinished run. A folder a
running process holds is skipped and named. Slimming a slimmed folder changes nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reskill_rl.analysis.results_store import MAX_BYTES, slim_run, store_bytes
from reskill_rl.folder_lock import FolderInUse


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="*", type=Path, help="run folders (default: every one under --root)")
    parser.add_argument("--root", type=Path, default=Path("benchmarks/results"))
    parser.add_argument("--keep-checkpoints", action="store_true", help="remove no checkpoint")
    args = parser.parse_args()
    runs = args.runs or sorted(d for d in args.root.glob("*/*/seed*") if (d / "metrics.csv").is_file())
    skipped = 0
    for run in runs:
        try:
            removed = slim_run(run, keep_checkpoint=args.keep_checkpoints)
        except FolderInUse as error:
            print(f"{run}: skipped, {error}", file=sys.stderr)
            skipped += 1
            continue
        print(f"{run}: removed {', '.join(removed)}" if removed else f"{run}: slim")
    size = store_bytes(args.root)
    print(f"{args.root}: {size / 1e6:.1f} MB in the tree (at most {MAX_BYTES / 1e6:.0f} MB)")
    return 1 if skipped else 0


if __name__ == "__main__":
    sys.exit(main())
