"""Figures the docs quote about runs, as markers that are recomputed from the run folders.

A sentence of ``docs/*.md`` that quotes a learning curve carries an HTML comment right after it,
on the same line (a comment that starts a line would end the paragraph), naming the runs and
what the sentence says about them::

    ... then 0.70-1.00 from 1.54M. <!-- claim pyramid_stack/block/seed0: range 1.54M.. = 0.70-1.00 -->

:func:`check_markdown` recomputes every marker from ``benchmarks/results``, so prose cannot drift
from the curves it describes. A marker is ``<!-- claim RUNS [METRIC]: STATEMENT; STATEMENT ... -->``:

- ``RUNS``: ``task/setting/seed0``, ``.../seed0,2`` or ``.../seed0-2``, run folders under the root.
- ``METRIC``: a ``metrics.csv`` column (``success_rate``, the default, or ``episode_return``) or
  a logged scalar (``train/success_rate``, ``hl/std``, ``spirl/alpha``).
- ``STATEMENT``: ``[avg] STAT [WINDOW] OP VALUE``, on each seed's curve, or with ``avg`` on the
  seeds' mean curve over the env steps they share (for ``mean`` and ``means``: the mean over
  seeds of each seed's figure), as ``reskill compare`` averages seeds.
- ``STAT``: ``at STEP`` (the value logged at that env step), ``final``, ``end`` (the last env
  step logged: where a run was cut), ``min``, ``max``, ``range`` (min and max), ``mean``,
  ``means STEP`` (the lowest and highest mean over the spans ``(A, A + STEP]``, ``(A + STEP, A + 2
  STEP]``, ... from the window's start A or 0: a noisy log, smoothed), ``last K`` (mean of the
  last K), ``first >=X`` (the first env step whose value is so; ``none`` if never) or ``count
  <X`` (how many values are so); ``first`` and ``count`` take any of ``< <= > >=``.
- ``WINDOW``: ``A..B``, ``A..`` or ``..B`` in env steps, both ends included. ``OP``: ``= >= <= > <``.
- ``VALUE``: a number (every seed's), ``LO-HI`` (over all seeds together, the lowest and the
  highest), ``none``, or a comma list with one of those per seed. Steps are written ``800``,
  ``520k``, ``1.52M``.

Figures compare as the docs print them: the computed one rounded to the decimals written (at
least two against a bound; ``3e-5`` to its significant digits), so ``0.8999999761581421`` reads
``0.90`` and env step 1148000 reads ``1.15M``; ``first`` and ``count`` take a value within 1e-6 of X as X.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reskill_rl.training.run_logger import read_scalars

METRICS = "metrics.csv"

DEFAULT_METRIC = "success_rate"

MARKER = re.compile(r"<!--\s*claim\s+(.*?)-->", re.DOTALL)
"""A claim marker in markdown; group 1 is its body (``RUNS ...: STATEMENTS``)."""

_RUNS = re.compile(r"(?P<task>[\w.-]+)/(?P<setting>[\w.+-]+)/seed(?P<seeds>\d+(?:-\d+|(?:,\d+)*))")
_NUM = r"-?\d+(?:\.\d+)?(?:e-?\d+)?"
_STEP = r"\d+(?:\.\d+)?[kM]?"
_STATEMENT = re.compile(
    rf"^(?P<avg>avg\s+)?(?P<stat>at\s+(?P<at>{_STEP})|final|end|min|max|range|means\s+(?P<by>{_STEP})|mean"
    rf"|last\s+(?P<last>\d+)"
    rf"|(?P<kind>first|count)\s*(?P<test><=|>=|<|>)\s*(?P<mark>{_NUM}))"
    rf"\s*(?P<window>(?P<lo>{_STEP})?\.\.(?P<hi>{_STEP})?)?"
    rf"\s*(?P<op>>=|<=|=|<|>)\s*(?P<value>.+?)$"
)
_OPS = {
    "=": lambda a, b: a == b,
    ">=": lambda a, b: a >= b,
    "<=": lambda a, b: a <= b,
    ">": lambda a, b: a > b,
    "<": lambda a, b: a < b,
}


class ClaimError(ValueError):
    """A marker that cannot be read, or names runs or evaluations that do not exist."""


@dataclass(frozen=True)
class Claim:
    """One marker: its runs (folders under the results root), metric, and statements."""

    text: str
    """The marker's body, its whitespace collapsed."""
    line: int
    """1-based line of the markdown where the marker starts."""
    task: str
    setting: str
    seeds: tuple[int, ...]
    metric: str
    statements: tuple[str, ...]


def read_series(run_dir: str | Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``(env_steps, values)`` of one run's ``metric``: a ``metrics.csv`` column (one row per
    evaluation) or else a logged scalar (:func:`~reskill_rl.training.run_logger.read_scalars`:
    ``scalars.csv`` or an older folder's ``logs/``). The one place that knows the results' file layout."""
    run_dir = Path(run_dir)
    with (run_dir / METRICS).open() as handle:
        rows = list(csv.DictReader(handle))
    if rows and metric in rows[0]:
        return np.array([float(r["env_steps"]) for r in rows]), np.array([float(r[metric]) for r in rows])
    logged = read_scalars(run_dir, [metric]).get(metric)
    if logged is None:
        raise ClaimError(f"{run_dir}: no {metric!r} in {METRICS} nor among its logged scalars")
    return logged[0].astype(float), logged[1]


def parse_markdown(text: str) -> list[Claim]:
    """Every claim marker of a markdown text, in order."""
    return [parse_marker(m.group(1), text.count("\n", 0, m.start()) + 1) for m in MARKER.finditer(text)]


def parse_marker(body: str, line: int = 0) -> Claim:
    """One marker's body, ``RUNS [METRIC]: STATEMENT; ...``; :class:`ClaimError` if malformed."""
    text = " ".join(body.split())
    head, sep, tail = text.partition(":")
    words = head.split()
    runs = _RUNS.fullmatch(words[0]) if words else None
    if not sep or runs is None:
        raise ClaimError(f"line {line}: {text!r} is not 'task/setting/seedN [metric]: statements'")
    if len(words) > 2:
        raise ClaimError(f"line {line}: {text!r}: more than one metric in {words[1:]}")
    seeds_text = runs["seeds"]
    if "-" in seeds_text:
        first, last = map(int, seeds_text.split("-"))
        seeds = tuple(range(first, last + 1))
    else:
        seeds = tuple(int(s) for s in seeds_text.split(","))
    statements = tuple(s.strip() for s in tail.split(";") if s.strip())
    if not statements:
        raise ClaimError(f"line {line}: {text!r} states nothing")
    for statement in statements:
        if not _STATEMENT.match(statement):
            raise ClaimError(f"line {line}: cannot read statement {statement!r} of {text!r}")
    return Claim(
        text,
        line,
        runs["task"],
        runs["setting"],
        seeds,
        words[1] if len(words) > 1 else DEFAULT_METRIC,
        statements,
    )


def steps_value(text: str) -> int:
    """``"800"``, ``"520k"``, ``"1.52M"`` -> env steps."""
    scale = {"k": 1_000, "M": 1_000_000}.get(text[-1], 1)
    return round(float(text.rstrip("kM")) * scale)


def check_claim(claim: Claim, root: str | Path) -> list[str]:
    """The statements of ``claim`` that the runs under ``root`` contradict, each with what they
    show; ``[]`` when all hold. Missing runs or evaluations are failures too."""
    try:
        series = [read_series(Path(root) / claim.task / claim.setting / f"seed{s}", claim.metric) for s in claim.seeds]
    except (OSError, ClaimError) as error:
        return [f"{claim.text}: {error}"]
    failures = []
    for statement in claim.statements:
        try:
            problem = _check_statement(statement, series)
        except ClaimError as error:
            problem = str(error)
        if problem:
            failures.append(f"{claim.task}/{claim.setting} seeds {list(claim.seeds)} {statement!r}: {problem}")
    return failures


def check_markdown(text: str, root: str | Path, name: str = "markdown") -> list[str]:
    """Every failed statement of every marker in ``text`` (unreadable markers included), as
    ``name:line: ...`` messages; ``[]`` when the text agrees with the runs under ``root``."""
    failures = []
    for match in MARKER.finditer(text):
        line = text.count("\n", 0, match.start()) + 1
        try:
            claim = parse_marker(match.group(1), line)
        except ClaimError as error:
            failures.append(f"{name}:{line}: {error}")
            continue
        failures += [f"{name}:{line}: {failure}" for failure in check_claim(claim, root)]
    return failures


def _mean_curve(series: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The seeds' mean curve, on the env steps all of them have."""
    shared = series[0][0]
    for steps, _ in series[1:]:
        shared = np.intersect1d(shared, steps)
    return shared, np.mean([values[np.searchsorted(steps, shared)] for steps, values in series], axis=0)


def _check_statement(statement: str, series: list[tuple[np.ndarray, np.ndarray]]) -> str | None:
    m = _STATEMENT.match(statement)
    if m["avg"] and m["stat"].split()[0] in ("mean", "means"):  # per-seed windows, then their mean
        spans = [_span_means(m, steps, values) for steps, values in series]
        shared = sorted(set.intersection(*(set(s) for s in spans)))
        if not shared:
            raise ClaimError("the seeds share no span")
        means = [float(np.mean([s[b] for s in spans])) for b in shared]
        results = [(min(means), max(means)) if m["by"] else means[0]]
    else:
        if m["avg"]:
            series = [_mean_curve(series)]
        results = [_stat(m, steps, values) for steps, values in series]
    op, written = m["op"], m["value"].strip()
    is_steps = m["kind"] == "first" or m["stat"] == "end"
    expected = [_parse_value(v.strip(), is_steps) for v in written.split(",")]
    shown = ", ".join(_show(r, is_steps) for r in results)
    if len(expected) == 1 and isinstance(expected[0], tuple) and len(results) > 1:  # LO-HI over all seeds
        lows = [r[0] if isinstance(r, tuple) else r for r in results]
        highs = [r[1] if isinstance(r, tuple) else r for r in results]
        if None in lows:
            return f"got {shown}"
        results = [(min(lows), max(highs))]
    elif len(expected) == 1:
        expected = expected * len(results)
    if len(expected) != len(results):
        return f"{len(expected)} values for {len(results)} runs"
    ok = all(_holds(r, op, e, is_steps) for r, e in zip(results, expected, strict=True))
    return None if ok else f"got {shown}"


def _stat(m: re.Match, steps: np.ndarray, values: np.ndarray):
    """A statement's statistic on one series: a float, a ``(min, max)`` pair, an env step or ``None``."""
    if m["at"]:
        step = steps_value(m["at"])
        hit = np.flatnonzero(steps == step)
        if not hit.size:
            raise ClaimError(f"no evaluation at {step} env steps")
        return float(values[hit[-1]])
    if m["window"]:
        lo = steps_value(m["lo"]) if m["lo"] else -np.inf
        hi = steps_value(m["hi"]) if m["hi"] else np.inf
        keep = (steps >= lo) & (steps <= hi)
        steps, values = steps[keep], values[keep]
    if not values.size:
        raise ClaimError(f"nothing logged in {m['window']}")
    stat = m["stat"].split()[0]
    if m["kind"]:
        mark = float(m["mark"])
        hits = _OPS[m["test"]](np.where(np.abs(values - mark) <= 1e-6, mark, values), mark)  # float32 0.9 is 0.9
        if m["kind"] == "count":
            return float(hits.sum())
        return int(steps[np.flatnonzero(hits)[0]]) if hits.any() else None
    if stat == "means":
        means = list(_span_means(m, steps, values).values())
        return float(min(means)), float(max(means))
    if stat == "last":
        return float(values[-int(m["last"]) :].mean())
    if stat == "end":
        return int(steps[-1])
    return {
        "final": lambda: float(values[-1]),
        "min": lambda: float(values.min()),
        "max": lambda: float(values.max()),
        "mean": lambda: float(values.mean()),
        "range": lambda: (float(values.min()), float(values.max())),
    }[stat]()


def _span_means(m: re.Match, steps: np.ndarray, values: np.ndarray) -> dict[int, float]:
    """Span index -> mean of the values in it, for ``means BY`` (spans ``(A + i BY, A + (i + 1) BY]``:
    batches are logged at their last env step) or ``mean`` (one span, the window, ends included)."""
    lo = steps_value(m["lo"]) if m["lo"] else -np.inf
    hi = steps_value(m["hi"]) if m["hi"] else np.inf
    if not m["by"]:
        keep = (steps >= lo) & (steps <= hi)
        if not keep.any():
            raise ClaimError(f"nothing logged in {m['window'] or 'the run'}")
        return {0: float(values[keep].mean())}
    start = 0 if lo == -np.inf else lo
    keep = (steps > start) & (steps <= hi)
    if not keep.any():
        raise ClaimError(f"nothing logged in ({start:g}, {hi:g}]")
    spans = (steps[keep] - start - 1) // steps_value(m["by"])
    return {int(b): float(values[keep][spans == b].mean()) for b in np.unique(spans)}


def _parse_value(text: str, is_steps: bool) -> str | tuple[str, str] | None:
    """A written value: a number or step count (kept as text, for its precision), a ``(lo, hi)``
    pair of them, or ``None`` for ``none``."""
    if text == "none":
        return None
    pattern = _STEP if is_steps else _NUM
    pair = re.fullmatch(rf"({pattern})-({pattern})", text)
    if pair:
        return pair.group(1), pair.group(2)
    if not re.fullmatch(pattern, text):
        raise ClaimError(f"cannot read value {text!r}")
    return text


def _holds(result, op: str, expected, is_steps: bool) -> bool:
    if expected is None or result is None:
        return op == "=" and expected is None and result is None
    if isinstance(expected, tuple):  # LO-HI: the lowest and highest must be these
        lo, hi = result if isinstance(result, tuple) else (result, result)
        return op == "=" and _holds(lo, "=", expected[0], is_steps) and _holds(hi, "=", expected[1], is_steps)
    if isinstance(result, tuple):  # a range against one number: both ends (= ), or the end that bounds
        lo, hi = result
        ends = {"=": (lo, hi), ">=": (lo,), ">": (lo,), "<=": (hi,), "<": (hi,)}[op]
        return all(_holds(end, op, expected, is_steps) for end in ends)
    if is_steps:  # to the written unit and decimals: 1148000 reads "1.15M"
        unit = {"k": 1_000, "M": 1_000_000}.get(expected[-1], 1)
        return _OPS[op](round(round(result / unit, _decimals(expected.rstrip("kM"))) * unit), steps_value(expected))
    if "e" in expected:  # 3e-05, 1.5e4: to the written significant digits
        mantissa = expected.partition("e")[0]
        return _OPS[op](float(f"{result:.{_decimals(mantissa)}e}"), float(expected))
    decimals = _decimals(expected) if op == "=" else max(2, _decimals(expected))
    return _OPS[op](round(float(f"{result:.{decimals}f}"), decimals), float(expected))


def _decimals(text: str) -> int:
    return len(text.partition(".")[2])


def _show(result, is_steps: bool) -> str:
    if result is None:
        return "none"
    if isinstance(result, tuple):
        return "-".join(_show(r, is_steps) for r in result)
    if is_steps:
        return _format_steps(result)
    return f"{result:.4g}" if abs(result) >= 10 else f"{result:.3f}"


def _format_steps(steps: int) -> str:
    if steps >= 1_000_000:
        return f"{steps / 1_000_000:.2f}".rstrip("0").rstrip(".") + "M"
    return f"{steps / 1_000:g}k" if steps >= 1_000 else str(steps)


_RATE = re.compile(r"(?<![\d.])(?:0\.\d\d|1\.00)(?![\d])")
_STEP_MARK = re.compile(r"(?<![\w.])\d+(?:\.\d+)?[kM](?![\w])")
_SENTENCE_END = re.compile(r"(?<=[.!?])\s+(?!<!--)|(?<=-->)\s+")


def sentences(text: str) -> Iterator[tuple[int, str]]:
    """``(line, sentence)`` for the prose of a markdown text, ``line`` where its paragraph or list
    item starts: not code blocks, tables or headings; a claim marker right after a sentence stays
    with it."""
    block: list[str] = []
    start = 0
    fenced = False

    def flush() -> Iterator[tuple[int, str]]:
        if block:
            paragraph = " ".join(block)
            markers = MARKER.findall(paragraph)  # set aside, so that no sentence ends inside one
            held = MARKER.sub("<!--\0-->", paragraph)
            for part in _SENTENCE_END.split(held):
                if part.strip():
                    yield start, re.sub("<!--\0-->", lambda _: f"<!-- claim {markers.pop(0)}-->", part.strip())
        block.clear()

    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if line.startswith(("```", "~~~")):
            fenced = not fenced
            yield from flush()
            continue
        if fenced or not line or line.startswith(("|", "#", "![")):
            yield from flush()
            continue
        if line.startswith(("- ", "* ")) or re.match(r"\d+\. ", line):
            yield from flush()
        if not block:
            start = number
        block.append(line)
    yield from flush()


def unmarked_figures(text: str) -> list[tuple[int, str]]:
    """Sentences that look like they quote a run's curve (a rate such as ``0.85`` or ``1.00``
    and an env-step mark such as ``520k`` or ``1.52M``) but carry no claim marker."""
    return [
        (line, sentence)
        for line, sentence in sentences(text)
        if _RATE.search(MARKER.sub("", sentence))
        and _STEP_MARK.search(MARKER.sub("", sentence))
        and not MARKER.search(sentence)
    ]


def main(argv: list[str] | None = None) -> int:
    """``python -m reskill_rl.analysis.claims [--root DIR] FILE.md ...``: print every failed claim
    and every sentence quoting figures without a marker; exit 1 if there is any."""
    import argparse

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--root", type=Path, default=Path("benchmarks/results"))
    args = parser.parse_args(argv)
    problems = []
    for path in args.files:
        text = path.read_text()
        problems += check_markdown(text, args.root, str(path))
        problems += [f"{path}:{line}: no claim marker: {sentence}" for line, sentence in unmarked_figures(text)]
    print("\n".join(problems) or "every claim holds")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
