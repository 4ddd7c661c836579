"""HAC (reskill train --algo hac): its hindsight transitions, subgoal testing and clipped targets.

The recipe's end-to-end run and resume are tests/test_baselines.py's (``hac`` in ``TINY_ALGO``).
"""

import json

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import Bounded, Composite, LazyTensorStorage, TensorDictReplayBuffer, Unbounded
from torchrl.envs import EnvBase, InitTracker, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl import keys
from reskill_rl.agent.hac import HACPolicy, SubgoalBox, TaskGoalTest, with_goal, within
from reskill_rl.agent.hindsight import complete_episodes, hac_transitions
from reskill_rl.modules import StateNormalizer
from reskill_rl.recipes import hac
from reskill_rl.training.hac import Level

H = 3
BOX = SubgoalBox([0.0], [10.0])  # a 1-d goal space: action = goal / 10


def near(achieved, goal):
    return within(achieved, goal, 0.5)


def fake_episode():
    """Five steps of a 1-d world, state ``(position, goal)``, the task goal 9 (never reached).
    Segment A (steps 0-2): subgoal 5, tested, missed (the object reaches 1, 2, 3). Segment B
    (steps 3-4): subgoal 7, not tested, reached at its last step (6, 7)."""
    t = torch.arange(5.0).unsqueeze(-1)
    subgoal = torch.tensor([[5.0], [5.0], [5.0], [7.0], [7.0]])
    flags = lambda *on: torch.tensor([[i in on] for i in range(5)])  # noqa: E731
    return TensorDict(
        {
            keys.STATE: torch.cat([t, torch.full_like(t, 9.0)], -1),
            "action": 0.1 * t,
            keys.SUBGOAL: subgoal,
            keys.SUBGOAL_ACTION: subgoal / 10,
            keys.NEW_SUBGOAL: flags(0, 3),
            keys.SUBGOAL_TEST: flags(0, 1, 2),
            "next": {
                keys.STATE: torch.cat([t + 1, torch.full_like(t, 9.0)], -1),
                keys.ACHIEVED_GOAL: torch.tensor([[1.0], [2.0], [3.0], [6.0], [7.0]]),
                "done": flags(4),
            },
        },
        batch_size=[5],
    )


def expect(part, state, action, next_state, reward):
    """``part`` holds exactly these rows; terminal (done, terminated) exactly where the reward is 0 or -H."""
    torch.testing.assert_close(part[keys.STATE], torch.tensor(state, dtype=torch.float32))
    torch.testing.assert_close(part["action"], torch.tensor(action).unsqueeze(-1))
    torch.testing.assert_close(part["next", keys.STATE], torch.tensor(next_state, dtype=torch.float32))
    torch.testing.assert_close(part["next", "reward"], torch.tensor(reward).unsqueeze(-1))
    terminal = torch.tensor([r in (0.0, -H) for r in reward]).unsqueeze(-1)
    assert torch.equal(part["next", "done"], terminal) and torch.equal(part["next", "terminated"], terminal)


def test_hac_transitions_relabel_actions_goals_rewards_and_penalise_missed_tests():
    parts = hac_transitions(fake_episode(), BOX, H, goals=1, reached_low=near, reached_high=near)
    # low level: toward its subgoal, 0 and terminal where reached (step 4)
    expect(
        parts["low"],
        [[0, 5], [1, 5], [2, 5], [3, 7], [4, 7]],
        [0.0, 0.1, 0.2, 0.3, 0.4],
        [[1, 5], [2, 5], [3, 5], [4, 7], [5, 7]],
        [-1.0, -1, -1, -1, 0],
    )
    # hindsight goals (one: the segment's last achieved goal, 3 and 7)
    expect(
        parts["low_goal"],
        [[0, 3], [1, 3], [2, 3], [3, 7], [4, 7]],
        [0.0, 0.1, 0.2, 0.3, 0.4],
        [[1, 3], [2, 3], [3, 3], [4, 7], [5, 7]],
        [-1.0, -1, 0, -1, 0],
    )
    # hindsight actions: the missed subgoal 5 becomes the achieved 3 (action 0.3); the reached 7 stays 0.7
    expect(parts["high_action"], [[0, 9], [3, 9]], [0.3, 0.7], [[3, 9], [5, 9]], [-1.0, -1])
    # the tested, missed subgoal: its own action, -H, terminal; the untested or reached one: none
    expect(parts["high_penalty"], [[0, 9]], [0.5], [[3, 9]], [-float(H)])
    # high-level hindsight goal: the episode's last achieved goal, 7
    expect(parts["high_goal"], [[0, 7], [3, 7]], [0.3, 0.7], [[3, 7], [5, 7]], [-1.0, 0])


def test_hindsight_goals_are_achieved_goals_of_the_segment_the_last_always():
    torch.manual_seed(0)
    parts = hac_transitions(fake_episode(), BOX, H, goals=3, reached_low=near, reached_high=near)
    low_goal = parts["low_goal"]
    assert low_goal.shape == (3 * 3 + 2 * 2,)  # segment A: 3 goals x 3 steps; B has 2 steps, so 2 goals
    goals_a, goals_b = low_goal[:9][keys.STATE][:, 1], low_goal[9:][keys.STATE][:, 1]
    assert set(goals_a.tolist()) <= {1.0, 2.0, 3.0} and 3.0 in goals_a
    assert set(goals_b.tolist()) <= {6.0, 7.0} and 7.0 in goals_b
    goal, achieved = low_goal[keys.STATE][:, 1], torch.tensor([1.0, 2.0, 3.0] * 3 + [6.0, 7.0] * 2)
    torch.testing.assert_close(low_goal["next", "reward"].squeeze(-1), ((achieved - goal).abs() < 0.5).float() - 1)
    assert parts["high_goal"].shape == (2 * 2,)


def test_complete_episodes_joins_an_episode_across_batches():
    episode = fake_episode()
    first, second = episode[:2].unsqueeze(0), episode[2:].unsqueeze(0)  # [1, 2], [1, 3]
    done, carry = complete_episodes(first, [None])
    assert done == [] and carry[0].shape == (2,)
    done, carry = complete_episodes(second, carry)
    assert len(done) == 1 and carry == [None]
    assert torch.equal(done[0][keys.STATE], episode[keys.STATE])


class Const(nn.Module):
    def __init__(self, value: float, dim: int):
        super().__init__()
        self.value, self.dim = value, dim

    def forward(self, x):
        return torch.full((*x.shape[:-1], self.dim), self.value)


def policy(**kwargs):
    settings = {"noise": (0.0, 1.0), "random_action_prob": 0.0, "test_prob": 0.0, **kwargs}
    return HACPolicy(Const(0.5, 1), Const(0.2, 2), BOX, horizon=H, threshold=0.5, **settings)


def step(pol, position, init=False):
    td = TensorDict(
        {
            keys.STATE: torch.tensor([[position, 9.0]]),
            keys.ACHIEVED_GOAL: torch.tensor([[position]]),
            "is_init": torch.tensor([[init]]),
        },
        batch_size=[1],
    )
    return pol(td)


def test_the_policy_proposes_subgoals_at_reset_when_reached_and_after_h_steps():
    pol = policy()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        new = [bool(step(pol, p, init=i == 0)[keys.NEW_SUBGOAL]) for i, p in enumerate([0.0, 1.0, 2.0, 3.0, 4.9, 0.0])]
        out = step(pol, 0.0)
    # reset; H = 3 steps later; at 4.9 the subgoal 5 (action 0.5 x 10) is reached; the next one lasts
    assert new == [True, False, False, True, True, False]
    torch.testing.assert_close(out[keys.SUBGOAL], torch.tensor([[5.0]]))
    torch.testing.assert_close(out["action"], torch.full((1, 2), 0.2))  # greedy, with the subgoal in the state
    assert not out[keys.SUBGOAL_TEST].any()


@pytest.mark.parametrize("test_prob", [0.0, 1.0])
def test_a_tested_subgoal_is_pursued_without_noise(test_prob):
    torch.manual_seed(0)
    pol = policy(test_prob=test_prob)
    with set_exploration_type(ExplorationType.RANDOM):
        outs = [step(pol, 0.0, init=i == 0) for i in range(4)]
    greedy = [torch.equal(o["action"], torch.full((1, 2), 0.2)) for o in outs]
    assert greedy == [bool(test_prob)] * 4 and all(bool(o[keys.SUBGOAL_TEST]) == bool(test_prob) for o in outs)


def test_q_targets_are_clipped_to_minus_h_and_zero():
    config = hac.Config.for_task("slippery_push", hidden=[8], subgoal_horizon=10, gamma=0.98)
    level = Level(StateNormalizer(4), 2, config)
    with torch.no_grad():
        level.qvalue.module.mlp.net[-1].bias.fill_(20.0)  # Q = -10 sigmoid(20) ~ -10 everywhere
    loss = level.make_loss(config)  # its targets copy these weights
    n = 4
    batch = TensorDict(
        {
            keys.STATE: torch.randn(n, 4),
            "action": torch.zeros(n, 2),
            "next": {
                keys.STATE: torch.randn(n, 4),
                "reward": torch.tensor([[-1.0], [-1.0], [0.0], [-10.0]]),
                "done": torch.tensor([[False], [False], [True], [True]]),
                "terminated": torch.tensor([[False], [False], [True], [True]]),
            },
        },
        batch_size=[n],
    )
    hac.SoftUpdate(loss, tau=config.tau)  # its targets are updated (TorchRL warns otherwise)
    out = loss(batch)
    # -1 + 0.98 x (-10) = -10.8 is clipped to -10; terminal rows are their reward
    torch.testing.assert_close(out["target_value"], torch.tensor([-10.0, -10.0, 0.0, -10.0]))
    assert level.qvalue(batch.clone())["state_action_value"].min() >= -10


def test_the_task_goal_test_is_the_tasks_own():
    test = TaskGoalTest("reskill/TableCleanup-v0", {"horizon": 20})
    try:
        test.env.reset(seed=0)
        goal = torch.as_tensor(test.env.goal, dtype=torch.float32).unsqueeze(0)
        # inside the tray: within its base (12 cm), below its rim; far from the goal point, still the task's success
        inside = test(goal + torch.tensor([[0.08, -0.08, 0.0]]), goal)
        outside = test(goal + torch.tensor([[0.2, 0.0, 0.0]]), goal)
    finally:
        test.close()
    assert inside.tolist() == [True] and outside.tolist() == [False]
    torch.testing.assert_close(
        with_goal(torch.tensor([1.0, 2.0, 3.0]), torch.tensor([7.0])), torch.tensor([1.0, 2.0, 7.0])
    )


class PointGoal(EnvBase):
    """A tiny goal-reaching problem: a point in the plane moves by ``0.1 * action`` (clipped to
    ``[-1, 1]^2``), 20-step episodes from random starts; ``achieved_goal`` is the point, ``state``
    ``(point, goal)`` ``[4]`` with the goal ``(0.5, -0.5)``, ``action`` ``[2]``; no reward is read."""

    def __init__(self, num_envs: int = 2, seed: int = 0):
        super().__init__(batch_size=torch.Size([num_envs]))
        n = num_envs
        self.observation_spec = Composite(
            {keys.STATE: Unbounded((n, 4)), keys.ACHIEVED_GOAL: Unbounded((n, 2))}, shape=(n,)
        )
        self.action_spec = Bounded(-1.0, 1.0, (n, 2))
        self.reward_spec = Unbounded((n, 1))
        self.goal = torch.tensor([0.5, -0.5])
        self.rng = torch.Generator().manual_seed(seed)

    def _reset(self, tensordict=None):
        n = self.batch_size[0]
        self.pos, self.t = torch.rand(n, 2, generator=self.rng) * 2 - 1, torch.zeros(n, dtype=torch.long)
        return self._out(torch.zeros(n, 1, dtype=torch.bool))

    def _step(self, tensordict):
        self.pos = (self.pos + 0.1 * tensordict["action"].clamp(-1, 1)).clamp(-1, 1)
        self.t += 1
        return self._out((self.t >= 20).unsqueeze(-1), reward=torch.zeros(self.batch_size[0], 1))

    def _out(self, truncated, **extra):
        state = torch.cat([self.pos, self.goal.expand_as(self.pos)], -1)
        return TensorDict(
            {
                keys.STATE: state,
                keys.ACHIEVED_GOAL: self.pos.clone(),
                "done": truncated.clone(),
                "terminated": torch.zeros_like(truncated),
                "truncated": truncated,
                **extra,
            },
            self.batch_size,
        )

    def _set_seed(self, seed):
        self.rng.manual_seed(seed)


@torch.no_grad()
def reach_rate(low: nn.Module, starts, subgoals, threshold):
    """The greedy low level's rate of reaching ``subgoals [M, 2]`` from ``starts [M, 2]`` within H = 10 steps."""
    pos = starts.clone()
    reached = torch.zeros(len(pos), dtype=torch.bool)
    for _ in range(10):
        pos = (pos + 0.1 * low(torch.cat([pos, subgoals], -1))).clamp(-1, 1)
        reached |= within(pos, subgoals, threshold)
    return float(reached.float().mean())


def test_hac_learns_to_reach_subgoals_on_a_tiny_goal_reaching_problem():
    """Seeded: HAC's own collection, relabelling and DDPG updates (the recipe's functions) for 3000
    env steps teach the low level to reach subgoals up to 0.5 away within H steps (seeds 0-2:
    0.25-0.30 -> 0.95-1.00)."""
    torch.manual_seed(0)
    config = hac.Config.for_task(
        "slippery_push",
        num_envs=2,
        subgoal_centre=[0.0, 0.0],
        subgoal_half_range=[1.0, 1.0],
        subgoal_threshold=0.1,
        frames_per_batch=100,
        updates_per_batch=40,
        batch_size=128,
        buffer_size=50_000,
        hidden=[64, 64],
    )
    env = TransformedEnv(PointGoal(), InitTracker())
    agent = hac.HACAgent(4, 2, config)
    agent.fit_normalizer(env, 200)
    loss = agent.low.make_loss(
        config
    )  # only the low level learns here (the high level's subgoals stay random): half the time
    low, optimizer, target = (
        {"low": loss},
        {"low": agent.low.make_optimizer(config.lr)},
        {"low": hac.SoftUpdate(loss, tau=config.tau)},
    )
    buffers = {
        level: TensorDictReplayBuffer(storage=LazyTensorStorage(config.buffer_size), batch_size=config.batch_size)
        for level in hac.LEVELS
    }
    starts = torch.rand(200, 2) * 1.4 - 0.7
    subgoals = (starts + 0.5 * nn.functional.normalize(torch.randn(200, 2), dim=-1) * torch.rand(200, 1)).clamp(-1, 1)
    before = reach_rate(agent.low.net, starts, subgoals, 0.1)

    def near(achieved, goal):
        return within(achieved, goal, 0.1)

    carry, reached = [None, None], []
    for data in Collector(
        env, agent.policy(config), frames_per_batch=100, total_frames=3000, auto_register_policy_transforms=False
    ):
        episodes, carry = complete_episodes(data, carry)
        reached.append(hac.store_episodes(episodes, buffers, agent.box, config, near, near)["hac/subgoals_reached"])
        if len(buffers["low"]) >= config.batch_size:
            hac.update_levels(low, optimizer, target, buffers, config.updates_per_batch)
    after = reach_rate(agent.low.net, starts, subgoals, 0.1)
    print(f"reach rate {before:.2f} -> {after:.2f}; subgoals reached in training {reached[0]:.2f} -> {reached[-1]:.2f}")
    assert after > max(0.6, before + 0.3)


@pytest.mark.parametrize(
    "task, box, message",
    [
        ("slippery_push", {"subgoal_centre": [1.0, 0.5], "subgoal_half_range": [0.5, 0.5]}, "must be 3-d"),
        ("slippery_push", {"subgoal_half_range": [0.5, 0.0, 0.1]}, "positive half range"),
        ("kitchen", {}, "kitchen has none"),
    ],
)
def test_a_bad_subgoal_box_or_a_task_without_goals_is_refused_before_anything_is_written(
    tmp_path, capsys, task, box, message
):
    from reskill_rl.cli import main

    config = tmp_path / "box.yaml"
    config.write_text(json.dumps(box))  # json is yaml
    run = tmp_path / "run"
    assert main(["train", "--algo", "hac", "--task", task, "--out", str(run), "--config", str(config)]) == 2
    assert message in capsys.readouterr().err and not run.exists()
