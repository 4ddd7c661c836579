"""The check of a saved replay buffer before TorchRL reads it back.

An off-policy run's buffers are saved with its checkpoint (:mod:`reskill_rl.training.checkpoints`)
by TorchRL's ``dump``. Before a resume reads one, its folder is checked (:func:`check_saved_buffer`):
every pickle must hold plain data only, and every memory-mapped tensor file must have its full size
(TorchRL reads a file cut short without an error, the missing part as zeros). A buffer that fails
is refused with its path and the checkpoint untouched.
"""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import torch

PICKLE_SUFFIXES = (".pkl", ".pickle")
"""The suffixes of the pickles in a saved buffer: TorchRL's ``prefetch.pkl``, tensordict's
``other.pickle`` and ``pickle.pkl`` (non-tensor fields)."""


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
