"""The figures docs/*.md quote about runs hold against benchmarks/results, and cannot go unmarked.

Every sentence that quotes a run's curve carries a claim marker (``reskill_rl.analysis.claims``)
that is recomputed here from the run folders; the check is shown to fail on a misquote (a fake
results folder and a fake page), the markers to vanish from the rendered page, and a regex
guard to catch a sentence that quotes a rate and an env-step mark without one.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from reskill_rl.analysis.claims import (
    MARKER,
    ClaimError,
    check_markdown,
    parse_markdown,
    parse_marker,
    unmarked_figures,
)

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = [ROOT / "docs" / "agent.md", ROOT / "docs" / "baselines.md"]
"""The pages whose prose quotes the learning runs; the guard holds them to markers."""

NOT_FROM_THE_RESULTS = {
    # runs whose folders were never kept: nothing to recompute them from
    "with 0.61 the fully faded-in residual's noise wrecked": "an early tuning run, not kept",
    "With 0.2 the return rose to 17–21": "the same tuning run",
    "An earlier session's three runs, whose folders were not kept": "not kept, as it says",
    "`reskill quickstart` at 300k env steps took 5.2 min": "the quickstart's own run, not kept",
    "Its default is therefore 500k (about 9 minutes), where that run was at 0.95": "the same runs",
    "A 20k-step run (seed 0, Slippery Push, load average": "a smoke run of HAC, not kept",
    "A two-minute sanity run of SPiRL": "a smoke run on an easier env, not kept",
    # measured on a checkpoint or on episodes apart from the evaluation's, not logged
    "At 2M they stack 0.90, 0.85 and 0.62 of 40 episodes": "`reskill evaluate --outcomes`",
    "its own skill stacks 0%, with std 0.61 fresh each step": "`benchmarks/pyramid_release.py`",
    "It was not the Monte-Carlo estimate's noise": "divergence samples on states of a checkpoint",
    "with the fix the std falls to about 0.75 at 1M": "the checkpoint's log-std; no std is logged",
    "The residual's std falls from 0.2 to 0.07-0.09": "derived from the logged 4-d ll/entropy",
    # no run at all
    "DDPG, as in the paper, with its settings": "hyperparameters (gamma 0.98, buffer sizes)",
}
"""Sentences the guard flags that quote no figure of a stored run: a snippet of each, and why."""


# -- the pages -------------------------------------------------------------------------------------
@pytest.mark.parametrize("page", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_every_claim_in_the_docs_holds_against_the_results(page):
    text = page.read_text()
    assert check_markdown(text, RESULTS, page.name) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_results_pages_mark_their_curves(page):
    """Dozens of markers (so the check above is not vacuous), none at the start of a line (which
    would end the paragraph there), and no sentence quoting a rate and a step without one."""
    text = page.read_text()
    assert len(parse_markdown(text)) >= 60
    assert not re.search(r"^\s*<!--\s*claim", text, re.MULTILINE)
    flagged = [(line, sentence) for line, sentence in unmarked_figures(text) if not _allowed(sentence)]
    assert flagged == [], "\n".join(f"{page.name}:{line}: {sentence}" for line, sentence in flagged)


def test_each_allowed_sentence_is_still_there_once():
    """A stale entry (the sentence rewritten or marked since) fails, so the list stays short."""
    flagged = [sentence for page in PAGES for _, sentence in unmarked_figures(page.read_text())]
    for snippet in NOT_FROM_THE_RESULTS:
        assert sum(snippet in sentence for sentence in flagged) == 1, snippet


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_markers_do_not_render(page):
    """The page renders to the same HTML with its markers as without them, comments aside."""
    markdown = pytest.importorskip("markdown")
    extensions = ["tables", "attr_list", "md_in_html", "admonition", "toc"]
    text = page.read_text()
    with_markers = markdown.markdown(text, extensions=extensions)
    without = markdown.markdown(re.sub(r"[ \t]*" + MARKER.pattern, "", text, flags=re.DOTALL), extensions=extensions)
    assert _words(with_markers) == _words(without)


def _allowed(sentence: str) -> bool:
    return any(snippet in sentence for snippet in NOT_FROM_THE_RESULTS)


def _words(html: str) -> str:
    """The HTML without comments, whitespace runs as one space and none next to a tag."""
    text = re.sub(r"\s+", " ", re.sub(r"<!--.*?-->", " ", html, flags=re.DOTALL))
    return re.sub(r" ?(<[^>]*>) ?", r"\1", text)


# -- the check on a fake store ----------------------------------------------------------------------
def _fake_results(root: Path) -> Path:
    """Two seeds of ``task/setting``: success from float32 (0.8999999761581421 is 0.90) at every
    20k to 200k, and a per-window ``train/success_rate`` in ``scalars.csv``."""
    rates = {
        0: [0.0, 0.05, 0.3, 0.8999999761581421, 0.7, 0.95, 1.0, 0.8500000238418579, 0.9, 1.0, 1.0],
        1: [0.05, 0.0, 0.1, 0.2, 0.5, 0.6000000238418579, 0.9, 0.95, 1.0, 0.95, 1.0],
    }
    for seed, values in rates.items():
        run = root / "task" / "setting" / f"seed{seed}"
        run.mkdir(parents=True)
        rows = [f"{20_000 * i},{v!r},{10 * v:.2f}" for i, v in enumerate(values)]
        (run / "metrics.csv").write_text("env_steps,success_rate,episode_return\n" + "\n".join(rows) + "\n")
        scalars = [
            f"{20_000 * i},{key},{value}"
            for i, v in enumerate(values[1:], 1)
            for key, value in (("train/success_rate", v / 2), ("ll/loss", 3 * 10.0**-i))
        ]
        (run / "scalars.csv").write_text("env_steps,key,value\n" + "\n".join(scalars) + "\n")
    return root


TRUE_PAGE = "\n".join(
    [
        "# Runs",
        "",
        "Seed 0 first reached 0.9 at 60k, then 0.70-1.00, below 0.9 twice (0.70 at 80k, 0.85 at 140k)."
        " <!-- claim task/setting/seed0: first >=0.9 = 60k; range 80k.. = 0.70-1.00; count <0.9 80k.. = 2 -->",
        "It ended at 1.00 (last 5 mean 0.95; best 1.00),"
        " <!-- claim task/setting/seed0: final = 1.00; last 5 = 0.95; max = 1.00; end = 200k -->",
        "and seed 1 never fell below 0.90 after 120k."
        " <!-- claim task/setting/seed1: min 120k.. = 0.90; at 200k = 1.00 -->",
        "Over both seeds: 0.00-0.05 untrained, 0.70 and 0.50 at 80k, the mean curve first at 0.9 at 120k;",
        "the mean curve first at 0.5 at 60k. <!-- claim task/setting/seed0-1: at 0 = 0.00-0.05;"
        " at 80k = 0.70, 0.50; avg first >=0.9 = 120k; avg first >=0.5 = 60k; first >=1.5 = none -->",
        "Training success 0.45-0.50 per 20k over 140k-200k, the return 9.0 at 60k."
        " <!-- claim task/setting/seed0,1 train/success_rate: means 20k 140k..200k = 0.45-0.50;"
        " avg mean 180k..200k = 0.49 --><!-- claim task/setting/seed0 episode_return: at 60k = 9.0 -->",
        "A loss of 3e-3 at 60k. <!-- claim task/setting/seed0 ll/loss: at 60k = 3e-3; max <= 0.3 -->",
        "",
    ]
)


def test_a_page_that_agrees_with_the_results_passes(tmp_path):
    root = _fake_results(tmp_path)
    assert check_markdown(TRUE_PAGE, root) == []
    assert [claim.seeds for claim in parse_markdown(TRUE_PAGE)][-4] == (0, 1)


@pytest.mark.parametrize(
    ("true", "misquote"),
    [
        ("first >=0.9 = 60k", "first >=0.9 = 80k"),  # the first evaluation at 0.9 (float32 0.8999999)
        ("range 80k.. = 0.70-1.00", "range 80k.. = 0.90-1.00"),  # "0.9 or above from 60k"
        ("count <0.9 80k.. = 2", "count <0.9 80k.. = 1"),
        ("last 5 = 0.95", "last 5 = 0.96"),
        ("final = 1.00", "final = 0.95"),
        ("max = 1.00", "max = 0.95"),
        ("end = 200k", "end = 220k"),
        ("min 120k.. = 0.90", "min 120k.. = 0.95"),
        ("at 0 = 0.00-0.05", "at 0 = 0.00"),  # the seeds' range, not one value
        ("at 80k = 0.70, 0.50", "at 80k = 0.50, 0.70"),  # per seed, in order
        ("avg first >=0.9 = 120k", "avg first >=0.9 = 100k"),
        ("first >=1.5 = none", "first >=1.5 = 20k"),
        ("means 20k 140k..200k = 0.45-0.50", "means 20k 140k..200k = 0.40-0.50"),
        ("avg mean 180k..200k = 0.49", "avg mean 180k..200k = 0.50"),
        ("at 60k = 9.0", "at 60k = 9.5"),
        ("at 60k = 3e-3", "at 60k = 3e-2"),
        ("max <= 0.3", "max <= 0.2"),
    ],
)
def test_the_check_fails_on_a_page_that_misquotes_a_csv(tmp_path, true, misquote):
    root = _fake_results(tmp_path)
    assert TRUE_PAGE.count(true) == 1
    failures = check_markdown(TRUE_PAGE.replace(true, misquote), root, "page.md")
    assert len(failures) == 1 and misquote in failures[0] and failures[0].startswith("page.md:")


@pytest.mark.parametrize(
    ("marker", "reason"),
    [
        ("<!-- claim task/setting/seed2: final = 1.00 -->", "seed2"),  # no such run
        ("<!-- claim task/other/seed0: final = 1.00 -->", "other"),
        ("<!-- claim task/setting/seed0: at 70k = 0.90 -->", "no evaluation at 70000"),
        ("<!-- claim task/setting/seed0 hl/std: final = 0.5 -->", "hl/std"),  # not logged
        ("<!-- claim task/setting/seed0: best = 1.00 -->", "cannot read statement"),
        ("<!-- claim task/setting: final = 1.00 -->", "is not"),
        ("<!-- claim task/setting/seed0-1: at 0 = 0.00, 0.05, 0.10 -->", "3 values for 2 runs"),
        ("<!-- claim task/setting/seed0: min 300k.. = 0.00 -->", "nothing logged in 300k.."),
    ],
)
def test_a_marker_naming_what_is_not_there_fails(tmp_path, marker, reason):
    failures = check_markdown(f"Text. {marker}\n", _fake_results(tmp_path))
    assert len(failures) == 1 and reason in failures[0], failures


def test_rates_compare_as_the_docs_print_them(tmp_path):
    """A float32 rate reads at the decimals written: 0.8999999761581421 is 0.90 and 0.9, not 0.89;
    a bound is read at two decimals at least, so 0.85 is not >= 0.9."""
    root = _fake_results(tmp_path)
    holds = "<!-- claim task/setting/seed0: at 60k = 0.90; at 60k = 0.9; at 60k >= 0.90; at 140k = 0.85 -->"
    assert check_markdown(holds, root) == []
    for wrong in ("at 60k = 0.89", "at 140k >= 0.9", "at 140k = 0.8"):
        assert len(check_markdown(f"<!-- claim task/setting/seed0: {wrong} -->", root)) == 1, wrong


def test_a_marker_is_read_into_runs_metric_and_statements():
    claim = parse_marker("table_cleanup/block+hl_entropy/seed0-2 train/success_rate: at 1M = 0.90; final = 1.00", 7)
    assert (claim.task, claim.setting, claim.seeds, claim.metric, claim.line) == (
        "table_cleanup",
        "block+hl_entropy",
        (0, 1, 2),
        "train/success_rate",
        7,
    )
    assert claim.statements == ("at 1M = 0.90", "final = 1.00")
    assert parse_marker("a/b/seed0,2: final = 1.00").seeds == (0, 2)
    with pytest.raises(ClaimError):
        parse_marker("a/b/seed0: final is 1.00")


# -- the guard -------------------------------------------------------------------------------------
def test_the_guard_flags_an_unmarked_curve_figure_and_nothing_else():
    page = """# A page

Seed 0 reached 0.85 at 520k. Seed 1 was at 0.9 or above from 1.52M. <!-- claim t/s/seed1: min 1.52M.. >= 0.90 -->
- A list item: best 1.00 by 2M,
  then lower.
- Batches of 4,000 env steps, lr 3e-4.

| task | success at 1M |
| --- | --- |
| t | 0.85 |

```bash
reskill train --env-steps 1000000   # 0.85 at 520k
```
"""
    flagged = [sentence for _, sentence in unmarked_figures(page)]
    assert flagged == ["Seed 0 reached 0.85 at 520k.", "- A list item: best 1.00 by 2M, then lower."]
