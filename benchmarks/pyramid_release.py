"""Pyramid Stack: where a trained agent holds the red block on the blue one, can its skills let go?

    python benchmarks/pyramid_release.py benchmarks/results/pyramid_stack/block+hl_entropy/seed1

The runs that plateau end most failed episodes with the red block still between the fingers, on
or above the blue block (``docs/agent.md``). This measures what a release needs there. The run's
agent plays its deterministic evaluation-style episodes (``--episodes``, seeds apart from
training's); at every skill boundary where the red block is held, its centre within 3 cm (xy) of
the blue block's and above the blue top face, the MuJoCo state is saved. From each saved state
``--skills`` skills ``z = f^-1(g, s)``, ``g ~ N(0, I)``, are decoded closed loop for H steps, with
no residual, three ways:

- **prior**: the decoded actions as they are (what the high level can choose from);
- **opened**: the decoded actions with the gripper command forced open (+1);
- **still and open**: no motion, gripper open (``[0, 0, 0, 1]``), the demonstrations' own action
  once a block is at its goal (:class:`~reskill_rl.controllers.PickPlaceController`, step 1);

and ``--skills`` samples of the agent's own skill (its high level's Gaussian and its residual,
as in training) from the same state; with ``--gripper-std S``, also with the residual's gripper
noise at std ``S``, drawn afresh each step and held for the whole skill (per-dimension
``residual_noise_correlation: [0, 0, 0, 1]``): does holding the gripper's exploration let go?

Each row says what share of those skills end with the task's success test (red block resting on
the blue one, released) and, for the prior, the share that end with the block released at all;
the last row, for comparison, how often the agent's own episode ended stacked from those states.
"""

from __future__ import annotations

import argparse
import contextlib
import math

import gymnasium as gym
import mujoco
import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl import keys
from reskill_rl.agent.skill_env import flat_state
from reskill_rl.modules import NumpyDecoder
from reskill_rl.training.reskill import load_agent, make_skill_env

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
"""Everything ``mj_step`` reads: positions, velocities, controls, mocap targets, warm start."""
EVAL_SEED = 2_000_003
"""First episode's seed: ``reskill evaluate``'s default, apart from training's and evaluation's."""
HELD = ("on the blue block, held", "held in the air")
GRIPPER = 3
"""The gripper command's index in a Fetch action."""


def held_states(agent, skill_model, config, episodes: int) -> tuple[list[np.ndarray], list[bool]]:
    """MuJoCo states (``[mj_stateSize]`` each) at the skill boundaries of the agent's deterministic
    episodes where the red block is held over the blue one, and whether the agent's own episode
    ended stacked from each."""
    residual = agent.residual if config.residual else None
    env = make_skill_env(config, skill_model, residual, EVAL_SEED, num_envs=min(episodes, 10))
    states, ended_stacked = [], []
    try:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for r in range(math.ceil(episodes / env.num_envs)):
                env.set_seed(EVAL_SEED + r * env.num_envs)
                td = env.reset()
                found: list[int] = []  # the sub-env of each state saved in this round
                for _ in range(math.ceil(env.episode_steps / env.horizon)):
                    td = env.step(agent.policy(td))["next"]
                    for i, e in enumerate(env.envs):
                        if held_over_blue(e.unwrapped):
                            states.append(saved_state(e.unwrapped))
                            found.append(i)
                ended_stacked += [env.envs[i].unwrapped.outcome() == "stacked" for i in found]
    finally:
        env.close()
    return states, ended_stacked


def agent_skills(agent, env, state: np.ndarray) -> list[str]:
    """The agent's own skill from ``state``, sampled (high level and residual, as in training),
    once in each sub-env of the skill env ``env``; their outcomes."""
    td = env.reset()
    states = torch.as_tensor(np.stack([restore(e.unwrapped, state) for e in env.envs]))
    env._state.copy_(states)  # what SkillEnv holds after a reset: each sub-env's current state
    td.set(keys.STATE, states.clone())
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        env.step(agent.policy(td))
    return [e.unwrapped.outcome() for e in env.envs]


@contextlib.contextmanager
def gripper_noise(residual, std: float, held: bool):
    """The residual with its gripper dimension's std at ``std`` and its noise ``held`` for the skill
    (or fresh each step), put back on exit."""
    log_std, beta, correlated = residual.head.log_std.data.clone(), residual.noise_correlation, residual.correlated
    residual.head.log_std.data[GRIPPER] = math.log(std)
    residual.noise_correlation = torch.tensor([0.0, 0.0, 0.0, 1.0 if held else 0.0])
    residual.correlated = held
    try:
        yield
    finally:
        residual.head.log_std.data.copy_(log_std)
        residual.noise_correlation, residual.correlated = beta, correlated


def held_over_blue(task) -> bool:
    red, blue = task.site_pos(task._object_site), task.site_pos(task._blue_site)
    return task.outcome() in HELD and np.linalg.norm(red[:2] - blue[:2]) < 0.03 and red[2] > blue[2] + task.BLUE_HALF


def saved_state(task) -> np.ndarray:
    state = np.empty(mujoco.mj_stateSize(task.model, STATE_SPEC))
    mujoco.mj_getState(task.model, task.data, state, STATE_SPEC)
    return state


def restore(task, state: np.ndarray) -> np.ndarray:
    """Put ``task`` in ``state``; returns the skill model's state ``[S]``."""
    mujoco.mj_setState(task.model, task.data, state, STATE_SPEC)
    mujoco.mj_forward(task.model, task.data)
    task._step_callback()  # the goal slot follows the blue block
    return flat_state(task._get_obs())


def play(task, decoder: NumpyDecoder, state: np.ndarray, z: np.ndarray, horizon: int, mode: str) -> str:
    """Run one skill ``z`` from ``state`` (``mode``: prior, opened, still and open); its outcome."""
    s = restore(task, state)
    for _ in range(horizon):
        action = decoder(z[None], s[None])[0].copy()
        if mode == "opened":
            action[3] = 1.0
        elif mode == "still and open":
            action[:] = (0.0, 0.0, 0.0, 1.0)
        obs, *_ = task.step(np.clip(action, -1.0, 1.0))
        s = flat_state(obs)
    return task.outcome()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", metavar="RUN", help="a Pyramid Stack run folder of reskill train")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--skills", type=int, default=16, help="prior skills tried from each held state")
    parser.add_argument("--seed", type=int, default=0, help="seed of the g draws")
    parser.add_argument(
        "--gripper-std",
        type=float,
        default=None,
        help="also sample the agent's skill with this residual std on the gripper, fresh and held",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    agent, skill_model, config, _ = load_agent(args.run_dir)
    if config.task != "pyramid_stack":
        raise SystemExit(f"{args.run_dir} is a {config.task} run; this measurement is Pyramid Stack's")
    states, ended_stacked = held_states(agent, skill_model, config, args.episodes)
    print(f"{args.run_dir}: {len(states)} held states over the blue block in {args.episodes} episodes")
    if not states:
        return
    task = gym.make(config.env_id, **config.env).unwrapped  # no time limit: skills start mid-episode
    task.reset(seed=args.seed)
    decoder = skill_model.decoder.numpy_kernel()
    generator = torch.Generator().manual_seed(args.seed)
    stacked = {mode: [] for mode in ("prior", "opened", "still and open")}
    released, own = [], []
    noisy = {"fresh": [], "held": []} if args.gripper_std is not None and config.residual else {}
    own_env = make_skill_env(
        config, skill_model, agent.residual if config.residual else None, args.seed, num_envs=args.skills
    )
    for state in states:
        own += [o == "stacked" for o in agent_skills(agent, own_env, state)]
        for kind, outcomes in noisy.items():
            with gripper_noise(agent.residual, args.gripper_std, held=kind == "held"):
                outcomes += [o == "stacked" for o in agent_skills(agent, own_env, state)]
        s = torch.as_tensor(restore(task, state), dtype=torch.float32).expand(args.skills, -1)
        with torch.no_grad():
            z = skill_model.prior.inverse(torch.randn(args.skills, skill_model.z_dim, generator=generator), s).numpy()
        for mode in stacked:
            skills = z[:1] if mode == "still and open" else z  # that one ignores z
            outcomes = [play(task, decoder, state, skill, skill_model.horizon, mode) for skill in skills]
            stacked[mode] += [o == "stacked" for o in outcomes]
            if mode == "prior":
                released += ["held" not in o for o in outcomes]
    own_env.close()
    print(f"\n| skills from {len(states)} held states | stacked | released |\n|---|---|---|")
    print(f"| prior (as decoded) | {np.mean(stacked['prior']):.2f} | {np.mean(released):.2f} |")
    print(f"| prior, gripper forced open | {np.mean(stacked['opened']):.2f} | |")
    print(f"| keep still, open | {np.mean(stacked['still and open']):.2f} | |")
    print(f"| the agent's own skill, sampled | {np.mean(own):.2f} | |")
    for kind, outcomes in noisy.items():
        print(f"| the agent's own skill, gripper noise std {args.gripper_std} {kind} | {np.mean(outcomes):.2f} | |")
    print(f"| the agent's own rest of the episode (stacked at its end) | {np.mean(ended_stacked):.2f} | |")


if __name__ == "__main__":
    main()
