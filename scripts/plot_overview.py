"""Draw the picture of the docs' home page: ReSkill's two levels and the residual, beside the
residual gate's weight over env steps (read from ``ResidualGate`` with the paper's constants).

Usage: ``python scripts/plot_overview.py [--out docs/images/overview.png]``.
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

from reskill_rl.agent.gate import PAPER_CENTER, PAPER_RATE, ResidualGate  # noqa: E402

BOXES = {  # name -> (x, y, label): the diagram's boxes, centres in axes units
    "hl": (0.17, 0.80, "high-level policy\n$\\pi_{HL}(g \\mid s_0)$\nevery H = 10 steps"),
    "prior": (0.50, 0.80, "skill prior (real NVP)\n$z = f^{-1}(g, s_0)$"),
    "decoder": (0.50, 0.47, "skill decoder\n$a'_t = p(a \\mid z, s_t)$"),
    "residual": (0.17, 0.47, "residual policy\n$\\delta_t \\sim \\pi_{LL}(s_t, z, a'_t)$"),
    "sum": (0.50, 0.17, "$a_t = \\mathrm{clip}(a'_t + w\\,\\delta_t)$"),
    "env": (0.85, 0.17, "env\n(MuJoCo Fetch)"),
}
ARROWS = [
    ("hl", "prior", "g"),
    ("prior", "decoder", "z"),
    ("decoder", "sum", "$a'_t$"),
    ("decoder", "residual", "z, $a'_t$"),
    ("residual", "sum", "$w\\,\\delta_t$"),
    ("sum", "env", "$a_t$"),
]


def draw_levels(ax) -> None:
    """The two levels: the high level picks a skill, decoder and gated residual act for H steps."""
    for x, y, label in BOXES.values():
        ax.add_patch(
            FancyBboxPatch((x - 0.14, y - 0.085), 0.28, 0.17, boxstyle="round,pad=0.01", fc="#eef3fb", ec="#335")
        )
        ax.text(x, y, label, ha="center", va="center", fontsize=8.5)
    for a, b, label in ARROWS:
        (xa, ya, _), (xb, yb, _) = BOXES[a], BOXES[b]
        start = (
            xa + 0.14 * np.sign(xb - xa) * (abs(xb - xa) > 0.01),
            ya - 0.085 * np.sign(ya - yb) * (abs(yb - ya) > 0.01),
        )
        end = (
            xb - 0.14 * np.sign(xb - xa) * (abs(xb - xa) > 0.01),
            yb + 0.085 * np.sign(ya - yb) * (abs(yb - ya) > 0.01),
        )
        ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=12, color="#335"))
        ax.text((start[0] + end[0]) / 2 + 0.01, (start[1] + end[1]) / 2 + 0.015, label, fontsize=8, color="#a33")
    ax.annotate(
        "$s_t$ every step, $s_0$ at each skill's start",
        xy=(0.85, 0.27),
        xytext=(0.85, 0.62),
        ha="center",
        fontsize=8,
        arrowprops=dict(arrowstyle="<|-", color="#777"),
        color="#555",
    )
    ax.set_xlim(0, 1)
    ax.set_ylim(0.05, 0.92)
    ax.axis("off")
    ax.set_title("ReSkill: skills from a prior, corrected by a gated residual", fontsize=10)


def draw_gate(ax) -> None:
    """``w`` of Eq. 4 against env steps, with the paper's ``C`` and ``k``."""
    gate = ResidualGate(PAPER_CENTER, PAPER_RATE)
    steps = np.linspace(0, 30_000, 301)
    ax.plot(steps / 1000, [gate.weight(x) for x in steps], color="#335")
    ax.axvline(PAPER_CENTER / 1000, color="#a33", ls="--", lw=1)
    ax.text(PAPER_CENTER / 1000 + 0.5, 0.08, f"C = {PAPER_CENTER / 1000:g}k", color="#a33", fontsize=8)
    ax.set_xlabel("env steps (thousands)")
    ax.set_ylabel("residual weight w")
    ax.set_title(f"the gate: $w = 1 / (1 + e^{{-k (x - C)}})$, k = {PAPER_RATE:g}", fontsize=10)
    ax.set_ylim(-0.02, 1.02)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/images/overview.png")
    args = parser.parse_args()
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [1.7, 1]})
    draw_levels(left)
    draw_gate(right)
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
