"""Ray, the optional backend that runs collection past one machine (``pip install -e ".[ray]"``).

:func:`connect` joins an existing cluster (``address``: ``host:port`` of its head, ``auto``, or
``ray://host:10001``; ``RAY_ADDRESS`` is read when no address is given and it is set) or starts a
local Ray sized to this machine, and says in one line what went wrong when Ray is missing or the
cluster cannot be reached. A Ray that is already initialised in this process (a test fixture, a
notebook) is used as it is. :func:`named_failures` turns a dead worker into one line that says how
to go on. docs/scaling.md describes clusters.
"""

from __future__ import annotations

import contextlib
import os
import socket
from collections.abc import Iterable, Iterator

INSTALL_HINT = 'pip install -e ".[ray]"'
LOCAL_SYSTEM_CONFIG = {"worker_niceness": 0}
"""Ray settings of a local Ray: its workers at this process's priority, as local collector
processes are. Ray's default lowers them by 15, and on a shared machine they then get a few
percent of a core against any other work (two copies of tests/test_ray.py beside a busy core:
6.5 min niced, 2.7 min not, at load average 12 to 14)."""


class RayUnavailableError(RuntimeError):
    """Ray is not installed, or the cluster cannot be reached."""


class RayWorkerError(RuntimeError):
    """A Ray worker died (its process killed, its node lost), or what ran on it raised."""


def import_ray():
    """The ``ray`` module, or :class:`RayUnavailableError` naming the extra to install."""
    try:
        import ray
    except ImportError as error:
        raise RayUnavailableError(
            f"--backend ray needs Ray, which is not installed ({error}); install it with `{INSTALL_HINT}`"
        ) from error
    return ray


def check_address(address: str | None, timeout: float = 5.0) -> None:
    """A fast, clear error for an ``address`` that is not ``host:port`` (or ``ray://host:port``) or
    that nobody listens on (ray.init itself retries for a long time before failing); ``None`` and
    ``auto`` pass."""
    if address is None or address == "auto":
        return
    target = address.removeprefix("ray://")
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise RayUnavailableError(
            f"--address {address!r} is not host:port (e.g. 10.0.0.1:6379, the head node's "
            "`ray start --head` address), ray://host:10001 or auto"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as error:
        raise RayUnavailableError(
            f"cannot reach the Ray cluster at {address} ({error}); start one there with "
            "`ray start --head`, or drop --address for a local Ray"
        ) from error


@contextlib.contextmanager
def connect(address: str | None = None, num_cpus: int | None = None) -> Iterator[object]:
    """Yield the ``ray`` module connected to a cluster; a Ray this call started is shut down after.

    Args:
        address: an existing cluster (``host:port``, ``ray://host:port`` or ``auto``); ``None``
            reads ``RAY_ADDRESS``, and without it starts a new local Ray (its workers not niced:
            :data:`LOCAL_SYSTEM_CONFIG`).
        num_cpus: CPUs of a local Ray (default: all of this machine's); ignored for a cluster.
    """
    ray = import_ray()
    if ray.is_initialized():  # a Ray this process started (a test, a notebook): used as it is
        check_address(address)
        yield ray
        return
    address = address or os.environ.get("RAY_ADDRESS") or None
    check_address(address)
    kwargs = dict(include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    if address is None:  # "local": a new Ray, never a stray `ray start` cluster found in /tmp/ray
        kwargs.update(address="local", num_cpus=num_cpus or os.cpu_count() or 1, _system_config=LOCAL_SYSTEM_CONFIG)
    else:
        kwargs["address"] = address
    try:
        ray.init(**kwargs)
    except ConnectionError as error:
        raise RayUnavailableError(
            f"cannot connect to the Ray cluster at {address} ({' '.join(str(error).split())})"
        ) from error
    try:
        yield ray
    finally:
        ray.shutdown()


def describe(error: BaseException) -> str:
    """One line for a Ray failure: the exception a task raised (a ``RayTaskError``'s cause) or the
    Ray error's own first line (``ActorDiedError: The actor died unexpectedly ...``)."""
    cause = getattr(error, "cause", None)
    shown = cause if isinstance(cause, Exception) else error
    lines = [line.strip() for line in str(shown).splitlines() if line.strip()]
    return f"{type(shown).__name__}: {lines[0][:200] if lines else '(no message)'}"


def named_failures(batches: Iterable, what: str, then: str) -> Iterator:
    """Yield from ``batches`` (a Ray collector); a Ray failure while producing one (``RayError``:
    a worker died, a remote call raised) stops it with :class:`RayWorkerError`, one line: ``what``
    failed, why, and ``then`` (how to go on)."""
    ray = import_ray()
    try:
        yield from batches
    except ray.exceptions.RayError as error:
        raise RayWorkerError(f"{what} failed ({describe(error)}); {then}") from error
