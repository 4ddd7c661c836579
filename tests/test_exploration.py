"""The exploration study: its metric, its four strategies, the behaviour prior and ``reskill explore``."""

from __future__ import annotations

import itertools

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch

from reskill_rl.analysis.exploration import explore
from reskill_rl.analysis.exploration_strategies import (
    STRATEGIES,
    InteractionProbe,
    SkillStrategy,
    Strategy,
    StrategyFactory,
)
from reskill_rl.controllers import make_controller
from reskill_rl.data import CollectConfig, collect
from reskill_rl.data.episodes import run_episode
from reskill_rl.envs.layout import BLOCK_LAYOUT
from reskill_rl.envs.scene import BLOCK_HALF
from reskill_rl.modules import SkillCheckpointError, load_behaviour_prior, load_skill_model
from reskill_rl.shipped import SKILLS_DIR, load_shipped_behaviour_prior, resolve_behaviour_prior

ENV = "reskill/FetchBlockSkills-v0"


@pytest.fixture(scope="module")
def factory():
    return StrategyFactory.for_env(ENV, STRATEGIES)


@pytest.fixture
def env():
    env = gym.make(ENV, disable_env_checker=True)
    yield env
    env.close()


class Replay(Strategy):
    """Executes recorded actions in order."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions, self.t = actions, 0

    def act(self, state):
        self.t += 1
        return self.actions[self.t - 1]


class BlockOutOfReach(gym.Wrapper):
    """Moves the block onto the floor 2 m beyond the table's far edge after every reset."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        sim = self.env.unwrapped
        sim.set_free_joint("object0:joint", [3.5, 0.75, BLOCK_HALF])
        mujoco.mj_forward(sim.model, sim.data)
        return sim._get_obs(), info


def test_the_four_strategies_differ_and_skills_interact_more_than_gaussian_noise(factory, env):
    probe = InteractionProbe()
    shares = {
        name: explore(env, factory(name, seed=k), probe, itertools.count(0), max_steps=400).share()
        for k, name in enumerate(STRATEGIES)
    }
    assert len(set(shares.values())) == 4, shares
    assert shares["gaussian"] < 0.1 < shares["skill_prior"], shares
    assert shares["gaussian"] < min(shares["skill_space"], shares["behaviour_prior"]), shares


def test_the_skill_prior_strategy_executes_what_the_skill_env_executes(factory, env):
    from reskill_rl.agent.skill_env import SkillEnv

    skill_env = SkillEnv(ENV, factory.skill_model, num_envs=1, seed=11)
    g = torch.randn(1, factory.skill_model.z_dim, generator=torch.Generator().manual_seed(5))
    out = skill_env.step(skill_env.reset().set("g", g))
    expected = out.get(("next", "inner", "action"))[0].numpy()
    skill_env.close()
    run = explore(
        env, SkillStrategy(factory.skill_model, "prior", torch.Generator().manual_seed(5)), InteractionProbe(), [11], 10
    )
    # SkillEnv's decoder runs as its numpy kernel (SkillDecoder.numpy_kernel), the strategy's as the torch
    # module: equal to float32 rounding, which 8 contact-rich inner steps amplify to about 1e-6.
    np.testing.assert_allclose(run.actions, expected, atol=1e-5)


def test_the_metric_is_one_on_a_scripted_pushs_contact_steps(env):
    episode = run_episode(env, make_controller("push"), reset_seed=0, noise=None, stop_on_success=False)
    run = explore(env, Replay(episode.actions), InteractionProbe(), [episode.reset_seed])
    assert run.steps == len(episode)
    # the replay repeats the episode, and every step where a finger touches the block counts
    np.testing.assert_allclose(run.grip_paths[0][:-1], episode.states[:, BLOCK_LAYOUT.slice("grip_pos")], atol=1e-5)
    env.reset(seed=episode.reset_seed)
    block = env.unwrapped.geom_ids("object0")
    fingers = []
    for action in episode.actions:
        env.step(action.astype(np.float64))
        fingers.append(env.unwrapped.touches_fingers(block))
    fingers = np.array(fingers)
    assert fingers.sum() >= 5 and episode.success
    assert run.interacting("contact")[fingers].all() and run.interacting("any")[fingers].all()
    # "moved" is the recorded block's displacement over 1 mm (float32 states: 1 um of slack)
    block_pos = episode.states[:, BLOCK_LAYOUT.slice("object_pos")]
    shift = np.linalg.norm(np.diff(block_pos, axis=0), axis=-1)
    assert (shift > 1e-3).any()
    assert run.moved[:-1][shift > 1.001e-3].all() and not run.moved[:-1][shift < 0.999e-3].any()


def test_the_metric_is_zero_with_the_block_out_of_reach(factory, env):
    far = BlockOutOfReach(env)
    for k, name in enumerate(("skill_prior", "gaussian")):
        run = explore(far, factory(name, seed=k), InteractionProbe(), [0, 1])
        assert run.steps == 100 and run.share("any") == 0.0
        assert np.abs(run.object_starts - [3.5, 0.75, BLOCK_HALF]).max() < 1e-3


def test_objects_settling_after_a_reset_do_not_count_as_moved(factory):
    env = gym.make("reskill/ComplexHook-v0", disable_env_checker=True)  # objects dropped onto bumps
    run = explore(env, factory("gaussian", seed=0), InteractionProbe(), [0, 1, 2])
    env.close()
    assert run.steps == 300 and run.share("any") == 0.0


def test_bad_metric_input_is_named(env):
    with pytest.raises(ValueError, match="no body"):
        explore(env, Replay(np.zeros((5, 4))), InteractionProbe(("object7",)), [0])
    with pytest.raises(ValueError, match="unknown strategies"):
        StrategyFactory.for_env(ENV, ["epsilon_greedy"])
    with pytest.raises(ValueError, match="no behaviour prior is shipped"):
        resolve_behaviour_prior(None, "reskill/ComplexHook-v0")


def test_the_behaviour_prior_trains_ships_and_is_not_a_skill_model(tmp_path, capsys):
    from reskill_rl.cli import main

    collect(CollectConfig(ENV, ("push", "pick_place"), episodes=12, shard_size=12), tmp_path / "data", progress=False)
    config = tmp_path / "tiny.yaml"
    config.write_text(
        "steps: 300\nbatch_size: 64\nval_every: 100\nval_windows: 256\nlog_every: 50\ncheckpoint_every: 300\n"
    )
    out = tmp_path / "run"
    args = [
        "train-skills",
        "--data",
        str(tmp_path / "data"),
        "--out",
        str(out),
        "--config",
        str(config),
        "--kind",
        "behaviour-prior",
    ]
    assert main(args) == 0
    assert "nats per action" in capsys.readouterr().out
    rows = [line.split(",") for line in (out / "metrics.csv").read_text().splitlines()[1:]]
    nll = [float(row[-1]) for row in rows]
    assert [row[0] for row in rows] == ["100", "200", "300"] and nll[-1] < nll[0] - 1.0, nll
    prior, extra = load_behaviour_prior(out / "behaviour_prior.pt")
    assert prior.state_dim == 22 and extra["val"]["prior_nll"] == pytest.approx(nll[-1])
    with pytest.raises(SkillCheckpointError):
        load_skill_model(out / "behaviour_prior.pt")
    with pytest.raises(SkillCheckpointError, match="not a behaviour-prior"):
        load_behaviour_prior(SKILLS_DIR / "block.pt")
    assert resolve_behaviour_prior(None, ENV) == SKILLS_DIR / "behaviour_block.pt"
    shipped, extra = load_shipped_behaviour_prior("behaviour_block")
    assert shipped.state_dim == 22 and extra["val"]["prior_nll"] < -10


def test_the_explore_command_writes_its_table_and_figure(tmp_path, capsys):
    from reskill_rl.cli import main

    out = tmp_path / "explore"
    args = [
        "explore",
        "--steps",
        "60",
        "--out",
        str(out),
        "--figure-starts",
        "1",
        "--figure-rollouts",
        "2",
        "--seed",
        "4",
    ]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "| skill_prior |" in printed and "| gaussian |" in printed
    assert (
        (out / "exploration.csv")
        .read_text()
        .splitlines()[0]
        .startswith("strategy,interaction_pct,stderr_pct,contact_pct,moved_pct")
    )
    assert "45.4" in (out / "exploration.md").read_text()
    assert (out / "exploration.png").stat().st_size > 10_000
    assert main(["explore", "--steps", "10", "--strategies", "greedy", "--out", str(out)]) == 2
    assert "unknown strategies" in capsys.readouterr().err


def test_the_cli_spells_the_study_defaults_as_the_module_does():
    # the parser names them without importing the study (matplotlib, torch) on every command
    from reskill_rl.analysis.exploration_strategies import INTERACTIONS, MOVE_THRESHOLD, STRATEGIES
    from reskill_rl.cli import build_parser

    args = build_parser().parse_args(["explore", "--out", "x"])
    assert tuple(args.strategies.split(",")) == STRATEGIES and args.move_threshold == MOVE_THRESHOLD
    explore = next(
        a for a in build_parser()._subparsers._group_actions[0].choices["explore"]._actions if a.dest == "interaction"
    )
    assert tuple(explore.choices) == INTERACTIONS
