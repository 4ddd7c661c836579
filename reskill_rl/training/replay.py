"""An off-policy run's replay buffers beside its checkpoint, and a resume without them.

The buffers are TorchRL's ``TensorDictReplayBuffer`` s, saved with their own ``dumps`` into
``out/replay_buffer/<name>`` (name ``""``: ``out/replay_buffer`` itself) before each checkpoint.
They run to tens or hundreds of MB, so they are git-ignored, and a run continued from another
checkout has none: its resume is refused (``"refuse"``), or goes on with empty buffers
(``"empty"``), warned, the env step recorded in ``progress["replay_buffer_restarts"]`` (and the
summary), with updates held until they refill (:meth:`SavedReplayBuffers.ready`).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

REPLAY_BUFFER = "replay_buffer"
MISSING_REPLAY_BUFFER = ("refuse", "empty")
"""What a resume does when the run's saved replay buffers are missing."""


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
        them all empty, warn, and record the env step in ``progress["replay_buffer_restarts"]``."""
        self.check_restorable()
        absent = self.absent()
        if absent:
            progress.setdefault("replay_buffer_restarts", []).append(progress["env_steps"])
            warnings.warn(f"{self.what} run {self.out}: no saved replay buffer ({', '.join(absent)}); resuming at "
                          f"{progress['env_steps']} env steps with empty buffers, updates held until they refill",
                          stacklevel=3)
            return
        for name, buffer in self.buffers.items():
            buffer.loads(self.paths[name])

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
