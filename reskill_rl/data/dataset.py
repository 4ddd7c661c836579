"""Skill windows from a demonstration dataset: states ``[B, H, S]``, actions ``[B, H, A]``.

Windows are sampled uniformly over every valid window start, not per trajectory: a trajectory of
length ``T`` offers ``T - H + 1`` windows, and each of them is equally likely. TorchRL's
``SliceSampler`` picks a trajectory first and then a start within it, which over-weights short
trajectories; this sampler is a few lines of index arithmetic instead. The train/validation split
is by trajectory, so no validation window shares steps with a training one.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from reskill_rl import keys
from reskill_rl.data.format import read_manifest, shard_dir, verify_shard
from reskill_rl.envs.registration import env_class

STATES, ACTIONS, RAW_ACTIONS = keys.WINDOW_STATES, keys.WINDOW_ACTIONS, keys.WINDOW_RAW_ACTIONS
"""Keys of a window batch: float32 ``[B, H, S]``, ``[B, H, 4]`` (executed) and ``[B, H, 4]`` (raw)."""


def load_steps(root: str | Path, allow_incomplete: bool = False) -> tuple[dict, TensorDict, TensorDict]:
    """The manifest and all shards of a dataset, concatenated: ``(manifest, steps, trajectories)``.

    ``trajectories["start"]`` indexes the concatenated ``steps``.

    Raises:
        FileNotFoundError: no dataset, or a shard the manifest lists is missing.
        ValueError: a corrupt shard or manifest, a dataset still being collected (unless
            ``allow_incomplete``), or a state layout that does not match the env's.
    """
    root = Path(root)
    manifest = read_manifest(root)
    config = manifest["config"]
    layout = env_class(config["env_id"]).layout
    recorded = manifest["layout"]
    if recorded["state_dim"] != layout.state_dim or recorded["fields"] != layout.names():
        raise ValueError(
            f"{root / 'manifest.json'}: the dataset's state layout "
            f"({recorded['state_dim']}-d, fields {recorded['fields']}) does not match {config['env_id']}'s "
            f"({layout.state_dim}-d, fields {layout.names()}); re-collect it"
        )
    if not manifest["complete"] and not allow_incomplete:
        raise ValueError(
            f"the dataset at {root} is incomplete ({len(manifest['shards'])} shards written); "
            f"finish it with `reskill collect ... --out {root} --resume`, or pass allow_incomplete=True"
        )
    steps, trajectories, offset = [], [], 0
    for index in manifest["shards"]:
        path = shard_dir(root, index)
        if not path.is_dir():
            raise FileNotFoundError(f"shard {path} listed in {root / 'manifest.json'} is missing")
        verify_shard(path)
        try:
            shard = TensorDict.load_memmap(path).to_tensordict()  # reads every file now, not lazily later
            shard_steps, shard_trajectories = shard["steps"], shard["trajectories"]
        except Exception as error:  # tensordict and numpy raise several kinds for a damaged memmap
            raise ValueError(f"shard {path} is corrupt: {type(error).__name__}: {error}") from error
        width = shard_steps[STATES].shape[-1]
        if width != layout.state_dim:
            raise ValueError(f"shard {path} holds {width}-d states, but the dataset's layout is {layout.state_dim}-d")
        if int(shard_trajectories["length"].sum()) != shard_steps.shape[0]:
            raise ValueError(
                f"shard {path} is corrupt: its trajectory lengths do not add up to its {shard_steps.shape[0]} steps"
            )
        shard_trajectories["start"] += offset
        offset += shard_steps.shape[0]
        steps.append(shard_steps)
        trajectories.append(shard_trajectories)
    if not steps:
        raise ValueError(f"the dataset at {root} holds no shards yet")
    return manifest, torch.cat(steps), torch.cat(trajectories)


class SkillDataset:
    """H-step skill windows of one split of a dataset made by ``reskill collect``.

    Args:
        root: the dataset folder.
        horizon: skill length H (10 in the paper).
        split: ``"train"`` or ``"val"``.
        val_fraction: share of trajectories held out for validation (at least one).
        split_seed: seed of the trajectory permutation that makes the split.

    Example:
        >>> data = SkillDataset("data/block", horizon=10)
        >>> batch = data.sample(128)        # TensorDict [128]: states [128, 10, 22], actions [128, 10, 4]
    """

    def __init__(
        self,
        root: str | Path,
        horizon: int = 10,
        split: str = "train",
        val_fraction: float = 0.01,
        split_seed: int = 0,
        loaded: tuple[dict, TensorDict, TensorDict] | None = None,
    ):
        if split not in ("train", "val"):
            raise ValueError(f"split must be 'train' or 'val', got {split!r}")
        if not 0 < val_fraction < 1:
            raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction}")
        self.root, self.horizon, self.split = Path(root), horizon, split
        self.manifest, self.steps, trajectories = loaded if loaded is not None else load_steps(root)
        order = torch.randperm(trajectories.shape[0], generator=torch.Generator().manual_seed(split_seed))
        n_val = max(1, round(val_fraction * trajectories.shape[0]))
        chosen = order[:n_val] if split == "val" else order[n_val:]
        self.trajectories = trajectories[chosen.sort().values]
        lengths = self.trajectories["length"]
        usable = lengths >= horizon
        if not usable.any():
            raise ValueError(f"no {split} trajectory of {self.root} is at least {horizon} steps long")
        self.window_starts = _ranges(self.trajectories["start"][usable], lengths[usable] - horizon + 1)
        """Row of ``steps`` where each valid window begins, int64 ``[W]``."""

    @classmethod
    def splits(
        cls, root: str | Path, horizon: int = 10, val_fraction: float = 0.01, split_seed: int = 0
    ) -> tuple[SkillDataset, SkillDataset]:
        """``(train, val)``, reading the dataset from disk once for both."""
        loaded = load_steps(root)
        return tuple(cls(root, horizon, split, val_fraction, split_seed, loaded) for split in ("train", "val"))

    def __len__(self) -> int:
        return self.window_starts.shape[0]

    @property
    def state_dim(self) -> int:
        return self.steps[STATES].shape[-1]

    @property
    def action_dim(self) -> int:
        return self.steps[ACTIONS].shape[-1]

    def states(self) -> torch.Tensor:
        """Every state of this split's trajectories, ``[N, S]`` (for normalisation statistics)."""
        return self.steps[STATES][_ranges(self.trajectories["start"], self.trajectories["length"])]

    def windows(self, window_index: torch.Tensor) -> TensorDict:
        """The windows with the given indices (into ``window_starts``): a TensorDict ``[B]``."""
        rows = self.window_starts[window_index].unsqueeze(-1) + torch.arange(self.horizon)
        batch = self.steps[rows]
        batch.batch_size = window_index.shape
        return batch

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> TensorDict:
        """``batch_size`` windows drawn uniformly (with replacement) over all valid starts."""
        return self.windows(torch.randint(len(self), (batch_size,), generator=generator))


def _ranges(starts: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
    """``cat([arange(s, s + n) for s, n in zip(starts, counts)])``, without a Python loop."""
    offsets = torch.arange(int(counts.sum())) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
    return torch.repeat_interleave(starts, counts) + offsets
