"""The SAC recipe's update with its loss compiled (``compile: aot_eager``, the default) is the eager
update, bit for bit: the capture removes Python around the arithmetic, not the arithmetic."""

from __future__ import annotations

import pytest
import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate

from reskill_rl.bench.offpolicy import random_transitions
from reskill_rl.recipes import sac
from reskill_rl.training.sac import make_optimizer, sac_update

STATE_DIM, ACTION_DIM = 25, 4


def _updates(compile_mode: str, rounds: int = 3, updates: int = 4) -> tuple[dict, list[dict[str, float]]]:
    """``rounds`` of ``updates`` recipe updates from seed 0 on the same random transitions: the
    loss's final ``state_dict`` and each round's logged means."""
    config = sac.SACRecipeConfig(hidden=[32, 32], batch_size=32, compile=compile_mode)
    torch.manual_seed(0)
    agent = sac.SACAgent(STATE_DIM, ACTION_DIM, config)
    agent.normalizer.fit(torch.randn(64, STATE_DIM))
    loss = agent.make_loss(config)
    optimizer, target = make_optimizer(loss, config.lr), SoftUpdate(loss, tau=config.tau)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(500), batch_size=config.batch_size)
    buffer.extend(random_transitions(500))
    torch.manual_seed(1)
    logged = [sac_update(loss, optimizer, target, buffer, updates) for _ in range(rounds)]
    return agent.state_dict(), logged


def test_the_compiled_loss_updates_the_agent_bit_identically_to_eager():
    eager_state, eager_logged = _updates("none")
    compiled_state, compiled_logged = _updates("aot_eager")
    assert compiled_logged == eager_logged
    assert eager_state.keys() == compiled_state.keys()  # compiling leaves the checkpoint layout alone
    for key, value in eager_state.items():
        assert torch.equal(value, compiled_state[key]), key
    assert eager_logged[0] != eager_logged[-1]  # the agent did move


def test_the_sac_config_refuses_an_unknown_compile_mode():
    with pytest.raises(ValueError, match="compile must be one of"):
        sac.SACRecipeConfig(compile="inductor")
