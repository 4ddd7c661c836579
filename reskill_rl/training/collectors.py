"""A training loop's collector, watched and shut down: a dead worker named in one line, and
the shutdown's own failure never hiding the error that says what went wrong."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path


def local_worker_failures(batches: Iterable) -> Iterator:
    """Yield from ``batches`` (a local multi-process collector), naming a dead worker as TorchRL
    means to. Its check for one terminates the other workers, waits 0.1 s and closes them; on a
    loaded machine one may still be running then, and ``Process.close`` raises "Cannot close a
    process while it is still running", a ``ValueError`` that would read as bad input, in place of
    TorchRL's "At least one process failed". That error becomes the ``RuntimeError`` meant."""
    try:
        yield from batches
    except ValueError as error:
        if "Cannot close a process while it is still running" not in str(error):
            raise
        raise RuntimeError(
            f"At least one process failed: a collector worker died, and closing the others failed ({error})"
        ) from error


def shut_down(collector) -> None:
    """``collector.shutdown()`` (nothing for ``None``) at the end of a training loop. Where an error
    is already on its way out (a worker died), a second one from the shutdown does not replace it:
    TorchRL then closes the surviving workers, and on a loaded machine one may not have stopped
    yet ("Cannot close a process while it is still running"), which would hide the error that
    says what went wrong. That second error becomes a warning."""
    if collector is None:
        return
    failing = sys.exc_info()[1] is not None  # inside a ``finally`` while an exception propagates
    try:
        collector.shutdown()
    except Exception as error:
        if not failing:
            raise
        warnings.warn(
            f"the collector's shutdown failed too, after the error below: {error}", RuntimeWarning, stacklevel=2
        )


def watch_workers(collector, backend: str, out: str | Path):
    """``collector``'s batches (a ``"local"`` or ``"ray"`` ``backend``'s), a dead collector
    worker named with what to do (the run folder ``out`` keeps its last checkpoint); ``None``
    passes through (nothing left to collect)."""
    if collector is None:
        return None
    if backend == "ray":
        from reskill_rl.ray_backend import named_failures

        return named_failures(
            collector,
            "a Ray collector worker",
            f"the run folder keeps its last checkpoint: continue with `reskill train --resume {out}`",
        )
    return local_worker_failures(collector)
