"""The file ``reskill export`` writes: one ``torch.export`` program and a JSON record of what it is.

The program is ``act(state [B, S], step_in_skill [B], z [B, Z]) -> (action [B, A], z [B, Z])``
(:data:`SIGNATURE`; a ``--stochastic`` one takes two noise inputs more, :data:`STOCHASTIC_SIGNATURE`).
The record (:data:`METADATA_FILE`, an extra file of the same archive) holds the sizes, the skill
length ``H``, the task and its settings, and the residual's noise correlation, so a runner needs
nothing but this file. ``torch.export.load`` unpickles parts of the archive: load only programs
you trust.
"""

from __future__ import annotations

import json
import logging
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

FORMAT = "reskill_rl policy"
FORMAT_VERSION = 1
METADATA_FILE = "reskill_policy.json"
"""The record's name among the archive's extra files (``torch.export.save(..., extra_files=...)``)."""

SIGNATURE = "act(state [B, S] float32, step_in_skill [B] int64, z [B, Z] float32) -> (action [B, A], z [B, Z])"
STOCHASTIC_SIGNATURE = (
    "act(state [B, S] float32, step_in_skill [B] int64, z [B, Z] float32, g_noise [B, Z] float32, "
    "residual_noise [B, A] float32) -> (action [B, A], z [B, Z])"
)
REQUIRED_KEYS = (
    "format",
    "format_version",
    "signature",
    "task",
    "env_id",
    "env",
    "method",
    "env_steps",
    "state_dim",
    "z_dim",
    "action_dim",
    "skill_length",
    "stochastic",
    "residual_weight",
    "residual_noise_correlation",
)
"""The record's keys; :func:`load_policy` refuses a record without one of them."""


class PolicyProgram:
    """A loaded program of ``reskill export`` and its record.

    Attributes: ``metadata`` (the record, a dict of :data:`REQUIRED_KEYS`), ``source`` (the file),
    and from the record ``state_dim`` ``S``, ``z_dim`` ``Z``, ``action_dim`` ``A``, ``skill_length``
    ``H`` (inner steps per skill, 10), ``stochastic``, ``task`` (its name in ``reskill train
    --task``), ``env_id`` (its gymnasium id).
    """

    def __init__(self, program: torch.export.ExportedProgram, metadata: dict[str, Any], source: str) -> None:
        self.metadata, self.source = metadata, source
        self.state_dim, self.z_dim, self.action_dim = (
            int(metadata["state_dim"]),
            int(metadata["z_dim"]),
            int(metadata["action_dim"]),
        )
        self.skill_length = int(metadata["skill_length"])
        self.stochastic = bool(metadata["stochastic"])
        self.task, self.env_id = str(metadata["task"]), str(metadata["env_id"])
        self._module = program.module()

    def act(
        self,
        state: Tensor,
        step_in_skill: Tensor,
        z: Tensor,
        g_noise: Tensor | None = None,
        residual_noise: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """One control step for ``B`` envs: ``(action [B, A], z [B, Z])`` from the raw ``state [B, S]``
        (float32), ``step_in_skill [B]`` (int64, 0 where a skill starts: there the high level picks
        a new ``z``) and the ``z [B, Z]`` the previous step returned (read where ``step_in_skill >
        0``). A stochastic program needs ``g_noise [B, Z]`` and ``residual_noise [B, A]``, standard
        normal draws (zeros: the deterministic policy); a deterministic one takes neither."""
        if (g_noise is not None, residual_noise is not None) != (self.stochastic, self.stochastic):
            wanted = "g_noise and residual_noise" if self.stochastic else "no noise"
            raise ValueError(f"{self.source} is a {self._kind()} program: it takes {wanted}")
        noise = (g_noise, residual_noise) if self.stochastic else ()
        return self._module(state, step_in_skill, z, *noise)

    def check_sizes(self, state_dim: int, action_shape: tuple[int, ...], source: str) -> None:
        """``ValueError`` naming both sizes unless ``source`` gives states of size ``S`` and takes
        actions of shape ``(A,)``."""
        if int(state_dim) != self.state_dim:
            raise ValueError(
                f"{self.source} takes states of size {self.state_dim} ({self.task}), "
                f"but {source} gives states of size {state_dim}"
            )
        if tuple(action_shape) != (self.action_dim,):
            raise ValueError(
                f"{self.source} gives actions of size {self.action_dim}, but {source} takes actions of shape "
                f"{tuple(action_shape)}"
            )

    def _kind(self) -> str:
        return "stochastic" if self.stochastic else "deterministic"


def load_policy(path: str | Path) -> PolicyProgram:
    """The program of ``reskill export`` at ``path``.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is no ``torch.export`` archive, or one without this package's record
            (or of another format version); the one-line message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no exported policy at {path}: write one with `reskill export RUN --out {path}`")
    extra = {METADATA_FILE: ""}
    program = _read_program(path, extra)
    return PolicyProgram(program, _parse_metadata(extra[METADATA_FILE], path), str(path))


def _read_program(path: Path, extra: dict[str, str]) -> torch.export.ExportedProgram:
    """``torch.export.load`` with one-line errors. It first tries the newer archive layout and logs
    that attempt's traceback on the ``torch.export`` logger when it fails, which for a file that is
    no program at all would print a page before the error: that logger is quieted meanwhile."""
    logger = logging.getLogger("torch.export")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        return torch.export.load(path, extra_files=extra)
    except (RuntimeError, ValueError, KeyError, EOFError, zipfile.BadZipFile, pickle.UnpicklingError) as error:
        first = str(error).strip().split("\n")[0]
        raise ValueError(f"{path} is not a torch.export program ({type(error).__name__}: {first})") from error
    finally:
        logger.setLevel(level)


def _parse_metadata(text: str, path: Path) -> dict[str, Any]:
    """The record read from the archive: refused unless it is this package's, of this version."""
    hint = "export a run with `reskill export RUN --out FILE`"
    try:
        metadata = json.loads(text) if text else None
    except json.JSONDecodeError:
        metadata = None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise ValueError(f"{path} is a torch.export program without reskill_rl's record ({METADATA_FILE}): {hint}")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{path} has policy format {metadata.get('format_version')!r}; this code reads {FORMAT_VERSION}: {hint}"
        )
    missing = [key for key in REQUIRED_KEYS if key not in metadata]
    if missing:
        raise ValueError(f"{path}'s record ({METADATA_FILE}) lacks {', '.join(missing)}: {hint}")
    return metadata
