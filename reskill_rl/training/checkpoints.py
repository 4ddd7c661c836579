"""A run's checkpoint: TorchRL's :class:`~torchrl.checkpoint.Checkpoint` of everything a resume needs.

``out/checkpoint/`` is a TorchRL checkpoint folder, ``manifest.json`` and one folder per component:
``agent`` and ``optimizer.<name>`` (state dicts, each a ``state.pt`` read back with
``weights_only=True``), ``progress`` and ``config`` (JSON), ``rng`` (Python's, NumPy's and torch's
generators, :class:`~torchrl.checkpoint.GlobalRNGState`) and an off-policy run's replay buffers
(``replay_buffer`` or ``replay_buffer.<name>``, the buffers' own ``dump``). TorchRL stages a save
in a hidden folder and renames it into place, so a kill leaves the previous checkpoint whole and a
replay buffer always goes with the step of its checkpoint.

Kept on top, what TorchRL lacks (each named where it is):

- :func:`recover_interrupted_save`: TorchRL publishes with two renames (the old folder aside, the
  new one in); a kill between them leaves no ``checkpoint/``, and this puts the newest whole one back.
- :func:`~reskill_rl.training.replay.check_saved_buffer` before a buffer is read: TorchRL's ``load``
  unpickles ``prefetch.pkl`` and reads a tensor file cut short as zeros.
- a resume without the replay buffers, which are git-ignored: refused, or with empty buffers.
- one-line errors naming the folder, and :func:`read_checkpoint` without the live modules.
- run folders of format 1 (one ``checkpoint.pt`` plus ``replay_buffer/``, written before this
  module) still read and resume; their first save in this format removes those files.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torchrl.checkpoint import (
    Checkpoint,
    CheckpointError,
    GlobalRNGState,
    JSONCheckpointAdapter,
    StateDictCheckpointAdapter,
)

from reskill_rl.files import load_weights_only
from reskill_rl.training.replay import check_saved_buffer

CHECKPOINT = "checkpoint"
"""The checkpoint's folder in a run folder."""
MANIFEST = "manifest.json"
V1_CHECKPOINT, V1_REPLAY_BUFFER = "checkpoint.pt", "replay_buffer"
"""Format 1: one ``torch.save`` of ``{config, agent, optimizers, progress, torch_rng_state}`` and the
buffers' ``dumps`` in ``replay_buffer/<name>`` (``replay_buffer.prev/`` while a save was under way),
each folder tagged with its env step in ``saved_at.json``."""
MISSING_REPLAY_BUFFER = ("refuse", "empty")
"""What a resume does when the run's replay buffers are missing."""
_TORCH_STATE = StateDictCheckpointAdapter(payload_format="torch")
"""A state dict as one ``state.pt`` (a few files per checkpoint, for the results store)."""
_JSON = JSONCheckpointAdapter()


def buffer_component(name: str) -> str:
    """The checkpoint component of the replay buffer ``name`` (``""``: the run's only one)."""
    return f"replay_buffer.{name}" if name else "replay_buffer"


def has_checkpoint(out: Path) -> bool:
    """Whether the run folder ``out`` holds a checkpoint (either format)."""
    return (out / CHECKPOINT / MANIFEST).is_file() or (out / V1_CHECKPOINT).is_file()


def checkpoint_paths(out: Path) -> list[Path]:
    """The files and folders of ``out``'s checkpoint as they are on disk (either format)."""
    return [path for path in (out / CHECKPOINT, out / V1_CHECKPOINT, out / V1_REPLAY_BUFFER) if path.exists()]


def recover_interrupted_save(out: Path) -> None:
    """Undo what a kill inside TorchRL's publish of a save left in ``out``, and clear its leftovers.

    ``Checkpoint.save`` stages the save in ``.checkpoint.stage-<id>/`` (``manifest.json`` written
    last), moves ``checkpoint/`` to ``.checkpoint.backup-<id>/``, renames the stage in and removes
    the backup. Killed between the two renames, ``out`` has no ``checkpoint/``: the staged save
    (whole: it has its manifest) is renamed in, else the backup. Every other leftover (a stage cut
    short, a backup not yet removed) is deleted."""
    target = out / CHECKPOINT
    leftovers = sorted(out.glob(f".{CHECKPOINT}.stage-*")) + sorted(out.glob(f".{CHECKPOINT}.backup-*"))
    if not target.exists():
        whole = [path for path in leftovers if (path / MANIFEST).is_file()]
        if whole:
            os.replace(whole[0], target)  # a whole stage before any backup: the newer save
            print(f"{out}: recovered the checkpoint from {whole[0].name}, a save cut short", file=sys.stderr)
    for path in leftovers:
        if path.exists():
            shutil.rmtree(path, ignore_errors=True)


def _checkpoint(
    agent: Any, optimizers: Mapping[str, Any], progress: Any, config: Any, buffers: Mapping[str, Any], rng: bool = True
) -> Checkpoint:
    checkpoint = Checkpoint()
    checkpoint.register("agent", agent, adapter=_TORCH_STATE)
    for name, optimizer in optimizers.items():
        checkpoint.register(f"optimizer.{name}", optimizer, adapter=_TORCH_STATE)
    checkpoint.register("progress", progress, adapter=_JSON)
    checkpoint.register("config", config, adapter=_JSON)
    if rng:
        checkpoint.register("rng", GlobalRNGState(), adapter=_TORCH_STATE)
    for name, buffer in buffers.items():
        checkpoint.register(buffer_component(name), buffer)  # its dump/load
    return checkpoint


def save_checkpoint(
    out: Path,
    agent: nn.Module,
    optimizers: Mapping[str, torch.optim.Optimizer],
    config: dict[str, Any],
    progress: dict[str, Any],
    buffers: Mapping[str, Any],
) -> None:
    """Write ``out/checkpoint/`` (TorchRL's atomic save), then remove a format-1 checkpoint it replaces."""
    _checkpoint(agent, optimizers, progress, config, buffers).save(
        out / CHECKPOINT, metadata={"env_steps": progress["env_steps"]}
    )
    (out / V1_CHECKPOINT).unlink(missing_ok=True)
    for folder in (V1_REPLAY_BUFFER, f"{V1_REPLAY_BUFFER}.prev"):
        shutil.rmtree(out / folder, ignore_errors=True)


class _State:
    """A state dict to load into, for reading a checkpoint without the modules it came from."""

    def __init__(self) -> None:
        self.state: dict[str, Any] = {}

    def state_dict(self) -> dict[str, Any]:
        return self.state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.state = state


def _manifest(out: Path, what: str) -> dict[str, Any]:
    try:
        return Checkpoint.manifest(out / CHECKPOINT)
    except (CheckpointError, OSError, ValueError) as error:
        raise ValueError(f"cannot read the {what} checkpoint {out / CHECKPOINT}: {error}") from error


def read_checkpoint(out: str | Path, what: str = "ReSkill") -> dict[str, Any]:
    """The checkpoint of the run folder ``out`` as ``{config, agent, optimizers, progress}`` (state
    dicts and JSON, no replay buffers), either format; ``FileNotFoundError`` without one,
    ``ValueError`` naming the file if it is unreadable (truncated, pickled objects) or not a checkpoint."""
    out = Path(out)
    if not (out / CHECKPOINT).exists():
        if (out / V1_CHECKPOINT).is_file():
            return _read_v1(out, what)
        raise FileNotFoundError(f"no {what} checkpoint in {out} ({CHECKPOINT}/ or {V1_CHECKPOINT})")
    names = [name for name in _manifest(out, what)["components"] if name.startswith("optimizer.")]
    agent, optimizers = _State(), {name.removeprefix("optimizer."): _State() for name in names}
    progress, config = {}, {}
    _load(out, _checkpoint(agent, optimizers, progress, config, {}, rng=False), what)
    return {
        "config": config,
        "agent": agent.state,
        "optimizers": {name: state.state for name, state in optimizers.items()},
        "progress": progress,
    }


def _load(out: Path, checkpoint: Checkpoint, what: str) -> None:
    try:
        checkpoint.load(out / CHECKPOINT, map_location="cpu")
    except (CheckpointError, OSError, ValueError, RuntimeError) as error:
        cause = error.__cause__ or error
        first = str(cause).strip().split("\n")[0]
        raise ValueError(
            f"cannot read the {what} checkpoint {out / CHECKPOINT} (truncated, edited, or pickled objects "
            f"where weights belong): {type(cause).__name__}: {first}"
        ) from error


def _read_v1(out: Path, what: str) -> dict[str, Any]:
    payload = load_weights_only(out / V1_CHECKPOINT, f"{what} checkpoint")
    if not isinstance(payload, dict) or not {"config", "agent", "progress"} <= set(payload):
        raise ValueError(f"{out / V1_CHECKPOINT} is not a {what} checkpoint (no config/agent/progress entries)")
    return payload


def restore_checkpoint(
    out: Path,
    agent: nn.Module,
    optimizers: Mapping[str, torch.optim.Optimizer],
    buffers: Mapping[str, Any],
    missing: str = "refuse",
    what: str = "ReSkill",
) -> dict[str, Any]:
    """Load ``out``'s checkpoint into ``agent``, ``optimizers`` and the replay ``buffers`` and set the
    RNG states; returns its progress (``progress["replay_buffer_restarts"]`` gains the env step
    where the buffers start empty). Every check runs before anything is loaded, so a refusal leaves
    the live objects as they were.

    Raises:
        FileNotFoundError: a replay buffer is missing and ``missing`` is ``"refuse"``.
        ValueError: the checkpoint or a buffer cannot be read, naming it.
    """
    if missing not in MISSING_REPLAY_BUFFER:
        raise ValueError(f"missing_replay_buffer is one of {MISSING_REPLAY_BUFFER}; got {missing!r}")
    if not (out / CHECKPOINT).exists():
        return _restore_v1(out, agent, optimizers, buffers, missing, what)
    manifest = _manifest(out, what)
    env_steps = int(manifest["metadata"]["env_steps"])
    records = manifest["components"]
    folders = {
        name: out / CHECKPOINT / records.get(buffer_component(name), {}).get("path", buffer_component(name))
        for name in buffers
    }
    present = {name: folder for name, folder in folders.items() if folder.is_dir()}
    if len(present) < len(buffers):
        _refuse_or_warn(out, what, missing, env_steps, [str(folders[n]) for n in buffers if n not in present])
    for folder in present.values():
        check_saved_buffer(folder)
    progress: dict[str, Any] = {}
    kept = {name: buffers[name] for name in present}
    checkpoint = _checkpoint(agent, optimizers, progress, {}, kept)
    _load(out, checkpoint, what)
    if len(present) < len(buffers):
        progress.setdefault("replay_buffer_restarts", []).append(env_steps)
    return progress


def _refuse_or_warn(out: Path, what: str, missing: str, env_steps: int, folders: list[str]) -> None:
    if missing == "refuse":
        raise FileNotFoundError(
            f"{what} run {out}: its replay buffer ({', '.join(folders)}) is missing; it is saved with the checkpoint "
            "but not in git. Continue the run where it ran, or resume with empty buffers: "
            f"`reskill train --resume {out} --missing-replay-buffer empty` (recorded in summary.json)"
        )
    warnings.warn(
        f"{what} run {out}: no saved replay buffer ({', '.join(folders)}); resuming at {env_steps} env steps "
        "with empty buffers, updates held until they refill",
        stacklevel=4,
    )


def _v1_buffer_folder(out: Path, names: list[str], env_steps: int) -> Path | None:
    """Format 1's folder of the buffers saved with the checkpoint at ``env_steps``: ``replay_buffer/``,
    or ``replay_buffer.prev/`` where a kill fell between its buffers' save and its checkpoint; each
    tagged with its env step in ``saved_at.json`` (an untagged ``replay_buffer/`` is taken as it is)."""
    for folder in (out / V1_REPLAY_BUFFER, out / f"{V1_REPLAY_BUFFER}.prev"):
        tag = folder / "saved_at.json"
        try:
            matches = (
                json.loads(tag.read_text())["env_steps"] == env_steps
                if tag.is_file()
                else folder.name == V1_REPLAY_BUFFER
            )
        except (OSError, ValueError, KeyError, TypeError):
            matches = False
        if matches and all((folder / name).is_dir() for name in names):
            return folder
    return None


def _restore_v1(
    out: Path,
    agent: nn.Module,
    optimizers: Mapping[str, torch.optim.Optimizer],
    buffers: Mapping[str, Any],
    missing: str,
    what: str,
) -> dict[str, Any]:
    payload = _read_v1(out, what)
    progress = payload["progress"]
    folder = _v1_buffer_folder(out, list(buffers), progress["env_steps"]) if buffers else None
    if buffers and folder is None:
        _refuse_or_warn(out, what, missing, progress["env_steps"], [str(out / V1_REPLAY_BUFFER)])
        progress.setdefault("replay_buffer_restarts", []).append(progress["env_steps"])
    for name in buffers if folder is not None else ():
        check_saved_buffer(folder / name)
    agent.load_state_dict(payload["agent"])
    for name, optimizer in optimizers.items():
        optimizer.load_state_dict(payload["optimizers"][name])
    torch.set_rng_state(payload["torch_rng_state"])
    for name, buffer in buffers.items() if folder is not None else ():
        try:
            buffer.loads(folder / name)
        except Exception as error:
            raise ValueError(
                f"{what} run {out}: its replay buffer {folder / name} cannot be read ({type(error).__name__}: {error})"
            ) from error
    return progress
