"""Per-step latency of an exported ReSkill policy at batch 1 on the CPU, against the in-process policy.

    python benchmarks/export_latency.py [--run benchmarks/results/slippery_push/block/seed0] [--steps 1000]

The run's policy is exported (``reskill export``) to a temporary file and loaded through
:mod:`reskill_rl.deploy`; then the same recorded states (a deterministic episode of the run's
skill env, in order) go through each path one env step at a time, one torch thread, the paths
taking turns ``--repeats`` times (the median is reported, so a burst of load hits one turn, not
one path). A step of each path computes one action, the high level and the flow included at every
``H``-th step:

- ``exported``: :class:`reskill_rl.deploy.Controller` ``.act`` (the program, the clock, the
  tensor conversions);
- ``in-process, SkillEnv's``: what the skill env runs, the TorchRL high-level actor on a
  TensorDict and the flow's inverse where a skill starts, the decoder's and residual's numpy
  kernels (rebuilt per skill, as there) at every step;
- ``in-process, torch modules``: the same policy as torch modules (the path of
  ``SkillTransform``): the TorchRL actor, the flow, the decoder module and ``ResidualPolicy.act``.

The simulator is not timed. Prints the load average (``os.getloadavg``) before and after: on a
loaded machine every number is slower, the ratios less so.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl import keys
from reskill_rl.deploy import Controller, load_policy
from reskill_rl.training.export import export_run
from reskill_rl.training.reskill import Agent, load_agent, make_skill_env

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RUN = ROOT / "benchmarks" / "results" / "slippery_push" / "block" / "seed0"

Step = Callable[[int, torch.Tensor], object]
"""``(t, state [1, S]) -> action``: one env step's action of a path, ``t`` the step's index."""


@torch.no_grad()
def episode_states(agent: Agent, skill_model, config, steps: int, seed: int) -> torch.Tensor:
    """``steps`` states ``[steps, 1, S]`` of sub-env 0 of a deterministic rollout, in order."""
    env = make_skill_env(config, skill_model, agent.residual, seed, num_envs=1)
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout = env.rollout(-(-steps // env.horizon), agent.policy, break_when_any_done=False)
    finally:
        env.close()
    return rollout.get(("next", keys.INNER)).get(keys.STATE).reshape(-1, 1, skill_model.state_dim)[:steps]


def exported_step(path: Path) -> Step:
    controller = Controller(load_policy(path))
    return lambda t, state: controller.act(state)


def skill_env_step(agent: Agent, skill_model) -> Step:
    """The skill env's arithmetic: TorchRL actor + flow per skill, numpy kernels per step."""
    decoder, hold = skill_model.decoder.numpy_kernel(), {}

    def step(t: int, state: torch.Tensor):
        if t % skill_model.horizon == 0:
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                g = agent.policy(TensorDict({keys.STATE: state}, batch_size=[1])).get(keys.HL_ACTION)
            hold["z"] = np.ascontiguousarray(skill_model.prior.inverse(g, state).numpy())
            hold["kernel"], hold["w"] = agent.residual.numpy_kernel(), agent.residual.gate.weight()
        s = state.numpy()
        decoded = decoder(hold["z"], s)
        return hold["kernel"].act(s, hold["z"], decoded, hold["w"], True, None)[0]

    return step


def torch_modules_step(agent: Agent, skill_model) -> Step:
    """The same policy as torch modules: TorchRL actor + flow per skill, decoder and residual modules per step."""
    hold = {}

    def step(t: int, state: torch.Tensor):
        if t % skill_model.horizon == 0:
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                g = agent.policy(TensorDict({keys.STATE: state}, batch_size=[1])).get(keys.HL_ACTION)
            hold["z"], hold["w"] = skill_model.prior.inverse(g, state), agent.residual.gate.weight()
        decoded = skill_model.decoder(hold["z"], state)
        return agent.residual.act(state, hold["z"], decoded, hold["w"], True, None)[0]

    return step


@torch.inference_mode()
def per_step_us(step: Step, states: torch.Tensor) -> float:
    """Mean microseconds per call of ``step`` over ``states`` in order (after 20 warm-up calls)."""
    for t in range(20):
        step(t, states[t])
    start = time.perf_counter()
    for t, state in enumerate(states):
        step(t, state)
    return (time.perf_counter() - start) / len(states) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--run", type=Path, default=DEFAULT_RUN, help="a ReSkill run folder")
    parser.add_argument("--steps", type=int, default=1000, help="env steps per turn")
    parser.add_argument("--repeats", type=int, default=7, help="turns of each path")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    agent, skill_model, config, _ = load_agent(args.run)
    states = episode_states(agent, skill_model, config, args.steps, args.seed)
    with tempfile.TemporaryDirectory() as folder:
        path, _ = export_run(args.run, Path(folder) / "policy.pt2")
        paths = {
            "exported (reskill_rl.deploy)": exported_step(path),
            "in-process, SkillEnv's": skill_env_step(agent, skill_model),
            "in-process, torch modules": torch_modules_step(agent, skill_model),
        }
        times = {name: [] for name in paths}
        for _ in range(args.repeats):
            for name, step in paths.items():
                times[name].append(per_step_us(step, states))
    median = {name: statistics.median(values) for name, values in times.items()}
    exported = median["exported (reskill_rl.deploy)"]
    print(f"{config.task} ({args.run}), batch 1, 1 torch thread, {len(states)} steps x {args.repeats} turns:")
    for name, value in median.items():
        spread = f"{min(times[name]):.0f}-{max(times[name]):.0f}"
        print(f"  {name:30s} {value:7.0f} us/step (turns {spread}); exported / this = {exported / value:.2f}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
