"""The skill models shipped in the package."""

from __future__ import annotations

import pytest
import torch

from reskill_rl.envs import make_env
from reskill_rl.shipped import SKILLS_DIR, family_of, load_shipped_skills, resolve_skills, shipped_skills_path


def test_the_block_skill_model_is_shipped_and_serves_the_block_tasks():
    model, extra = load_shipped_skills(family_of("reskill/SlipperyPush-v0"))
    assert model.state_dim == 22 and extra["steps"] > 0
    assert extra["val"]["loss_reconstruction"] < 0.02
    env = make_env("reskill/TableCleanup-v0", seed=0)
    state = env.reset()["state"].unsqueeze(0)
    with torch.no_grad():
        z = model.prior.sample(state, torch.Generator().manual_seed(0))
        action = model.decoder(z, state)
    assert action.shape == (1, 4) and action.abs().max() < 1


def test_the_hook_skill_model_is_shipped_and_serves_complex_hook():
    model, extra = load_shipped_skills(family_of("reskill/ComplexHook-v0"))
    assert model.state_dim == 43 and extra["val"]["loss_reconstruction"] < 0.02
    state = make_env("reskill/ComplexHook-v0", seed=0).reset()["state"].unsqueeze(0)
    with torch.no_grad():
        action = model.decoder(model.prior.sample(state), state)
    assert action.shape == (1, 4)


def test_the_kitchen_skill_model_is_shipped_and_decodes_joint_velocities():
    model, extra = load_shipped_skills(family_of("reskill/FrankaKitchen-v0"))
    assert (model.state_dim, model.action_dim, model.horizon) == (59, 9, 10)
    assert extra["val"]["loss_reconstruction"] < 0.05
    state = make_env("reskill/FrankaKitchen-v0", seed=0).reset()["state"].unsqueeze(0)
    with torch.no_grad():
        action = model.decoder(model.prior.sample(state, torch.Generator().manual_seed(0)), state)
    assert action.shape == (1, 9) and action.abs().max() <= 1


def test_families_and_missing_models_are_named():
    assert family_of("reskill/ComplexHook-v0") == "hook"
    with pytest.raises(ValueError, match="no shipped skill family"):
        family_of("FetchPush-v4")
    with pytest.raises(ValueError, match="unknown shipped skill model"):
        shipped_skills_path("arm")


def test_skill_models_are_chosen_by_shipped_name_or_path(tmp_path):
    assert resolve_skills(None, "reskill/TableCleanup-v0") == SKILLS_DIR / "block.pt"
    assert resolve_skills("hook", "reskill/ComplexHook-v0") == SKILLS_DIR / "hook.pt"
    assert resolve_skills("block_ref", "reskill/PyramidStack-v0") == SKILLS_DIR / "block_ref.pt"
    model, extra = load_shipped_skills("block_ref")
    assert model.state_dim == 22 and extra["val"]["loss_reconstruction"] < 0.02
    own = tmp_path / "skills.pt"
    own.write_bytes(b"")
    assert resolve_skills(str(own), "reskill/SlipperyPush-v0") == own
    with pytest.raises(ValueError, match="serves the block tasks"):
        resolve_skills("block_ref", "reskill/ComplexHook-v0")
    with pytest.raises(FileNotFoundError, match="shipped name"):
        resolve_skills(str(tmp_path / "missing.pt"), "reskill/SlipperyPush-v0")
