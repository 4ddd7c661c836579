"""The episodes that ended in a TorchRL rollout, and how they went."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from reskill_rl import keys


def finished_episodes(data: TensorDictBase) -> dict[str, torch.Tensor]:
    """Episodes that ended in a rollout: ``success`` (``is_success`` at their last step, bool
    ``[E]``) and ``episode_return`` (float ``[E]``)."""
    done = data.get(("next", "done")).squeeze(-1)
    return {
        "success": data.get(("next", keys.SUCCESS)).squeeze(-1)[done],
        "episode_return": data.get(("next", keys.EPISODE_REWARD)).squeeze(-1)[done],
    }
