"""Stopping a training run on request, at a batch boundary, with its checkpoint written.

A run killed between checkpoints loses what it did since the last one; a scheduler's SIGTERM,
SLURM's ``--signal=USR1``, a session's end or ``reskill train --time-limit`` instead ask the loop
to stop: :meth:`~reskill_rl.training.runs.RunFolder.end_batch` sees the request after its batch,
checkpoints and raises :class:`TrainingStopped`. Python's ``signal`` and a ``threading.Timer`` are
all it takes; the flag is process-wide because signals are.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any


class TrainingStopped(Exception):
    """A run stopped on request (:func:`stop_requests`) at a batch boundary, its checkpoint just
    written: ``reskill train --resume out`` continues it as if it had not stopped."""

    def __init__(self, out: Path, env_steps: int, budget: int, reason: str) -> None:
        super().__init__(
            f"stopped at {env_steps} of {budget} env steps ({reason}), checkpoint written: "
            f"continue with `reskill train --resume {out}`"
        )
        self.out, self.env_steps = out, env_steps


_stop_reason: list[str] = []
"""Why this process was asked to stop its training loop (empty: it was not)."""


def stop_reason() -> str | None:
    """Why a stop was requested in this process (``"SIGTERM"``, ``"time limit of 7200 s"``), or ``None``."""
    return _stop_reason[0] if _stop_reason else None


def request_stop(reason: str = "stop requested") -> None:
    """Ask the training loop of this process to checkpoint after its current batch and raise
    :class:`TrainingStopped` (:meth:`~reskill_rl.training.runs.RunFolder.end_batch`)."""
    if not _stop_reason:
        _stop_reason.append(reason)


@contextlib.contextmanager
def stop_requests(
    time_limit_s: float | None = None, signals: tuple[int, ...] = (signal.SIGTERM, signal.SIGUSR1)
) -> Iterator[None]:
    """Within it, each of ``signals`` (SIGTERM: a scheduler's or ``kill``'s; SIGUSR1: SLURM's
    ``--signal``) and, after ``time_limit_s`` seconds, a timer call :func:`request_stop`: the run
    stops cleanly at its next batch boundary instead of dying between checkpoints. A SIGTERM
    while a stop is pending kills as usual. On the way out the previous handlers are back and any request cleared.
    Signal handlers need the main thread; elsewhere only the time limit applies."""
    del _stop_reason[:]
    previous: dict[int, Any] = {}

    def handle(signum: int, _frame: Any) -> None:
        name = signal.Signals(signum).name
        if signum == signal.SIGTERM and _stop_reason:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            signal.raise_signal(signal.SIGTERM)
        request_stop(name)

    if threading.current_thread() is threading.main_thread():
        previous = {signum: signal.signal(signum, handle) for signum in signals}
    timer = None
    if time_limit_s is not None:
        timer = threading.Timer(max(0.0, time_limit_s), request_stop, args=(f"time limit of {time_limit_s:g} s",))
        timer.daemon = True
        timer.start()
    try:
        yield
    finally:
        if timer is not None:
            timer.cancel()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        del _stop_reason[:]
