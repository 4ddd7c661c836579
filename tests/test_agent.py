"""The ReSkill agent: skill env, gate, the two batches, weight sync, resume, and learning."""

import functools
import json
import math

import numpy as np
import pytest
import torch
from torchrl.collectors import MultiSyncCollector
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from reskill_rl import keys
from reskill_rl.agent.gate import ResidualGate
from reskill_rl.agent.skill_env import SkillEnv
from reskill_rl.agent.skill_transform import skill_transform_env
from reskill_rl.envs import env_class
from reskill_rl.envs.params import resolve
from reskill_rl.recipes.reskill import train as train_reskill
from reskill_rl.shipped import load_shipped_skills
from reskill_rl.training.checkpoints import read_checkpoint
from reskill_rl.training.config import OVERLAYS_DIR
from reskill_rl.training.reskill import (
    Agent,
    check_inputs,
    high_level_batch,
    low_level_batch,
    make_collector,
    valid_steps,
)
from reskill_rl.training.reskill_config import ReSkillConfig

PUSH = "reskill/SlipperyPush-v0"


@pytest.fixture(scope="module")
def block_skills():
    return load_shipped_skills("block")[0]


def residual_policy(model, enabled=True, center=10_000.0):
    return Agent(model, ReSkillConfig.for_task("slippery_push", residual=enabled, gate_center=center)).residual


def test_gate_follows_the_logistic_formula():
    gate = ResidualGate(center=10_000, rate=3e-4)
    for x in (0, 5_000, 10_000, 20_000, 50_000):
        gate.set_env_steps(x)
        assert gate.weight() == pytest.approx(1 / (1 + math.exp(-3e-4 * (x - 10_000))))
    assert gate.weight(10_000) == pytest.approx(0.5)
    assert ResidualGate(enabled=False).weight(1e9) == 0.0
    with pytest.raises(ValueError, match="rate"):
        ResidualGate(rate=0.0)


def test_skill_env_specs_and_the_summed_reward(block_skills):
    # a generous success radius on a normal table, so that some inner steps are rewarded
    env = SkillEnv(
        PUSH, block_skills, residual_policy(block_skills), num_envs=2, seed=0, friction=1.0, distance_threshold=0.3
    )
    check_env_specs(env)
    rollout = env.rollout(6, break_when_any_done=False)
    inner = rollout["next", keys.INNER]
    assert inner.batch_size == torch.Size([2, 6, 10])
    assert inner["reward"].sum() > 0
    torch.testing.assert_close(rollout["next", "reward"], inner["reward"].sum(-2))
    # the residual weight was the gate's, the executed action is the clipped sum
    w = env.residual.gate.weight()
    expected = (inner[keys.DECODED_ACTION] + w * inner[keys.RESIDUAL]).clamp(-1, 1)
    torch.testing.assert_close(inner[keys.ACTION], expected)
    # inner states chain: each step's next state is the following step's state
    torch.testing.assert_close(inner[keys.NEXT_STATE][:, :, :-1], inner[keys.STATE][:, :, 1:])


@pytest.mark.parametrize("beta", [0.0, 0.9, 1.0, [0.0, 0.0, 0.0, 1.0]])
def test_residual_noise_is_correlated_over_a_skill_as_configured(block_skills, beta):
    torch.manual_seed(0)
    config = ReSkillConfig.for_task("slippery_push", residual_noise_correlation=beta)
    residual = Agent(block_skills, config).residual
    env = SkillEnv(PUSH, block_skills, residual, num_envs=8, seed=0)
    inner = env.rollout(6, break_when_any_done=False)["next", keys.INNER]
    with torch.no_grad():
        loc, scale = residual(inner[keys.STATE], inner[keys.SKILL_Z], inner[keys.DECODED_ACTION])
    noise = (inner[keys.RESIDUAL] - loc) / scale  # [8, 6, H, A]: the standard-normal draws
    lag1 = (noise[:, :, 1:] * noise[:, :, :-1]).mean((0, 1, 2))  # [A]: per action dimension
    across_skills = (noise[:, 1:, 0] * noise[:, :-1, -1]).mean()  # a skill's first draw is fresh
    expected = torch.tensor(beta).expand(4)
    assert lag1.mean() == pytest.approx(float(expected.mean()), abs=0.12)
    torch.testing.assert_close(lag1, expected, atol=0.3, rtol=0)  # each dimension its own beta (fewer samples)
    assert across_skills == pytest.approx(0.0, abs=0.15)
    assert noise.std() == pytest.approx(1.0, abs=0.1)  # the marginal stays the policy's Gaussian
    for bad in (1.5, [0.0, 1.0, 2.0, 0.0]):
        with pytest.raises(ValueError, match="residual_noise_correlation"):
            ReSkillConfig.for_task("slippery_push", residual_noise_correlation=bad)
    with pytest.raises(ValueError, match="4 of them"):  # a number per action dimension, and Fetch has 4
        Agent(block_skills, ReSkillConfig.for_task("slippery_push", residual_noise_correlation=[0.0, 1.0]))


def test_a_skill_stops_when_the_episode_ends(block_skills):
    env = SkillEnv(PUSH, block_skills, residual_policy(block_skills), num_envs=2, seed=1, horizon=15)
    rollout = env.rollout(4, break_when_any_done=False)
    assert rollout["next", keys.SKILL_LEN].squeeze(-1).tolist() == [[10, 5, 10, 5]] * 2
    assert rollout["next", "done"].squeeze(-1).tolist() == [[False, True, False, True]] * 2
    valid = rollout["next", keys.INNER, keys.VALID].squeeze(-1)
    assert valid[:, 1].sum(-1).tolist() == [5, 5]
    assert rollout["next", keys.INNER, "reward"][:, 1, 5:].abs().sum() == 0
    assert rollout["next", keys.INNER, "done"][:, 1, 4:].all()  # the last taken step and those after it
    # the episode is 15 env steps: 10 + 5
    assert int(valid[:, :2].sum()) == 2 * 15


@pytest.mark.parametrize("enabled", [True, False])
def test_without_residual_the_executed_actions_are_the_decoded_ones(block_skills, enabled):
    # enabled at a gate centre far in the future gives w ~ 0; disabled gives w = 0 exactly
    residual = residual_policy(block_skills, enabled=enabled, center=1e9)
    env = SkillEnv(PUSH, block_skills, residual, num_envs=2, seed=2)
    inner = env.rollout(3)["next", keys.INNER]
    torch.testing.assert_close(inner[keys.ACTION], inner[keys.DECODED_ACTION])
    assert inner[keys.RESIDUAL].abs().sum() > 0  # the residual was sampled, only weighted away
    env_none = SkillEnv(PUSH, block_skills, None, num_envs=1, seed=2)
    inner = env_none.rollout(2)["next", keys.INNER]
    torch.testing.assert_close(inner[keys.ACTION], inner[keys.DECODED_ACTION])


def test_deterministic_mode_uses_the_means(block_skills):
    residual = residual_policy(block_skills, center=0.0)
    residual.gate.set_env_steps(1e6)  # w = 1
    env = SkillEnv(PUSH, block_skills, residual, num_envs=1, seed=3)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        inner = env.rollout(2)["next", keys.INNER]
    loc, _ = residual(inner[keys.STATE], inner[keys.SKILL_Z], inner[keys.DECODED_ACTION])
    torch.testing.assert_close(inner[keys.RESIDUAL], loc)


def test_the_fast_residual_sample_has_the_loss_actors_log_prob(block_skills):
    from tensordict import TensorDict

    from reskill_rl.agent.networks import residual_actor

    residual = residual_policy(block_skills)
    torch.manual_seed(0)
    state, z, decoded = torch.randn(5, 22), torch.randn(5, 4), torch.rand(5, 4) * 2 - 1
    delta, log_prob = residual.sample(state, z, decoded)
    td = TensorDict({keys.STATE: state, keys.SKILL_Z: z, keys.DECODED_ACTION: decoded}, batch_size=[5])
    dist = residual_actor(residual).get_dist(td)
    torch.testing.assert_close(log_prob, dist.log_prob(delta))


def test_the_inner_step_matches_the_torch_modules_run_step_by_step(block_skills):
    """The skill env's numpy inner step (the modules' numpy kernels) against the torch modules, step by step from
    the same seeds: one skill, sub-envs seeded as the env seeds them. Each step is recomputed from
    the env's recorded state and the simulator stepped with its recorded action, so the float32 gap
    of numpy and torch arithmetic stays rounding: fed forward, the contacts amplify it by a factor
    that depends on the machine's CPU."""
    import gymnasium as gym

    from reskill_rl.agent.skill_env import flat_state

    torch.manual_seed(3)  # the residual's initial weights, so every run compares the same trajectories
    residual = residual_policy(block_skills, center=0.0)  # w = 0.95: the residual moves the arm
    env = SkillEnv(PUSH, block_skills, residual, num_envs=2, seed=5)
    td = env.reset()
    td[keys.HL_ACTION] = g = torch.randn(2, 4, generator=torch.Generator().manual_seed(7))
    torch.manual_seed(11)
    inner = env.step(td)["next", keys.INNER]

    torch.manual_seed(11)
    envs = [gym.make(PUSH, disable_env_checker=True) for _ in range(2)]

    def step(actions):
        return torch.stack([torch.from_numpy(flat_state(e.step(a)[0])) for e, a in zip(envs, actions, strict=True)])

    state = torch.stack([torch.from_numpy(flat_state(e.reset(seed=5 + i)[0])) for i, e in enumerate(envs)])
    close = torch.testing.assert_close
    with torch.no_grad():
        z = block_skills.prior.inverse(g, state)
        close(inner[keys.SKILL_Z], z.unsqueeze(1).expand(2, 10, 4))
        noise = None
        for t in range(block_skills.horizon):
            close(inner[keys.STATE][:, t], state)
            state = inner[keys.STATE][:, t]
            decoded = block_skills.decoder(z, state)
            action, delta, log_prob, noise = residual.act(state, z, decoded, residual.gate.weight(), False, noise)
            close(inner[keys.DECODED_ACTION][:, t], decoded)
            close(inner[keys.RESIDUAL][:, t], delta)
            close(inner[keys.RESIDUAL_LOG_PROB][:, t], log_prob)
            close(inner[keys.ACTION][:, t], action)
            state = step(inner[keys.ACTION][:, t].numpy())
            close(inner[keys.NEXT_STATE][:, t], state)
    close(inner[keys.NEXT_DECODED_ACTION][:, -1], block_skills.decoder(z, state))


def test_skill_env_rejects_a_wrong_state_size_and_action_shape(block_skills):
    with pytest.raises(ValueError, match="states of size 22"):
        SkillEnv("reskill/ComplexHook-v0", block_skills)
    env = SkillEnv(PUSH, block_skills, num_envs=2)
    td = env.reset()
    td[keys.HL_ACTION] = torch.zeros(2, 3)
    with pytest.raises(ValueError, match="shape"):
        env._step(td)


def tiny_config(**overrides):
    values = dict(
        env_steps=400,
        num_envs=2,
        skills_per_batch=20,
        eval_every=200,
        eval_episodes=2,
        final_eval_episodes=2,
        checkpoint_every=200,
        env={"horizon": 50},
    )
    values.update(overrides)
    return ReSkillConfig.for_task("slippery_push", **values)


def test_both_batches_have_the_documented_keys_and_shapes(block_skills):
    config = tiny_config()
    agent = Agent(block_skills, config)
    collector = make_collector(config, block_skills, agent, total_skills=20)
    data = next(iter(collector))
    collector.shutdown()
    assert data.batch_size == torch.Size([2, 10])  # num_envs x skills per env
    hl = high_level_batch(data)
    assert keys.INNER not in hl and keys.INNER not in hl["next"]
    for key in (
        keys.STATE,
        keys.HL_ACTION,
        keys.HL_ACTION_LOG_PROB,
        ("next", keys.STATE),
        ("next", keys.SKILL_LEN),
        ("next", "reward"),
        ("next", "done"),
    ):
        assert key in hl.keys(include_nested=True), key
    ll = low_level_batch(data)
    assert ll.batch_size == torch.Size([2, 100])
    assert ll["next", keys.STATE].shape == (2, 100, 22) and ll[keys.RESIDUAL].shape == (2, 100, 4)
    # time is contiguous per env: inner steps 0..99 of env 0 are one 50-step episode, then another
    done = ll["next", "done"][0, :, 0]
    assert done.nonzero().flatten().tolist() == [49, 99]
    within = ~done[:-1]
    torch.testing.assert_close(ll["next", keys.STATE][0, :-1][within], ll[keys.STATE][0, 1:][within])
    assert valid_steps(ll).batch_size == torch.Size([200])
    torch.testing.assert_close(ll["next", "reward"].sum(), hl["next", "reward"].sum())


@pytest.mark.parametrize("path", ["skill_env", "skill_transform", "async"])
def test_residual_weights_reach_the_collector_workers(block_skills, path):
    config = tiny_config(workers=2, skills_per_batch=8, collector="async" if path == "async" else "sync")
    agent = Agent(block_skills, config)
    if path == "skill_transform":  # the workers' envs hold no residual of their own: they must read the synced policy's
        factory = functools.partial(skill_transform_env, PUSH, block_skills, None, seed=0, horizon=50)
        collector = MultiSyncCollector(
            [factory] * 2, agent.policy, frames_per_batch=8, total_frames=24, auto_register_policy_transforms=False
        )
    else:
        collector = make_collector(config, block_skills, agent, total_skills=48)
    # async: each worker may have one batch under way when the weights change, begun with the old
    # ones; the batch after those (the third) was begun after the update returned
    lag = 2 if path == "async" else 0
    batches = iter(collector)
    try:
        before = next(batches)["next", keys.INNER, keys.RESIDUAL]
        with torch.no_grad():  # an "update": the residual's mean becomes +5 everywhere
            agent.residual.head.mean.net[-1].bias.fill_(5.0)
        collector.update_policy_weights_()
        for _ in range(lag):
            next(batches)
        after = next(batches)["next", keys.INNER, keys.RESIDUAL]
    finally:
        collector.shutdown()
    assert before.abs().mean() < 2.0
    assert (after > 2.0).float().mean() > 0.99


def test_the_collector_setting_is_checked():
    with pytest.raises(ValueError, match="collector must be 'sync' or 'async', got 'fast'"):
        tiny_config(collector="fast")
    with pytest.raises(ValueError, match="local backend only"):
        tiny_config(collector="async", backend="ray")


def test_async_collection_trains_end_to_end(tmp_path, block_skills):
    """``collector="async"`` with one worker: the collection runs in its own process, every batch
    is trained on, and the trained weights are the ones checkpointed."""
    config = tiny_config(collector="async", eval_every=400, checkpoint_every=400)
    summary = train_reskill(config, tmp_path / "run", progress_bar=False)
    assert summary["env_steps"] == 400 and summary["updates"] == 2  # 40 skills, 20 per batch
    torch.manual_seed(config.seed)  # the run's initial weights, drawn as train_reskill draws them
    fresh = Agent(check_inputs(config), config).state_dict()
    trained = read_checkpoint(tmp_path / "run")["agent"]
    for name in ("hl_actor", "residual"):  # both levels were updated
        changed = [key for key in fresh if key.startswith(name) and not torch.equal(fresh[key], trained[key])]
        assert changed, name


def test_the_residual_is_not_trained_while_its_gate_is_nearly_closed(tmp_path, block_skills):
    """A gate centred far beyond the budget (w < 1% on every batch): the high level learns, the
    residual and its critic keep their initial weights, since their gradient would be noise."""
    config = tiny_config(gate_center=1e6, gate_rate=1e-4, eval_every=400, checkpoint_every=400)
    train_reskill(config, tmp_path / "run", progress_bar=False)
    torch.manual_seed(config.seed)
    fresh = Agent(check_inputs(config), config).state_dict()
    trained = read_checkpoint(tmp_path / "run")["agent"]
    changed = {key for key in fresh if not torch.equal(fresh[key], trained[key])}
    assert any(key.startswith("hl_actor") for key in changed)
    assert not [key for key in changed if key.startswith(("residual.head", "ll_critic"))], changed


def test_training_writes_its_files_and_resume_continues_the_step_count(tmp_path, block_skills):
    out = tmp_path / "run"
    summary = train_reskill(tiny_config(), out, progress_bar=False)
    assert summary["env_steps"] == 400
    for name in ("config.json", "checkpoint/manifest.json", "metrics.csv", "summary.json"):
        assert (out / name).is_file(), name
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"env_steps", "success_rate", "episode_return", "residual_weight"} <= set(header)
    with pytest.raises(FileExistsError):
        train_reskill(tiny_config(), out, progress_bar=False)
    # a killed run evaluated once more after its last checkpoint: that row must not appear twice
    metrics = out / "metrics.csv"
    metrics.write_text(metrics.read_text() + metrics.read_text().splitlines()[-1].replace("400", "600", 1) + "\n")
    resumed = train_reskill(tiny_config(env_steps=800), out, resume=True, progress_bar=False)
    assert resumed["env_steps"] == 800
    progress = read_checkpoint(out)["progress"]
    assert [row["env_steps"] for row in progress["evaluations"]] == [0, 200, 400, 600, 800]
    assert [int(line.split(",")[0]) for line in metrics.read_text().splitlines()[1:]] == [0, 200, 400, 600, 800]
    assert json.loads((out / "summary.json").read_text())["env_steps"] == 800
    with pytest.raises(ValueError, match="differs in"):
        train_reskill(tiny_config(env_steps=1200, seed=5), out, resume=True, progress_bar=False)


def test_a_corrupt_checkpoint_is_reported_with_its_path(tmp_path):
    """Either format: a truncated ``state.pt`` in ``checkpoint/``, a format-1 ``checkpoint.pt`` that
    is no torch file, and a checkpoint folder without its manifest, each named in one line."""
    from reskill_rl.training.checkpoints import save_checkpoint

    run = tmp_path / "run"
    save_checkpoint(run, torch.nn.Linear(2, 1), {}, {}, {"env_steps": 0}, {})
    state = next((run / "checkpoint").rglob("state.pt"))
    state.write_bytes(state.read_bytes()[:50])
    with pytest.raises(ValueError, match=f"cannot read the ReSkill checkpoint {run / 'checkpoint'}"):
        read_checkpoint(run)
    (run / "checkpoint" / "manifest.json").unlink()
    with pytest.raises(ValueError, match="Checkpoint path|manifest"):
        read_checkpoint(run)
    old = tmp_path / "old"
    old.mkdir()
    (old / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=str(old / "checkpoint.pt")):
        read_checkpoint(old)


def _logged(out, name):
    from reskill_rl.training.run_logger import read_scalars

    return torch.tensor(read_scalars(out, [name])[name][1].tolist())


def test_reskill_learns_a_nearby_goal(tmp_path):
    """Slippery Push made easy (normal friction, an 8 cm goal, 30-step episodes), 30k env steps:
    both critics learn to predict returns and the deterministic policy's success rises."""
    config = ReSkillConfig.for_task(
        "slippery_push",
        env_steps=30_000,
        seed=0,
        num_envs=8,
        skills_per_batch=160,
        eval_every=5_000,
        eval_episodes=16,
        final_eval_episodes=2,
        env={"horizon": 30, "friction": 1.0, "distance_threshold": 0.08},
    )
    out = tmp_path / "run"
    train_reskill(config, out, progress_bar=False)
    ll_ev, hl_ev = _logged(out, "ll/explained_variance"), _logged(out, "hl/explained_variance")
    assert ll_ev[:2].mean() < 0.2 and ll_ev[-6:].mean() > 0.45, ll_ev
    assert hl_ev[-8:].mean() > hl_ev[:2].mean() + 0.1, hl_ev
    success = torch.tensor([row["success_rate"] for row in read_checkpoint(out)["progress"]["evaluations"]])
    assert success[1:].mean() > success[0] + 0.05, success


def test_train_uses_every_core_unless_told(tmp_path, monkeypatch):
    import argparse

    from reskill_rl.cli.train import config_from_args, fastest_workers

    config = ReSkillConfig.for_task("slippery_push")  # 400 skills per batch over 8 sub-envs
    assert [fastest_workers(config, cores) for cores in (1, 2, 3, 4, 5)] == [1, 2, 2, 2, 5]
    monkeypatch.setattr("os.cpu_count", lambda: 2)
    args = dict(algo="reskill", task="slippery_push", env_steps=None, seed=None, skills=None, no_residual=False)
    assert config_from_args(argparse.Namespace(**args, workers=None, config=None)).workers == 2
    assert config_from_args(argparse.Namespace(**args, workers=1, config=None)).workers == 1
    (tmp_path / "one.yaml").write_text("workers: 1\n")
    assert config_from_args(argparse.Namespace(**args, workers=None, config=[str(tmp_path / "one.yaml")])).workers == 1


def test_the_commands_train_evaluate_and_quickstart(tmp_path, capsys):
    from reskill_rl.cli import main

    run = tmp_path / "quick"
    assert main(["quickstart", "--env-steps", "400", "--workers", "1", "--out", str(run)]) == 0  # one process: CI time
    printed = capsys.readouterr().out
    for name in ("learning_curve.png", "final_policy.gif", "metrics.csv", "summary.json"):
        assert (run / name).is_file(), name
        assert name not in ("learning_curve.png", "final_policy.gif") or str(run / name) in printed
    assert main(["evaluate", str(run), "--episodes", "2", "--video", str(tmp_path / "ep.gif"), "--outcomes"]) == 0
    printed = capsys.readouterr().out
    assert "success" in printed and (tmp_path / "ep.gif").stat().st_size > 0
    assert "how the episodes ended" in printed and "solved" in printed
    assert main(["evaluate", str(tmp_path / "nowhere")]) == 2
    assert "no ReSkill checkpoint" in capsys.readouterr().err
    assert main(["train", "--task", "slippery_push", "--out", str(run)]) == 2  # refuses to overwrite a run
    assert "already holds a ReSkill run" in capsys.readouterr().err


def test_a_partial_residual_section_keeps_the_residual_defaults():
    """An ``ll:`` override of one setting changes that setting only: the residual keeps its own
    initial std (0.2, not the high level's 0.61) and std bound."""
    default = ReSkillConfig.for_task("table_cleanup").ll
    changed = ReSkillConfig.for_task("table_cleanup", ll={"epochs": 2}).ll
    assert changed.epochs == 2
    assert (changed.init_log_std, changed.std_range) == (default.init_log_std, default.std_range) != (-0.5, [0.2, 1.0])


FETCH_TASKS = ("slippery_push", "table_cleanup", "pyramid_stack", "complex_hook")
OVERLAYS = sorted(OVERLAYS_DIR.glob("*.yaml"))
"""ReSkill overlays: the yamls of recipes/overlays/."""


@pytest.mark.parametrize("overlay", OVERLAYS, ids=lambda path: path.stem)
def test_every_shipped_overlay_is_a_valid_setting_of_the_fetch_tasks(overlay):
    """``benchmarks/learning_curves.py`` files runs under overlay names (``block+late_gate``): each
    must load over every task's recipe and change something; its env overrides (e.g.
    ``reward_style``, which only Table Cleanup and Pyramid Stack have) must be accepted, values
    included, by at least one task (``reward_style: staged`` is Pyramid Stack's alone)."""
    takers = []
    for task in FETCH_TASKS:
        plain, config = ReSkillConfig.for_task(task), ReSkillConfig.for_task(task, (overlay,))
        assert config != plain, f"{overlay.name} changes nothing on {task}"
        params = env_class(config.env_id).params
        if set(config.env) <= set(params):
            try:
                resolve(params, config.env, config.env_id)
            except ValueError:
                continue
            takers.append(task)
    assert takers, f"no Fetch task takes the env overrides of {overlay.name}: {sorted(config.env)}"


def test_episode_outcomes_agree_with_evaluate_on_the_same_seeded_episodes(block_skills):
    from reskill_rl.analysis.outcomes import episode_outcomes, outcome_table
    from reskill_rl.training.reskill import evaluate, make_skill_env

    torch.manual_seed(0)
    config = ReSkillConfig.for_task("table_cleanup", num_envs=4)
    agent = Agent(block_skills, config)
    agent.residual.gate.set_env_steps(0)
    env = make_skill_env(config, block_skills, agent.residual, seed=11)
    episodes = 8
    evaluated = evaluate(env, agent.policy, episodes, seed=11)
    ends = episode_outcomes(env, agent.policy, episodes, seed=11)
    outcomes = ends.outcomes
    assert len(outcomes) == episodes and set(outcomes) <= {"solved", "not solved"}
    assert 0 < outcomes.count("solved") < episodes  # the untrained skills solve some of Table Cleanup
    assert outcomes == ["solved" if s else "not solved" for s in ends.success.tolist()]
    assert ends.summary() == pytest.approx(evaluated)  # one pass gives evaluate's numbers too
    assert outcome_table(outcomes).splitlines()[0].startswith("  ")


@pytest.mark.parametrize("episodes, num_envs, expected", [(20, 8, 7), (20, 4, 4), (2, 8, 2), (16, 8, 8), (1, 8, 1)])
def test_evaluation_uses_no_more_sub_envs_than_its_rounds_fill(episodes, num_envs, expected):
    from reskill_rl.training.evaluation import eval_batch_size

    assert eval_batch_size(episodes, num_envs) == expected
    assert -(-episodes // expected) == -(-episodes // min(episodes, num_envs))  # as few rounds as before


def test_the_residual_std_can_start_per_action_dimension(block_skills):
    config = ReSkillConfig.for_task("pyramid_stack", ll={"init_log_std": [-1.6, -1.6, -1.6, -0.5]})
    agent = Agent(block_skills, config)
    np.testing.assert_allclose(agent.residual.head.log_std.detach().numpy(), [-1.6, -1.6, -1.6, -0.5])
    assert config.ll.std_range == [0.05, 1.0]  # the rest of the residual's defaults stay
    with pytest.raises(ValueError, match="one per action dimension"):
        Agent(block_skills, ReSkillConfig.for_task("pyramid_stack", ll={"init_log_std": [-1.6, -0.5]}))


def test_a_std_pushed_past_its_range_stays_on_the_bound_and_can_come_back():
    """The PPO update projects each log-std into its range. Clamped only in the forward pass (zero
    gradient outside the range), a std that starts at the top, as the behaviour prior's 1.0 does,
    and is pushed up by one update never moves again."""
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule
    from torch import nn

    from reskill_rl.agent.networks import GaussianHead, StateMLP, gaussian_actor
    from reskill_rl.modules import StateNormalizer
    from reskill_rl.training.config import PPOConfig
    from reskill_rl.training.ppo import make_loss, make_optimizer, ppo_update

    torch.manual_seed(0)
    head = GaussianHead(StateMLP(StateNormalizer(3), 0, 2, out_init_scale=0.01), init_log_std=0.0, std_range=(0.2, 1.0))
    actor = gaussian_actor(head, [keys.STATE], "action", "action_log_prob")
    critic = TensorDictModule(nn.Linear(3, 1), [keys.STATE], ["state_value"])
    batch = TensorDict(
        {
            keys.STATE: torch.randn(64, 3),
            "action": torch.randn(64, 2),
            "advantage": torch.randn(64, 1),
            "value_target": torch.randn(64, 1),
        },
        batch_size=[64],
    )
    with torch.no_grad():
        batch["action_log_prob"] = actor.get_dist(batch).log_prob(batch["action"])

    def update(entropy_coeff: float) -> torch.Tensor:
        cfg = PPOConfig(epochs=2, minibatches=1, entropy_coeff=entropy_coeff)
        loss, _ = make_loss(actor, critic, cfg, "action", "action_log_prob")
        ppo_update(loss, make_optimizer(actor, critic, cfg), batch.clone(), cfg)
        return head.log_std.detach().clone()

    assert torch.equal(update(entropy_coeff=10.0), torch.zeros(2))  # pushed up: held on the bound, log(1.0)
    assert (update(entropy_coeff=-10.0) < -1e-4).all()  # pushed down: it moves
