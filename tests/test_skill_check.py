"""The closed-loop check of a skill model: its prior's skills chained on a task, no residual."""

from __future__ import annotations

import pytest
import torch

from reskill_rl.agent.skill_check import PriorLatentPolicy, encoded_success, prior_success
from reskill_rl.modules import SkillModel, load_skill_model
from reskill_rl.shipped import resolve_skills


def test_the_shipped_block_skills_solve_table_cleanup_sometimes_and_an_untrained_model_never():
    trained, _ = load_skill_model(resolve_skills("block", "reskill/TableCleanup-v0"))
    torch.manual_seed(0)
    untrained = SkillModel(22)
    assert prior_success(trained, "reskill/TableCleanup-v0", episodes=16)["success_rate"] >= 0.1
    assert prior_success(untrained, "reskill/TableCleanup-v0", episodes=16)["success_rate"] == 0.0


def test_the_latent_policy_writes_zeros_or_seeded_draws():
    from tensordict import TensorDict

    td = TensorDict({"state": torch.zeros(5, 22)}, batch_size=[5])
    assert PriorLatentPolicy(4)(td.clone())["g"].abs().sum() == 0
    a, b = (PriorLatentPolicy(4, latent_std=1.0, seed=3)(td.clone())["g"] for _ in range(2))
    assert torch.equal(a, b) and a.std() > 0.5
    with pytest.raises(ValueError, match="latent_std"):
        PriorLatentPolicy(4, latent_std=-1.0)


def test_the_hook_decoder_reproduces_its_controller_given_the_controllers_own_latents():
    from reskill_rl.controllers import make_controller

    trained, _ = load_skill_model(resolve_skills("hook", "reskill/FetchHookSkills-v0"))
    torch.manual_seed(0)
    untrained = SkillModel(43)
    hook = make_controller("hook")
    good = encoded_success(trained, "reskill/FetchHookSkills-v0", hook, episodes=5)
    bad = encoded_success(untrained, "reskill/FetchHookSkills-v0", hook, episodes=5)
    assert good["success_rate"] >= 0.4 and bad["success_rate"] == 0.0
    assert good["reconstruction_mse"] < bad["reconstruction_mse"]
