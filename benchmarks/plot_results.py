"""Results of the learning runs under one folder: one PNG with a panel per task, the paper's Figure 5,
the package's seed bands and a markdown table.

    python benchmarks/plot_results.py --root benchmarks/results --png docs/images/results.png \\
        --scripted benchmarks/results/scripted.json [--measure-scripted] \\
        --figure5 docs/images/figure5.png --seed-bands reskill_rl/assets/seed_bands.csv

Run folders are ``<root>/<task>/<setting>/seed<N>/`` as ``reskill train`` writes them (their
``metrics.csv`` and ``scalars.csv``, or an older folder's ``logs/``). The
scripted controllers' success rates (the dotted reference lines) come from ``--scripted`` if that
file exists; ``--measure-scripted`` measures them first, for the tasks present (runs the
simulator, ``--episodes`` per controller and task), and writes the file.

``--figure5`` is the paper's Figure 5 (``reskill_rl.analysis.figure5``): its four tasks, every
``reskill train --algo`` method's finished runs, cut at 1M env steps. ``--seed-bands`` is the
file ``reskill quickstart`` and ``reskill train`` draw a run's curve against
(``reskill_rl.analysis.seed_bands``); ``tests/test_seed_band.py`` fails until it is regenerated
after a run of the store finishes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from reskill_rl.analysis.figure5 import finished_runs, plot_figure5
from reskill_rl.analysis.results import find_runs, format_table, measure_scripted, plot_results, run_table
from reskill_rl.analysis.seed_bands import BANDS, write_seed_bands
from reskill_rl.cli.recipes import ALGOS


def scripted_rates(root: Path, path: Path, measure: bool, episodes: int) -> dict | None:
    """Task -> controller -> success rate: measured and written to ``path``, or read from it, or ``None``."""
    if measure:
        rates = measure_scripted(list(find_runs(root)), episodes=episodes)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rates, indent=2) + "\n")
        return rates
    return json.loads(path.read_text()) if path.is_file() else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", default="benchmarks/results")
    parser.add_argument("--png", default="docs/images/results.png")
    parser.add_argument("--scripted", default="benchmarks/results/scripted.json")
    parser.add_argument("--measure-scripted", action="store_true")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per controller and task when measuring")
    parser.add_argument("--figure5", default="docs/images/figure5.png", help="the four-panel Figure 5 (PNG)")
    parser.add_argument("--seed-bands", default=str(BANDS), help="the package's seed bands (CSV)")
    args = parser.parse_args()
    root = Path(args.root)
    scripted = scripted_rates(root, Path(args.scripted), args.measure_scripted, args.episodes)
    print(f"figure: {plot_results(root, args.png, scripted)}")
    print(f"Figure 5: {plot_figure5(finished_runs(root, list(ALGOS)), args.figure5)}")
    print(f"seed bands: {write_seed_bands(root, list(ALGOS), args.seed_bands)}\n")
    print(format_table(run_table(root)))


if __name__ == "__main__":
    main()
