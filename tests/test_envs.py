"""The task environments: specs, sizes, horizons, rewards, physics changes, seeding, rendering."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

import reskill_rl  # noqa: F401  (registers the ids)
from reskill_rl import keys
from reskill_rl.envs import BLOCK_LAYOUT, HOOK_LAYOUT, TASKS, make_env
from reskill_rl.envs.scene import TABLE_TOP_Z

EXPECTED = {  # id -> (observation size, state size, horizon) of the Fetch tasks: the documented values
    "reskill/FetchBlockSkills-v0": (19, 22, 50),
    "reskill/FetchHookSkills-v0": (40, 43, 100),
    "reskill/SlipperyPush-v0": (19, 22, 100),
    "reskill/TableCleanup-v0": (19, 22, 50),
    "reskill/PyramidStack-v0": (19, 22, 50),
    "reskill/ComplexHook-v0": (40, 43, 100),
}
ALL_IDS = list(EXPECTED)  # Franka Kitchen has its own tests (tests/test_kitchen.py)


def geom(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def body_geoms(model, name):
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    return np.flatnonzero(model.geom_bodyid == body)


def test_every_task_is_registered_under_the_reskill_namespace():
    assert set(EXPECTED) | {"reskill/FrankaKitchen-v0"} == set(TASKS)
    for env_id in TASKS:
        assert gym.spec(env_id).namespace == "reskill"


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_torchrl_env_specs_sizes_and_horizon(env_id):
    obs_dim, state_dim, horizon = EXPECTED[env_id]
    env = make_env(env_id, seed=0)
    check_env_specs(env, seed=0)
    assert env.observation_spec[keys.STATE].shape == (state_dim,)
    assert env.observation_spec[keys.OBSERVATION].shape == (obs_dim,)
    rollout = env.rollout(horizon + 3, break_when_any_done=False)
    for key in (keys.STATE, keys.OBSERVATION, keys.DESIRED_GOAL, keys.ACHIEVED_GOAL):
        assert rollout[key].dtype == torch.float32
    truncated = rollout["next", "truncated"].squeeze(-1)
    assert truncated.nonzero().squeeze(-1).tolist() == [horizon - 1]
    assert not rollout["next", "terminated"].any()
    assert rollout["next", keys.STEP_COUNT][horizon - 1].item() == horizon
    assert rollout["next", keys.SUCCESS].dtype == torch.bool
    # the reward is the success flag, step by step
    assert torch.equal(rollout["next", "reward"] == 1, rollout["next", keys.SUCCESS])
    torch.testing.assert_close(
        rollout["next", keys.EPISODE_REWARD][horizon - 1], rollout["next", "reward"][:horizon].sum(0)
    )


def test_make_env_gives_what_torchrls_cast_and_concat_transforms_give():
    """``make_env`` casts and concatenates in a gymnasium wrapper (Float32State); TorchRL's
    ``DoubleToFloat`` and ``CatTensors`` over ``GymEnv``, as it was built before, are the reference:
    the same specs, and the same values for a seeded rollout of seeded random actions."""
    from tensordict.nn import TensorDictModule
    from torchrl.envs import (
        CatTensors,
        Compose,
        DoubleToFloat,
        GymEnv,
        InitTracker,
        RewardSum,
        StepCounter,
        TransformedEnv,
    )

    ours = make_env("reskill/SlipperyPush-v0", seed=3, horizon=20)
    base = GymEnv("reskill/SlipperyPush-v0", max_episode_steps=20)
    base.set_info_dict_reader(ours.base_env.info_dict_reader[0])
    reference = TransformedEnv(
        base,
        Compose(
            DoubleToFloat(),
            CatTensors(in_keys=[keys.OBSERVATION, keys.DESIRED_GOAL], out_key=keys.STATE, del_keys=False, sort=False),
            StepCounter(),
            RewardSum(),
            InitTracker(),
        ),
    )
    reference.set_seed(3)
    assert ours.observation_spec == reference.observation_spec.to(None)
    assert ours.full_done_spec == reference.full_done_spec.to(None)
    rollouts = []
    for env in (ours, reference):
        actions = torch.Generator().manual_seed(0)
        policy = TensorDictModule(
            lambda s, actions=actions: torch.rand(4, generator=actions) * 2 - 1,
            in_keys=[keys.STATE],
            out_keys=["action"],
        )
        rollouts.append(env.rollout(45, policy, break_when_any_done=False))
    assert set(rollouts[0].keys(True, True)) == set(rollouts[1].keys(True, True))
    for key in rollouts[0].keys(True, True):
        assert rollouts[0][key].dtype == rollouts[1][key].dtype and torch.equal(rollouts[0][key], rollouts[1][key]), key


def _replay(env, actions, start=None):
    """``env.rollout`` of the given actions (``[T, *env.batch_size, 4]``), one per step, from
    ``start`` (default: a reset)."""
    from tensordict.nn import TensorDictModule

    steps = iter(actions)
    policy = TensorDictModule(lambda state: next(steps), in_keys=[keys.STATE], out_keys=["action"])
    start = env.reset() if start is None else start
    return env.rollout(len(actions), policy, break_when_any_done=False, auto_reset=False, tensordict=start)


def test_batched_make_env_steps_each_sub_env_as_a_single_env_would():
    """``make_env(num_envs=N)`` (one TorchRL env over a gymnasium vector env): the specs of N
    single envs stacked, and sub-env ``i`` seeded ``seed + i`` gives, key by key and bit by bit,
    the trajectory of a single env seeded so, through the time-limit resets (all sub-envs at once)
    and a reset of one sub-env alone (TorchRL's partial ``_reset``)."""
    from torchrl.envs.utils import step_mdp

    n, horizon = 3, 20
    batched = make_env("reskill/SlipperyPush-v0", seed=5, num_envs=n, horizon=horizon)
    singles = [make_env("reskill/SlipperyPush-v0", seed=5 + i, horizon=horizon) for i in range(n)]
    assert batched.batch_size == (n,)
    assert batched.observation_spec == singles[0].observation_spec.expand(n)
    assert batched.full_done_spec == singles[0].full_done_spec.expand(n)
    check_env_specs(batched, seed=5)
    batched.set_seed(5)
    actions = torch.rand(25, n, 4, generator=torch.Generator().manual_seed(0)) * 2.4 - 1.2  # some beyond the clip
    more = torch.rand(10, n, 4, generator=torch.Generator().manual_seed(1)) * 2 - 1
    first = _replay(batched, actions)
    assert first["next", "truncated"][:, horizon - 1].all()  # every sub-env reset at its time limit
    reset_one = torch.tensor([False, True, False]).unsqueeze(-1)  # sub-env 1 alone starts a new episode
    after = batched.reset(step_mdp(first[:, -1]).set("_reset", reset_one))
    assert after[keys.STEP_COUNT].flatten().tolist() == [5, 0, 5]
    ours = torch.cat([first, _replay(batched, more, after)], dim=1)
    for i, single in enumerate(singles):
        theirs = _replay(single, actions[:, i])
        start = single.reset() if i == 1 else step_mdp(theirs[-1])
        theirs = torch.cat([theirs, _replay(single, more[:, i], start)])
        assert set(ours.keys(True, True)) == set(theirs.keys(True, True))
        for key in theirs.keys(True, True):
            assert ours[i][key].dtype == theirs[key].dtype and torch.equal(ours[i][key], theirs[key]), (i, key)
    # the flags are read per sub-env: sub-env 1's block put on its goal succeeds, the others do not
    start = batched.reset()
    _place_at_goal("reskill/SlipperyPush-v0", batched.base_env._env.envs[1])
    step = batched.step(start.set("action", torch.zeros(n, 4)))
    assert step["next", keys.SUCCESS].flatten().tolist() == [False, True, False]
    assert step["next", "reward"].flatten().tolist() == [0.0, 1.0, 0.0]


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_state_is_observation_then_goal(env_id):
    env = make_env(env_id, seed=3)
    td = env.reset()
    layout = HOOK_LAYOUT if EXPECTED[env_id][0] == 40 else BLOCK_LAYOUT
    torch.testing.assert_close(td[keys.STATE][layout.slice("goal")], td[keys.DESIRED_GOAL])
    torch.testing.assert_close(td[keys.STATE][layout.slice("object_pos")], td[keys.ACHIEVED_GOAL])
    grip = td[keys.STATE][layout.slice("grip_pos")]
    rel = td[keys.STATE][layout.slice("object_rel_pos")]
    torch.testing.assert_close(grip + rel, td[keys.ACHIEVED_GOAL])


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_no_reward_and_no_success_after_reset(env_id):
    env = gym.make(env_id)
    for seed in range(3):
        env.reset(seed=seed)
        _, reward, _, _, info = env.step(np.zeros(4))
        assert reward == 0.0 and info["is_success"] is False


def _place_at_goal(env_id, env):
    """Put the task's object where its success test holds, by setting the simulator state."""
    u = env.unwrapped
    if env_id == "reskill/PyramidStack-v0":
        blue = u.site_pos(u._blue_site)
        u.set_free_joint("object0:joint", [blue[0], blue[1], blue[2] + u.BLUE_HALF + 0.025])
    elif env_id == "reskill/TableCleanup-v0":
        u.set_free_joint("object0:joint", u.goal)
    else:
        u.set_free_joint("object0:joint", [u.goal[0], u.goal[1], u.goal[2]])
    mujoco.mj_forward(u.model, u.data)


def _place_near_goal(env_id, env):
    """Put the object 8 cm beside where success would hold: never a success."""
    u = env.unwrapped
    if env_id == "reskill/PyramidStack-v0":
        blue = u.site_pos(u._blue_site)
        u.set_free_joint("object0:joint", [blue[0] + 0.08, blue[1], TABLE_TOP_Z + 0.025])
    elif env_id == "reskill/TableCleanup-v0":
        u.set_free_joint("object0:joint", [u.goal[0], u.goal[1] - 0.24, TABLE_TOP_Z + 0.025])
    else:
        u.set_free_joint("object0:joint", [u.goal[0] + 0.08, u.goal[1], u.goal[2]])
    mujoco.mj_forward(u.model, u.data)


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_reward_one_and_success_when_the_object_is_at_its_goal(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    _place_near_goal(env_id, env)
    _, reward, _, _, info = env.step(np.zeros(4))
    assert reward == 0.0 and not info["is_success"]
    _place_at_goal(env_id, env)
    for _ in range(3):  # and it stays a success while the object rests there
        _, reward, _, _, info = env.step(np.zeros(4))
        assert reward == 1.0 and info["is_success"] is True


def test_slippery_push_lowers_the_table_friction_only():
    collect = gym.make("reskill/FetchBlockSkills-v0").unwrapped
    slippery = gym.make("reskill/SlipperyPush-v0").unwrapped
    table = body_geoms(slippery.model, "table0")[0]
    assert slippery.model.geom_friction[table][0] == pytest.approx(0.25)
    assert slippery.model.geom_priority[table] > slippery.model.geom_priority[geom(slippery.model, "object0")]
    assert collect.model.geom_friction[body_geoms(collect.model, "table0")[0]][0] == pytest.approx(1.0)
    assert slippery.model.geom_friction[geom(slippery.model, "object0")][0] == pytest.approx(1.0)
    custom = gym.make("reskill/SlipperyPush-v0", friction=0.1).unwrapped
    assert custom.model.geom_friction[body_geoms(custom.model, "table0")][0][0] == pytest.approx(0.1)


def _slide_distance(**overrides):
    env = gym.make("reskill/SlipperyPush-v0", **overrides)
    env.reset(seed=0)
    u = env.unwrapped
    joint = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_JOINT, "object0:joint")
    start = u.site_pos(u._object_site)
    u.data.qvel[u.model.jnt_dofadr[joint]] = 0.5  # a 0.5 m/s shove along x
    for _ in range(10):
        env.step(np.zeros(4))
    return u.site_pos(u._object_site)[0] - start[0]


def test_a_shoved_block_slides_further_on_the_slippery_table():
    assert _slide_distance(friction=0.25) > 1.5 * _slide_distance(friction=1.0)


def test_slippery_push_holds_the_gripper_closed():
    env = gym.make("reskill/SlipperyPush-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.array([0.0, 0.0, 0.0, 1.0]))
    np.testing.assert_allclose(obs["observation"][BLOCK_LAYOUT.slice("fingers")], 0.0, atol=1e-6)


def test_table_cleanup_has_a_static_tray_that_catches_a_dropped_block():
    env = gym.make("reskill/TableCleanup-v0")
    env.reset(seed=0)
    u = env.unwrapped
    assert len(body_geoms(u.model, "tray")) == 5
    tray = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_BODY, "tray")
    assert u.model.body_jntnum[tray] == 0  # rigid: welded to the world
    assert len(body_geoms(gym.make("reskill/FetchBlockSkills-v0").unwrapped.model, "tray")) == 0
    assert u.tray.rim_z - TABLE_TOP_Z > 0.03 + 0.025  # higher than the 3 cm lift of the controllers
    u.set_free_joint("object0:joint", [u.goal[0] + 0.03, u.goal[1] - 0.02, 0.55])
    mujoco.mj_forward(u.model, u.data)
    for _ in range(15):
        _, reward, _, _, info = env.step(np.zeros(4))
    assert reward == 1.0 and info["is_success"]


@pytest.mark.parametrize("env_id", ["reskill/TableCleanup-v0", "reskill/PyramidStack-v0"])
def test_the_reference_reward_rewards_the_placed_block_held_or_not_and_success_stays_the_same(env_id):
    from reskill_rl.envs.tasks import lift_away_bonus

    env = gym.make(env_id, reward_style="reference")
    env.reset(seed=1)
    u = env.unwrapped
    _place_near_goal(env_id, env)
    _, reward, _, _, info = env.step(np.zeros(4))
    assert reward == 0.0 and not info["is_success"]
    _place_at_goal(env_id, env)
    for _ in range(3):
        _, reward, _, _, info = env.step(np.zeros(4))
    assert info["is_success"]
    if env_id == "reskill/TableCleanup-v0":  # resting in the tray: the lift-away bonus of the gripper's height
        assert reward == pytest.approx(lift_away_bonus(u.site_pos(u._grip_site)[2])) and reward > 0
        assert lift_away_bonus(0.5) == 1.0 and lift_away_bonus(0.4) == pytest.approx(np.exp(-1.0))
        u.set_free_joint(
            "object0:joint", [u.goal[0] + 0.11, u.goal[1], u.goal[2]]
        )  # in the tray, off the rewarded square
        mujoco.mj_forward(u.model, u.data)
        assert u._reference_reward() == 0.0
    else:  # on the blue block, touching it, centred
        assert reward == 1.0
        blue = u.site_pos(u._blue_site)  # at the resting height but 6 cm off centre, held in the air: 0.75
        u.set_free_joint("object0:joint", [blue[0] + 0.06, blue[1], blue[2] + u.BLUE_HALF + 0.025])
        mujoco.mj_forward(u.model, u.data)
        assert u._reference_reward() == 0.75
    with pytest.raises(ValueError, match="'sparse', 'reference'"):
        gym.make(env_id, reward_style="dense")


def test_the_potential_reward_is_sparse_plus_the_discounted_change_of_the_first_stage():
    """phi = 0.5 on the blue block at resting height (the staged reward's first stage), else 0;
    each step pays success + gamma * phi(s') - phi(s), so an episode's shaping telescopes."""
    gamma = 0.9
    env = gym.make("reskill/PyramidStack-v0", reward_style="potential", potential_gamma=gamma)
    env.reset(seed=1)
    u = env.unwrapped
    assert u._potential == 0.0  # the red block starts on the table
    _place_near_goal("reskill/PyramidStack-v0", env)
    assert env.step(np.zeros(4))[1] == 0.0
    _place_at_goal("reskill/PyramidStack-v0", env)  # arriving: gamma * 0.5 - 0, plus 1 once it rests released
    rewards, successes = [], []
    for _ in range(3):
        _, reward, _, _, info = env.step(np.zeros(4))
        rewards.append(reward)
        successes.append(info["is_success"])
    assert successes[-1] and u._potential == 0.5
    assert rewards[0] == pytest.approx(successes[0] + gamma * 0.5)
    assert rewards[-1] == pytest.approx(1.0 + gamma * 0.5 - 0.5)  # staying costs (1 - gamma) * 0.5 a step
    _place_near_goal("reskill/PyramidStack-v0", env)  # knocked off: the potential is lost, once
    assert env.step(np.zeros(4))[1] == pytest.approx(-0.5)
    env.reset(seed=1)
    assert u._potential == 0.0


def test_the_staged_reward_pays_less_for_the_held_block_on_blue_than_for_the_released_stack():
    env = gym.make("reskill/PyramidStack-v0", reward_style="staged")
    env.reset(seed=1)
    u = env.unwrapped
    _place_near_goal("reskill/PyramidStack-v0", env)
    assert env.step(np.zeros(4))[1] == 0.0
    _place_at_goal("reskill/PyramidStack-v0", env)
    for _ in range(3):
        _, reward, _, _, info = env.step(np.zeros(4))
    assert info["is_success"] and reward == 1.0
    blue = u.site_pos(u._blue_site)  # at the resting height, 6 cm off centre: the first stage only
    u.set_free_joint("object0:joint", [blue[0] + 0.06, blue[1], blue[2] + u.BLUE_HALF + 0.025])
    mujoco.mj_forward(u.model, u.data)
    assert not u._success() and u._shaped_reward(False) == u.STAGE_REWARD == 0.5
    with pytest.raises(ValueError, match="'staged'"):
        gym.make("reskill/TableCleanup-v0", reward_style="staged")


def test_table_cleanup_blocks_start_outside_the_tray():
    env = gym.make("reskill/TableCleanup-v0")
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        assert not env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], None)
        assert obs["achieved_goal"][1] < env.unwrapped.tray.centre[1] - env.unwrapped.tray.outer_half


def test_pyramid_stack_has_a_large_heavy_blue_block_in_the_goal_slot():
    env = gym.make("reskill/PyramidStack-v0")
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    red, blue = geom(u.model, "object0"), geom(u.model, "object1")
    np.testing.assert_allclose(u.model.geom_size[red], 0.025)
    np.testing.assert_allclose(u.model.geom_size[blue], 0.035)
    assert u.model.body_mass[u.model.geom_bodyid[blue]] == pytest.approx(10.0)
    assert u.model.body_mass[u.model.geom_bodyid[red]] == pytest.approx(2.0)
    np.testing.assert_allclose(obs["desired_goal"], u.site_pos(u._blue_site))
    # the goal slot follows the blue block when it moves
    u.set_free_joint("object1:joint", [1.30, 0.60, TABLE_TOP_Z + 0.035])
    obs, *_ = env.step(np.zeros(4))
    np.testing.assert_allclose(obs["desired_goal"][:2], [1.30, 0.60], atol=2e-3)


def test_pyramid_stack_needs_the_red_block_released():
    env = gym.make("reskill/PyramidStack-v0")
    env.reset(seed=0)
    u = env.unwrapped
    grip = u.site_pos(u._grip_site)
    # a stack held up at the gripper: the red block rests on the blue one, between the fingers
    u.set_free_joint("object1:joint", [grip[0], grip[1], grip[2] - u.BLUE_HALF - 0.025])
    u.set_free_joint("object0:joint", grip)
    for opening, success in ((0.0, False), (0.05, True)):
        u.data.qpos[u._finger_qpos] = opening
        mujoco.mj_forward(u.model, u.data)
        assert u.touches_fingers(u._red_geoms) is not success
        assert u._success() is success
        assert u.outcome() == ("stacked" if success else "on the blue block, held")


def test_pyramid_stack_names_how_an_episode_ended():
    env = gym.make("reskill/PyramidStack-v0")
    env.reset(seed=0)
    u = env.unwrapped
    blue = u.site_pos(u._blue_site)
    top = blue[2] + u.BLUE_HALF + 0.025
    away = blue[:2] + [0.15, 0.0]
    for red, opening, words in (
        ([blue[0] + 0.032, blue[1], top], 0.05, "on the blue block, off centre"),  # still on the 7 cm top face
        ([away[0], away[1], TABLE_TOP_Z + 0.025], 0.05, "on the table"),
        ([away[0], away[1], TABLE_TOP_Z + 0.125], 0.05, "elsewhere"),  # falling
    ):
        u.set_free_joint("object0:joint", red)
        u.data.qpos[u._finger_qpos] = opening
        mujoco.mj_forward(u.model, u.data)
        assert u.outcome() == words
    grip = u.site_pos(u._grip_site)
    u.set_free_joint("object0:joint", grip)  # between the closed fingers, above the table
    u.data.qpos[u._finger_qpos] = 0.0
    mujoco.mj_forward(u.model, u.data)
    assert u.outcome() == "held in the air"


def test_tasks_without_named_failures_say_solved_or_not():
    env = gym.make("reskill/SlipperyPush-v0")
    env.reset(seed=0)
    u = env.unwrapped
    assert u.outcome() == "not solved"
    u.set_free_joint("object0:joint", u.goal)
    mujoco.mj_forward(u.model, u.data)
    assert u.outcome() == "solved"


def test_hook_envs_have_a_hook_and_an_object_out_of_reach():
    env = gym.make("reskill/FetchHookSkills-v0")
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    assert len(body_geoms(u.model, "hook")) == 2
    assert obs["observation"][HOOK_LAYOUT.slice("object_pos")][0] >= 1.75
    np.testing.assert_allclose(obs["observation"][HOOK_LAYOUT.slice("hook_pos")], [1.35, 0.35, 0.415], atol=2e-3)


def test_complex_hook_draws_unseen_objects_and_bumps():
    env = gym.make("reskill/ComplexHook-v0")
    env.reset(seed=0)
    u = env.unwrapped
    bumps = [
        i
        for i in range(u.model.ngeom)
        if (mujoco.mj_id2name(u.model, mujoco.mjtObj.mjOBJ_GEOM, i) or "").startswith("bump")
    ]
    assert 8 <= len(bumps) <= 9
    assert np.all(u.model.geom_size[bumps][:, 2] * 2 <= 0.005 + 1e-9)
    table = mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_BODY, "table0")
    assert all(u.model.geom_bodyid[b] == table for b in bumps)  # rigid, part of the table
    kinds = set()
    for seed in range(30):
        env.reset(seed=seed)
        kinds.add(u.scene.object.kind)
        mass = u.model.body_mass[mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_BODY, "object0")]
        assert 0.5 <= mass <= 3.0
    assert len(kinds) >= 3


def test_complex_hook_scenes_differ_across_seeds_and_repeat_for_a_seed():
    def scenes(seed):
        env = gym.make("reskill/ComplexHook-v0")
        out = [env.reset(seed=seed) and env.unwrapped.scene]
        out += [env.reset() and env.unwrapped.scene for _ in range(2)]
        return out

    assert scenes(5) == scenes(5)
    assert scenes(5) != scenes(6)
    assert len({scene.object for scene in scenes(5)} | {scene.object for scene in scenes(6)}) > 1


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_seeded_resets_repeat_exactly(env_id):
    actions = np.random.default_rng(0).uniform(-1, 1, size=(15, 4))

    def run(seed):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        states = [np.concatenate([obs["observation"], obs["desired_goal"]])]
        for action in actions:
            obs, *_ = env.step(action)
            states.append(np.concatenate([obs["observation"], obs["desired_goal"]]))
        return np.stack(states)

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.allclose(run(7)[0], run(8)[0])


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_rendered_frame_is_not_constant(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=96, height=96)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (96, 96, 3) and frame.dtype == np.uint8
    assert frame.std() > 10


@pytest.mark.parametrize("env_id", ["reskill/SlipperyPush-v0", "reskill/TableCleanup-v0"])
def test_frames_show_the_block_and_goal_from_close_by(env_id):
    # the red block and the red goal marker: gymnasium-robotics' default camera (2.5 m away,
    # the whole robot in view) showed the Slippery Push pair as 37 red pixels at 320 px
    env = gym.make(env_id, render_mode="rgb_array", width=320, height=320)
    env.reset(seed=0)
    frame = env.render().astype(int)
    env.close()
    red = (frame[..., 0] > 120) & (frame[..., 1] < 60) & (frame[..., 2] < 60)
    assert red.sum() > 150


def test_make_env_from_pixels():
    env = make_env("reskill/SlipperyPush-v0", seed=0, from_pixels=True)
    td = env.rollout(2)
    assert td[keys.PIXELS].shape == (2, 480, 480, 3)
    assert td[keys.PIXELS].float().std() > 10


@pytest.mark.parametrize(
    "env_id, override, words",
    [
        ("reskill/SlipperyPush-v0", {"friction": 0.0}, ["friction", "(0.0, 1.0]"]),
        ("reskill/SlipperyPush-v0", {"friction": 3}, ["friction", "(0.0, 1.0]"]),
        ("reskill/SlipperyPush-v0", {"horizon": 0}, ["horizon", "[1, 100000]"]),
        ("reskill/TableCleanup-v0", {"horizon": 2.5}, ["horizon", "integer"]),
        ("reskill/ComplexHook-v0", {"object_set_size": 0}, ["object_set_size", "[1, 10000]"]),
        ("reskill/PyramidStack-v0", {"n_substeps": "50"}, ["n_substeps", "integer"]),
    ],
)
def test_bad_override_values_name_the_parameter_and_range(env_id, override, words):
    with pytest.raises(ValueError) as error:
        make_env(env_id, **override)
    for word in words:
        assert word in str(error.value)


def test_unknown_overrides_and_ids_are_refused():
    with pytest.raises(TypeError, match="friction"):
        make_env("reskill/TableCleanup-v0", friction=0.5)
    with pytest.raises(ValueError, match="known ids"):
        make_env("reskill/NoSuchTask-v0")


def test_overrides_reach_the_env():
    env = make_env("reskill/PyramidStack-v0", horizon=20, n_substeps=50)
    rollout = env.rollout(25, break_when_any_done=False)
    assert rollout["next", "truncated"].squeeze(-1).nonzero().squeeze(-1).tolist() == [19]
    assert env.base_env._env.unwrapped.dt == pytest.approx(0.1)


def test_envs_command_lists_every_task(capsys):
    from reskill_rl.cli import main

    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    for env_id, (obs_dim, state_dim, horizon) in EXPECTED.items():
        line = next(line for line in out.splitlines() if line.startswith(env_id))
        assert line.split()[1:4] == [str(state_dim), f"{obs_dim}+3", str(horizon)]
    kitchen = next(line for line in out.splitlines() if line.startswith("reskill/FrankaKitchen-v0"))
    assert kitchen.split()[1:4] == ["59", "59+0", "280"]


def test_importing_the_package_prints_no_third_party_notice():
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-c", "import reskill_rl.envs.tasks"], capture_output=True, text=True, check=True
    )
    assert "Adroit" not in result.stderr and result.stdout == ""
