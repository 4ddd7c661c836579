"""An off-policy run's replay buffers beside its checkpoint, and a resume without them.

The buffers are TorchRL's ``TensorDictReplayBuffer`` s, saved with their own ``dumps`` into
``out/replay_buffer/<name>`` (name ``""``: ``out/replay_buffer`` itself) before each checkpoint.
They run to tens or hundreds of MB, so they are git-ignored, and a run continued from another
checkout has none: its resume is refused (``"refuse"``), or goes on with empty buffers
(``"empty"``), warned, the env step recorded in ``progress["replay_buffer_restarts"]`` (and the
summary), with updates held until they refill (:meth:`SavedReplayBuffers.ready`).

Before TorchRL reads a saved buffer back, its folder is checked (:func:`check_saved_buffer`): every
pickle must hold plain data only, and every memory-mapped tensor file must have its full size
(TorchRL reads a file cut short without an error, the missing part as zeros). A buffer that fails,
or that TorchRL cannot read, is refused with its path and the checkpoint untouched.
"""

from __future__ import annotations

import json
import math
import pickle
import warnings
from pathlib import Path
from typing import Any

import torch

REPLAY_BUFFER = "replay_buffer"
MISSING_REPLAY_BUFFER = ("refuse", "empty")
"""What a resume does when the run's saved replay buffers are missing."""
PICKLE_SUFFIXES = (".pkl", ".pickle")
"""The suffixes of the pickles in a saved buffer: TorchRL's ``prefetch.pkl``, tensordict's
``other.pickle`` and ``pickle.pkl`` (non-tensor fields)."""


class _PlainDataUnpickler(pickle.Unpickler):
    """Reads a pickle of plain data (dicts, lists, tuples, strings, numbers) and refuses any
    reference to a class or a function, which is how a pickle runs code when it is loaded."""

    def find_class(self, module: str, name: str):
        raise pickle.UnpicklingError(f"it refers to {module}.{name}")


_WAY_ON = ("The run's checkpoint is untouched: move {folder} away and resume with empty buffers "
           "(`--missing-replay-buffer empty`, recorded in summary.json), or restore the folder from where the run ran.")


def check_saved_buffer(folder: Path) -> None:
    """``ValueError`` naming the first file under ``folder`` (a buffer saved by TorchRL's ``dumps``)
    that would load wrongly: a pickle holding more than plain data, or a memory-mapped tensor file
    missing or of the wrong size.

    Written by hand because neither library checks: TorchRL's ``ReplayBuffer.loads`` reads
    ``prefetch.pkl`` with ``pickle.load``, tensordict's ``load_memmap`` (under the storage's
    ``loads``) unpickles non-tensor fields, and a tensor file cut short (an interrupted copy) loads
    with zeros where its end was. The buffers this project saves hold tensors only and a
    ``prefetch.pkl`` of a dict of ints and an empty tuple, so the pickle check refuses nothing of
    theirs; it stops a buffer folder from elsewhere from running code on resume, as checkpoints
    are read with ``weights_only=True``.
    """
    way_on = _WAY_ON.format(folder=folder)
    for path in sorted(p for p in folder.rglob("*") if p.suffix in PICKLE_SUFFIXES):
        try:
            with path.open("rb") as file:
                _PlainDataUnpickler(file).load()
        except Exception as error:
            raise ValueError(f"replay buffer file {path} is not a pickle of plain data ({error}), and unpickling it "
                             f"could run code, so it is not read. {way_on}") from error
    for meta in sorted(folder.rglob("meta.json")):
        for path, expected in _tensor_file_sizes(meta, way_on):
            size = path.stat().st_size if path.is_file() else None
            if size != expected:
                found = "missing" if size is None else f"{size} bytes"
                raise ValueError(f"replay buffer file {path} is {found}, where {meta} makes it {expected} bytes: "
                                 f"the buffer is incomplete. {way_on}")


def _tensor_file_sizes(meta: Path, way_on: str) -> list[tuple[Path, int]]:
    """The tensor files a tensordict ``meta.json`` describes, ``NAME.memmap`` beside it, each with
    its size in bytes (``prod(shape) * itemsize``); nested and non-tensor entries are left out."""
    try:
        entries = json.loads(meta.read_text())
        sizes = []
        for name, entry in entries.items():
            if not (isinstance(entry, dict) and "shape" in entry and "dtype" in entry) or entry.get("is_nested"):
                continue  # the folder's own shape and device, a nested TensorDict, a nested tensor
            dtype = getattr(torch, str(entry["dtype"]).removeprefix("torch."), None)
            if not isinstance(dtype, torch.dtype):
                raise ValueError(f"{name!r} has an unknown dtype {entry['dtype']!r}")
            sizes.append((meta.parent / f"{name}.memmap", math.prod(entry["shape"]) * dtype.itemsize))
        return sizes
    except (ValueError, TypeError, AttributeError) as error:  # json.JSONDecodeError is a ValueError
        raise ValueError(f"replay buffer file {meta} cannot be read ({error}). {way_on}") from error


class SavedReplayBuffers:
    """``buffers`` (name -> replay buffer, none for an on-policy run) saved in and restored from
    the run folder ``out``; ``missing`` is one of :data:`MISSING_REPLAY_BUFFER`, ``what`` the
    algorithm's name in messages."""

    def __init__(self, out: Path, buffers: dict[str, Any], missing: str = "refuse", what: str = "SAC") -> None:
        if missing not in MISSING_REPLAY_BUFFER:
            raise ValueError(f"missing_replay_buffer is one of {MISSING_REPLAY_BUFFER}; got {missing!r}")
        self.buffers, self.missing, self.what = dict(buffers), missing, what
        self.out = out
        self.paths = {name: out / REPLAY_BUFFER / name for name in self.buffers}

    def absent(self) -> list[str]:
        """The saved buffers' folders that are not there."""
        return [str(path) for path in self.paths.values() if not path.is_dir()]

    def check_restorable(self) -> None:
        """``FileNotFoundError`` naming the absent buffers and the way on, unless ``missing`` is ``"empty"``."""
        absent = self.absent()
        if absent and self.missing == "refuse":
            raise FileNotFoundError(
                f"{self.what} run {self.out}: its replay buffer ({', '.join(absent)}) is missing; it is saved beside "
                "the checkpoint but not in git. Continue the run where it ran, or resume with empty buffers: "
                f"`reskill train --resume {self.out} --missing-replay-buffer empty` (recorded in summary.json)")

    def load(self, progress: dict[str, Any]) -> None:
        """Refill the buffers from their folders; with any absent (and ``missing="empty"``), start
        them all empty, warn, and record the env step in ``progress["replay_buffer_restarts"]``.
        ``ValueError`` naming a buffer folder that fails :func:`check_saved_buffer` or that TorchRL
        cannot read."""
        self.check_restorable()
        absent = self.absent()
        if absent:
            progress.setdefault("replay_buffer_restarts", []).append(progress["env_steps"])
            warnings.warn(f"{self.what} run {self.out}: no saved replay buffer ({', '.join(absent)}); resuming at "
                          f"{progress['env_steps']} env steps with empty buffers, updates held until they refill",
                          stacklevel=3)
            return
        for name, buffer in self.buffers.items():
            path = self.paths[name]
            check_saved_buffer(path)
            try:
                buffer.loads(path)
            except Exception as error:
                raise ValueError(f"{self.what} run {self.out}: its replay buffer {path} cannot be read "
                                 f"({type(error).__name__}: {error}). {_WAY_ON.format(folder=path)}") from error

    def save(self) -> None:
        if self.buffers:
            (self.out / REPLAY_BUFFER).mkdir(exist_ok=True)
        for name, buffer in self.buffers.items():
            buffer.dumps(self.paths[name])

    @staticmethod
    def ready(progress: dict[str, Any], update_after: int) -> bool:
        """Whether an off-policy update may run: ``update_after`` env steps collected since the
        buffers started empty (the run's start, or its last resume with empty buffers)."""
        restarts = progress.get("replay_buffer_restarts", [])
        return progress["env_steps"] - (restarts[-1] if restarts else 0) >= update_after
