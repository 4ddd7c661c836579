"""The on-disk format of a demonstration dataset, shared by the writer and the reader.

A dataset folder holds ``manifest.json`` and ``shards/shard_NNNNN/``, each shard a TensorDict
memmap (``TensorDict.memmap``) with two sub-TensorDicts:

- ``steps`` ``[N]``: ``states`` float32 ``[N, S]``, ``actions`` float32 ``[N, A]`` (clipped to what
  the env executed; ``A`` is the manifest's ``action_dim``, 4 on Fetch, 9 on Franka Kitchen),
  ``raw_actions`` float32 ``[N, A]`` (controller output plus noise, or the recorded actions);
- ``trajectories`` ``[E]``: ``start`` and ``length`` (int64, rows of ``steps``), ``controller``
  (int64, index into the manifest's ``controllers``), ``success`` (bool), ``episode`` (int64, the
  global episode index that seeded it), ``reset_seed`` (int64: ``env.reset(seed=...)`` then the
  ``actions`` replay the trajectory exactly; -1 for episodes read from a Minari dataset).

A shard is written to a temporary folder and renamed when complete, so a shard folder on disk is
always whole. The manifest records the config that made the data and, when done, the counts.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
SHARDS = "shards"
SHARD_META = "shard.json"
"""A shard's own counts (tensordict's memmap already uses ``meta.json`` inside the folder)."""


def shard_dir(root: str | os.PathLike, index: int) -> Path:
    """The folder of shard ``index`` in the dataset ``root``."""
    return Path(root) / SHARDS / f"shard_{index:05d}"


def file_sizes(folder: Path) -> dict[str, int]:
    """Size in bytes of every file below ``folder`` but the shard's own ``shard.json``."""
    return {
        str(p.relative_to(folder)): p.stat().st_size
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != SHARD_META
    }


def verify_shard(folder: Path) -> dict:
    """The shard's metadata, after checking that every file it was written with is whole.

    tensordict would load a truncated memmap file without complaint (and grow it back with
    zeros), so the sizes recorded at write time are checked first.

    Raises:
        FileNotFoundError: the shard or one of its files is missing.
        ValueError: ``shard.json`` is unreadable, or a file's size differs from the one written.
    """
    meta_path = folder / SHARD_META
    if not meta_path.is_file():
        raise FileNotFoundError(f"shard {folder} is missing or incomplete: {meta_path} does not exist")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{meta_path} is corrupt: {error}") from error
    if not isinstance(meta.get("files"), dict):
        raise ValueError(f"{meta_path} lists no file sizes: the shard was not written by this format; re-collect it")
    for name, size in meta["files"].items():
        path = folder / name
        if not path.is_file():
            raise FileNotFoundError(f"shard file {path} is missing")
        if path.stat().st_size != size:
            raise ValueError(f"shard file {path} is corrupt: {path.stat().st_size} bytes, written with {size}")
    return meta


def read_manifest(root: str | os.PathLike) -> dict:
    """The manifest of the dataset at ``root``.

    Raises:
        FileNotFoundError: no manifest (the message says how to make a dataset).
        ValueError: a manifest that is not valid JSON, or of another format version.
    """
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(
            f"no dataset at {root}: {path} is missing (make one with `reskill collect --out {root}`)"
        )
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not valid JSON ({error}); the dataset's manifest is corrupt") from error
    version = manifest.get("format_version") if isinstance(manifest, dict) else None
    if isinstance(version, int) and version > FORMAT_VERSION:
        raise ValueError(
            f"{path} has format version {version}, newer than the version {FORMAT_VERSION} this reskill_rl reads; "
            "read it with the newer reskill_rl that wrote it, or re-collect it with this one"
        )
    if version != FORMAT_VERSION:
        raise ValueError(
            f"{path} has format version {version!r}, but this reskill_rl reads version {FORMAT_VERSION}; "
            "re-collect the dataset with this version"
        )
    return manifest
