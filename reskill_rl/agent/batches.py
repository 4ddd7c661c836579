"""The two training batches one skill-env rollout gives: one row per skill, one row per inner step."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from reskill_rl import keys

_NEXT_FROM_INNER = {
    keys.STATE: keys.NEXT_STATE,
    keys.SKILL_Z: keys.SKILL_Z,
    keys.DECODED_ACTION: keys.NEXT_DECODED_ACTION,
}
_STEP_KEYS = ("reward", "done", "terminated", "truncated", keys.SUCCESS)


def high_level_batch(data: TensorDictBase) -> TensorDictBase:
    """The rollout without its inner steps: batch ``[N, T]`` (env, skill), the high-level
    transitions ``(state, g, g_log_prob) -> next (state, reward, done, skill_len)``."""
    return data.exclude(keys.INNER, ("next", keys.INNER))


def low_level_batch(data: TensorDictBase) -> TensorDictBase:
    """The inner steps as residual-policy transitions, batch ``[..., T * H]``, time contiguous per env.

    Root: ``state``, ``z``, ``decoded_action`` (the residual's input), ``residual``,
    ``residual_log_prob``, ``residual_weight``, ``valid``. ``"next"``: the next input (next
    state, same ``z``, the decoder's action there), ``reward``, ``done``, ``terminated``,
    ``truncated``, ``is_success``. Steps never taken have ``done = True``, so GAE run on this
    batch never carries a value across them; drop them afterwards with :func:`valid_steps`.
    """
    inner = data.get(("next", keys.INNER))
    *lead, t, h = inner.shape
    shape = [*lead, t * h]
    inner = inner.reshape(shape)
    root = {
        key: inner.get(key)
        for key in (
            keys.STATE,
            keys.SKILL_Z,
            keys.DECODED_ACTION,
            keys.RESIDUAL,
            keys.RESIDUAL_LOG_PROB,
            keys.RESIDUAL_WEIGHT,
            keys.VALID,
        )
    }
    nxt = {key: inner.get(source) for key, source in _NEXT_FROM_INNER.items()}
    nxt.update({key: inner.get(key) for key in _STEP_KEYS})
    return TensorDict({**root, "next": TensorDict(nxt, batch_size=shape)}, batch_size=shape)


def valid_steps(batch: TensorDictBase) -> TensorDictBase:
    """The rows of a :func:`low_level_batch` that were taken, flattened: batch ``[M]``."""
    flat = batch.reshape(-1)
    return flat[flat.get(keys.VALID).reshape(-1)]


def finished_episodes(data: TensorDictBase) -> dict[str, torch.Tensor]:
    """Episodes that ended in a rollout: ``success`` (``is_success`` at their last step, bool
    ``[E]``) and ``episode_return`` (float ``[E]``)."""
    done = data.get(("next", "done")).squeeze(-1)
    return {
        "success": data.get(("next", keys.SUCCESS)).squeeze(-1)[done],
        "episode_return": data.get(("next", keys.EPISODE_REWARD)).squeeze(-1)[done],
    }
