"""An off-policy run's replay buffers beside its checkpoint, and a resume without them.

The buffers are TorchRL's ``TensorDictReplayBuffer`` s, saved with their own ``dumps`` into
``out/replay_buffer/<name>`` (name ``""``: ``out/replay_buffer`` itself) before each checkpoint,
atomically with it (:class:`SavedReplayBuffers`).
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
import shutil
import warnings
from pathlib import Path
from typing import Any

import torch

REPLAY_BUFFER = "replay_buffer"
MISSING_REPLAY_BUFFER = ("refuse", "empty")
"""What a resume does when the run's saved replay buffers are missing."""
SAVED_AT = "saved_at.json"
"""In a saved buffers' folder: ``{"env_steps": N}``, the step of the checkpoint they go with."""
PICKLE_SUFFIXES = (".pkl", ".pickle")
"""The suffixes of the pickles in a saved buffer: TorchRL's ``prefetch.pkl``, tensordict's
``other.pickle`` and ``pickle.pkl`` (non-tensor fields)."""


def _saved_at(tag: Path) -> int | None:
    """The env step a ``saved_at.json`` gives; ``None`` if it cannot be read."""
    try:
        return int(json.loads(tag.read_text())["env_steps"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


class _PlainDataUnpickler(pickle.Unpickler):
    """Reads a pickle of plain data (dicts, lists, tuples, strings, numbers) and refuses any
    reference to a class or a function, which is how a pickle runs code when it is loaded."""

    def find_class(self, module: str, name: str):
        raise pickle.UnpicklingError(f"it refers to {module}.{name}")


_WAY_ON = (
    "The run's checkpoint is untouched: move {folder} away and resume with empty buffers "
    "(`--missing-replay-buffer empty`, recorded in summary.json), or restore the folder from where the run ran."
)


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
            raise ValueError(
                f"replay buffer file {path} is not a pickle of plain data ({error}), and unpickling it "
                f"could run code, so it is not read. {way_on}"
            ) from error
    for meta in sorted(folder.rglob("meta.json")):
        for path, expected in _tensor_file_sizes(meta, way_on):
            size = path.stat().st_size if path.is_file() else None
            if size != expected:
                found = "missing" if size is None else f"{size} bytes"
                raise ValueError(
                    f"replay buffer file {path} is {found}, where {meta} makes it {expected} bytes: "
                    f"the buffer is incomplete. {way_on}"
                )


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
    algorithm's name in messages.

    A save is atomic with the checkpoint that follows it: the buffers are dumped into
    ``replay_buffer.tmp/`` with ``saved_at.json`` (the env step), which then replaces
    ``replay_buffer/``, the one it replaces kept as ``replay_buffer.prev/`` until the checkpoint is
    written (:meth:`checkpoint_written`). Wherever a kill falls, one of the two folders holds the
    buffers of the checkpoint on disk, and a resume takes that one (:meth:`saved_folder`).
    """

    def __init__(self, out: Path, buffers: dict[str, Any], missing: str = "refuse", what: str = "SAC") -> None:
        if missing not in MISSING_REPLAY_BUFFER:
            raise ValueError(f"missing_replay_buffer is one of {MISSING_REPLAY_BUFFER}; got {missing!r}")
        self.buffers, self.missing, self.what = dict(buffers), missing, what
        self.out = out
        self.folder = out / REPLAY_BUFFER
        self._new, self._previous = out / f"{REPLAY_BUFFER}.tmp", out / f"{REPLAY_BUFFER}.prev"

    def saved_folder(self, env_steps: int) -> Path | None:
        """The folder holding every buffer saved with the checkpoint at ``env_steps``:
        ``replay_buffer/``, or ``replay_buffer.prev/`` when the run was killed between saving its
        buffers and writing that checkpoint; each says its env step in ``saved_at.json``, and a
        ``replay_buffer/`` without one (saved before there were tags) is taken as it is. ``None``
        when neither holds them."""
        for folder in (self.folder, self._previous):
            tag = folder / SAVED_AT
            matches = _saved_at(tag) == env_steps if tag.is_file() else folder == self.folder
            if matches and all((folder / name).is_dir() for name in self.buffers):
                return folder
        return None

    def check_restorable(self, env_steps: int) -> None:
        """``FileNotFoundError`` naming the buffers that the checkpoint at ``env_steps`` needs and
        the way on, when they are not there, unless ``missing`` is ``"empty"``."""
        if self.buffers and self.saved_folder(env_steps) is None and self.missing == "refuse":
            raise FileNotFoundError(
                f"{self.what} run {self.out}: its replay buffer ({self.folder}) is missing{self._mismatch(env_steps)}; "
                "it is saved beside the checkpoint but not in git. Continue the run where it ran, or resume with empty "
                f"buffers: `reskill train --resume {self.out} --missing-replay-buffer empty` (recorded in summary.json)"
            )

    def _mismatch(self, env_steps: int) -> str:
        tag = self.folder / SAVED_AT
        if not tag.is_file():
            return ""
        return f" (the one there was saved at {_saved_at(tag)} env steps, the checkpoint at {env_steps})"

    def load(self, progress: dict[str, Any]) -> None:
        """Refill the buffers saved with the checkpoint at ``progress["env_steps"]``; without them
        (and ``missing="empty"``), start them all empty, warn, and record the env step in
        ``progress["replay_buffer_restarts"]``. ``ValueError`` naming a buffer folder that fails
        :func:`check_saved_buffer` or that TorchRL cannot read."""
        env_steps = progress["env_steps"]
        self.check_restorable(env_steps)
        folder = self.saved_folder(env_steps)
        if folder is None:
            progress.setdefault("replay_buffer_restarts", []).append(env_steps)
            warnings.warn(
                f"{self.what} run {self.out}: no saved replay buffer ({self.folder}{self._mismatch(env_steps)}); "
                f"resuming at {env_steps} env steps with empty buffers, updates held until they refill",
                stacklevel=3,
            )
            return
        for name, buffer in self.buffers.items():
            path = folder / name
            check_saved_buffer(path)
            try:
                buffer.loads(path)
            except Exception as error:
                raise ValueError(
                    f"{self.what} run {self.out}: its replay buffer {path} cannot be read "
                    f"({type(error).__name__}: {error}). {_WAY_ON.format(folder=path)}"
                ) from error

    def save(self, env_steps: int) -> None:
        """Dump the buffers as they are at ``env_steps`` into ``replay_buffer/`` (the previous
        save kept as ``replay_buffer.prev/``); call :meth:`checkpoint_written` once the checkpoint
        of the same step is on disk."""
        if not self.buffers:
            return
        shutil.rmtree(self._new, ignore_errors=True)  # a save a kill cut short
        self._new.mkdir()
        for name, buffer in self.buffers.items():
            buffer.dumps(self._new / name)
        (self._new / SAVED_AT).write_text(json.dumps({"env_steps": env_steps}))
        shutil.rmtree(self._previous, ignore_errors=True)
        if self.folder.exists():
            self.folder.rename(self._previous)
        self._new.rename(self.folder)

    def checkpoint_written(self) -> None:
        """Drop the previous save, which no checkpoint on disk needs any more."""
        shutil.rmtree(self._previous, ignore_errors=True)

    @staticmethod
    def ready(progress: dict[str, Any], update_after: int) -> bool:
        """Whether an off-policy update may run: ``update_after`` env steps collected since the
        buffers started empty (the run's start, or its last resume with empty buffers)."""
        restarts = progress.get("replay_buffer_restarts", [])
        return progress["env_steps"] - (restarts[-1] if restarts else 0) >= update_after
