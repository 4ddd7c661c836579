"""SkillTransform (skills on any TorchRL env) and SkillEnv over any gymnasium env."""

import functools

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from reskill_rl import keys
from reskill_rl.agent.skill_env import SkillEnv
from reskill_rl.agent.skill_transform import SkillTransform, skill_transform_env
from reskill_rl.envs import make_env
from reskill_rl.shipped import load_shipped_skills
from reskill_rl.training.ppo import make_loss, make_optimizer, ppo_update
from reskill_rl.training.reskill import Agent, high_level_batch, low_level_batch, valid_steps
from reskill_rl.training.reskill_config import ReSkillConfig

PUSH = "reskill/SlipperyPush-v0"


@pytest.fixture(scope="module")
def block_skills():
    return load_shipped_skills("block")[0]


def agent_for(model, **overrides):
    return Agent(model, ReSkillConfig.for_task("slippery_push", **overrides))


def run_skills(env, gs, **reset_kwargs):
    """Step ``env`` through the skills ``gs [K, Z]`` (the same for every sub-env), resetting after a
    done skill; the ``K`` stacked transitions."""
    torch.manual_seed(0)  # the residual's draws
    td, steps = env.reset(**reset_kwargs), []
    for g in gs:
        td.set(keys.HL_ACTION, g.expand(*env.batch_size, -1).clone())
        td = env.step(td)
        steps.append(td.clone())
        td = env.step_mdp(td)
        if td["done"].any():
            td = env.reset()
    return torch.stack(steps)


def replay_actions(inner, gs, skill_model, residual):
    """Check one path's inner steps ``inner [K, H]`` (skills ``gs [K, Z]``) against what they
    claim, step by step from the path's own records: ``z`` the prior's map of ``g`` at the skill's
    first state, the decoded actions the torch decoder's at the recorded states, the action and
    log-probability the residual's, and the next state, reward and flags those of a plain env,
    seeded as the path was, stepped with the recorded actions."""
    env = make_env(PUSH, horizon=15)
    td = env.reset(seed=0)
    close = torch.testing.assert_close  # float32 defaults: rounding only, nothing chaotic in between
    for k, g in enumerate(gs):
        skill = inner[k][inner[k][keys.VALID].squeeze(-1)]
        state, z = skill[keys.STATE], skill[keys.SKILL_Z]
        close(state[0], td[keys.STATE], msg=f"skill {k}: the first state is not the env's")
        close(z, skill_model.prior.inverse(g[None], state[:1]).expand_as(z), msg=f"skill {k}: z")
        close(skill[keys.DECODED_ACTION], skill_model.decoder(z, state), msg=f"skill {k}: decoded_action")
        close(skill[keys.NEXT_DECODED_ACTION], skill_model.decoder(z, skill[keys.NEXT_STATE]))
        residual_steps = (skill[keys.DECODED_ACTION] + skill[keys.RESIDUAL_WEIGHT] * skill[keys.RESIDUAL]).clamp(-1, 1)
        close(skill[keys.ACTION], residual_steps, msg=f"skill {k}: action")
        loc, scale = residual(state, z, skill[keys.DECODED_ACTION])
        log_prob = torch.distributions.Normal(loc, scale).log_prob(skill[keys.RESIDUAL]).sum(-1, keepdim=True)
        close(skill[keys.RESIDUAL_LOG_PROB].reshape(log_prob.shape), log_prob, msg=f"skill {k}: log-prob")
        for step in skill.unbind(0):
            td = env.step(td.set("action", step[keys.ACTION]))
            for key in (keys.STATE, "reward", "terminated", "truncated", keys.SUCCESS):
                recorded = step[keys.NEXT_STATE] if key == keys.STATE else step[key]
                close(recorded, td["next", key].reshape(recorded.shape).to(recorded.dtype), msg=f"skill {k}: {key}")
            td = env.step_mdp(td)
        if td["done"].any():
            td = env.reset()


def test_the_transform_repeats_skill_env_on_the_same_seeds_and_actions(block_skills):
    torch.manual_seed(1)  # the residual's initial weights
    residual = agent_for(block_skills, gate_center=0.0).residual  # w ~ 1: the residual acts
    gs = torch.randn(5, block_skills.z_dim, generator=torch.Generator().manual_seed(1))
    # horizon 15: the second skill ends with the episode after 5 steps
    transform = run_skills(skill_transform_env(PUSH, block_skills, residual, horizon=15), gs, seed=0)
    fast = run_skills(SkillEnv(PUSH, block_skills, residual, num_envs=1, seed=0, horizon=15), gs)[:, 0]
    for path in (transform, fast):
        assert path["next", keys.SKILL_LEN].flatten().tolist() == [10, 5, 10, 5, 10]
        assert path["next", "done"].flatten().tolist() == [False, True, False, True, False]
    inner, fast_inner = transform["next", keys.INNER], fast["next", keys.INNER]
    assert inner.batch_size == fast_inner.batch_size == torch.Size([5, 10])
    assert set(inner.keys()) == set(fast_inner.keys())
    for key in (keys.VALID, "done", keys.RESIDUAL_WEIGHT):
        assert torch.equal(inner[key], fast_inner[key]), key
    # The two paths decode differently (SkillEnv with numpy passes, the transform with the torch
    # modules), equal to float32 rounding, which contacts amplify over a skill's steps by a factor
    # that depends on the CPU's arithmetic (1e-7 to 4.5e-4 in the state here, more on CI's
    # machine). So each path is checked against its own records, step by step, where nothing can
    # amplify, and the two paths against each other where nothing has yet: the same first states.
    with torch.no_grad():
        for path in (inner, fast_inner):
            replay_actions(path, gs, block_skills, residual)
    torch.testing.assert_close(inner[[0, 2, 4], 0][keys.STATE], fast_inner[[0, 2, 4], 0][keys.STATE])


def test_the_transformed_env_passes_check_env_specs_and_skips_ended_sub_envs(block_skills):
    check_env_specs(skill_transform_env(PUSH, block_skills, agent_for(block_skills).residual, seed=0))
    # two sub-envs whose episodes end at different inner steps of the same skill
    factories = [functools.partial(make_env, PUSH, horizon=h) for h in (13, 15)]
    env = TransformedEnv(SerialEnv(2, factories), SkillTransform(block_skills))
    check_env_specs(env)
    rollout = env.rollout(4, break_when_any_done=False)
    assert rollout["next", keys.SKILL_LEN].squeeze(-1).tolist() == [[10, 3, 10, 3], [10, 5, 10, 5]]
    assert rollout["next", "done"].squeeze(-1).tolist() == [[False, True, False, True]] * 2
    assert rollout["next", keys.STEP_COUNT].squeeze(-1).tolist() == [[10, 13, 10, 13], [10, 15, 10, 15]]
    inner = rollout["next", keys.INNER]
    assert inner[keys.VALID][:, 1].squeeze(-1).sum(-1).tolist() == [3, 5]
    assert inner["done"][0, 1, 2:].all() and not inner["done"][1, 1, :4].any()
    last = rollout["next", keys.SKILL_LEN][:, 1, 0].long() - 1
    torch.testing.assert_close(rollout["next", keys.STATE][:, 1], inner[keys.NEXT_STATE][[0, 1], 1, last])


def test_a_state_of_the_wrong_size_or_a_missing_state_is_a_clear_error(block_skills):
    with pytest.raises(ValueError, match=r"states of size 22, but the env's 'state' gives states of size 43"):
        make_env("reskill/ComplexHook-v0").append_transform(SkillTransform(block_skills)).reset()
    with pytest.raises(KeyError, match="'skill_state'"):
        make_env(PUSH).append_transform(SkillTransform(block_skills, state_key="skill_state")).reset()


def test_a_ppo_update_runs_on_batches_from_the_transform_path(block_skills):
    torch.manual_seed(0)
    config = ReSkillConfig.for_task("slippery_push", gate_center=0.0, env={"horizon": 20})
    agent = Agent(block_skills, config)
    collector = Collector(
        skill_transform_env(PUSH, block_skills, agent.residual, seed=0, horizon=20),
        agent.policy,
        frames_per_batch=6,
        total_frames=6,
        auto_register_policy_transforms=False,
    )
    data = next(iter(collector)).unsqueeze(0)  # [1 env, 6 skills]
    collector.shutdown()
    for level, batch, action, log_prob, actor, critic, steps in (
        (
            "hl",
            high_level_batch(data),
            keys.HL_ACTION,
            keys.HL_ACTION_LOG_PROB,
            agent.hl_actor,
            agent.hl_critic,
            ("next", keys.SKILL_LEN),
        ),
        ("ll", low_level_batch(data), keys.RESIDUAL, keys.RESIDUAL_LOG_PROB, agent.ll_actor, agent.ll_critic, None),
    ):
        cfg = getattr(config, level)
        loss, gae = make_loss(actor, critic, cfg, action, log_prob, steps)
        with torch.no_grad():
            gae(batch)
        if level == "ll":
            batch = valid_steps(batch)
            assert batch.batch_size == torch.Size([60])
        before = [p.clone() for p in actor.parameters()]
        out = ppo_update(loss, make_optimizer(actor, critic, cfg), batch, cfg)
        assert all(torch.isfinite(torch.tensor(v)) for v in out.values())
        assert any((p - b).abs().sum() > 0 for p, b in zip(actor.parameters(), before, strict=True)), level


def test_skill_env_over_any_gymnasium_env_with_a_state_function(block_skills):
    import gymnasium as gym
    import gymnasium_robotics

    from reskill_rl.envs.layout import fetch_block_state

    gym.register_envs(gymnasium_robotics)
    env = SkillEnv("FetchPush-v4", block_skills, state_fn=fetch_block_state, num_envs=2, seed=0)
    check_env_specs(env)
    rollout = env.rollout(5)
    assert env.episode_steps == 50 and rollout["next", "done"][:, -1].all()  # FetchPush's own 50-step limit
    assert rollout["next", keys.INNER, keys.STATE].shape == (2, 5, 10, 22)
    factory = functools.partial(gym.make, "FetchPush-v4")  # a factory works as an id does
    assert SkillEnv(factory, block_skills, state_fn=fetch_block_state).state_dim == 22
    with pytest.raises(ValueError, match=r"states of size 22, but FetchPush-v4 gives states of size 28"):
        SkillEnv("FetchPush-v4", block_skills)  # the default state: observation [25] + desired_goal [3]


def test_the_fetch_push_example_in_the_docs_runs(capsys):
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "skills_anywhere.md").read_text()
    example = text.split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(example, "docs/skills_anywhere.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "torch.Size([5, 10, 4])" in printed and "tensor([10, 20, 30, 40, 50])" in printed
