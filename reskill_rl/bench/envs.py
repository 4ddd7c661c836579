"""Stages ``env_raw`` and ``env_torchrl``: the task's simulator step, raw and through TorchRL
(one env, and ``num_envs`` batched in one TorchRL env)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from reskill_rl.bench.timing import Rates, result_row, rounds, timed
from reskill_rl.envs.registration import register_envs

TASK = "reskill/SlipperyPush-v0"
"""The task every env stage steps (the ReSkill agent's first target task)."""

REFERENCE = "FetchPush-v4"
"""gymnasium-robotics' own Fetch task: the simulator speed a user already knows."""

CHUNK_STEPS = 500
"""Env steps per timed chunk (about 0.4 s at raw speed)."""


class RawStepper:
    """One ``gymnasium.make(env_id)`` env stepped with seeded uniform random actions in ``[-1, 1]^A``
    and reset at its time limit (resets included, as in real use)."""

    def __init__(self, env_id: str, seed: int = 0) -> None:
        if env_id == REFERENCE:
            import gymnasium_robotics

            gym.register_envs(gymnasium_robotics)
        else:
            register_envs()
        self.env = gym.make(env_id)
        self.env.reset(seed=seed)
        self.rng = np.random.default_rng(seed)

    def __call__(self, steps: int = CHUNK_STEPS) -> float:
        """Take ``steps`` steps; returns the seconds they took (drawing the actions excluded)."""
        actions = self.rng.uniform(-1.0, 1.0, size=(steps, *self.env.action_space.shape)).astype(np.float32)
        _, seconds = timed(lambda: self._run(actions))
        return seconds

    def _run(self, actions: np.ndarray) -> None:
        for action in actions:
            _, _, terminated, truncated, _ = self.env.step(action)
            if terminated or truncated:
                self.env.reset()


def bench_env_raw(budget_s: float, min_rounds: int = 3) -> dict[str, dict]:
    """``TASK``'s raw gymnasium step vs ``REFERENCE``'s, in alternating chunks of random actions."""
    ours, reference = RawStepper(TASK), RawStepper(REFERENCE)
    ours(), reference()  # warm-up
    subject, baseline = Rates(), Rates()
    for _ in rounds(budget_s, min_rounds):
        subject.add(CHUNK_STEPS, ours())
        baseline.add(CHUNK_STEPS, reference())
    return {"env_raw": result_row(subject, baseline, f"{REFERENCE}, raw", env=TASK)}


def bench_env_torchrl(
    budget_s: float, min_rounds: int = 3, num_envs: tuple[int | None, ...] = (None, 8)
) -> dict[str, dict]:
    """``make_env(TASK, num_envs=n).rollout`` (random actions from the spec, auto-reset) vs the raw
    step, for each ``n`` of ``num_envs`` (``None``: one unbatched env, row ``env_torchrl``; else row
    ``env_torchrl[num_envs=n]``, counted in env steps: ``n`` per batched step)."""
    from reskill_rl.envs import make_env

    rows = {}
    for n in num_envs:
        env = make_env(TASK, seed=0, num_envs=n)
        raw = RawStepper(TASK)
        steps = CHUNK_STEPS // (n or 1)

        def rollout(env=env, steps=steps) -> float:
            _, seconds = timed(lambda: env.rollout(steps, break_when_any_done=False))
            return seconds

        rollout(), raw()  # warm-up
        subject, baseline = Rates(), Rates()
        for _ in rounds(budget_s / len(num_envs), min_rounds):
            subject.add(steps * (n or 1), rollout())
            baseline.add(CHUNK_STEPS, raw())
        env.close()
        name = "env_torchrl" if n is None else f"env_torchrl[num_envs={n}]"
        rows[name] = result_row(subject, baseline, "env_raw", env=TASK, num_envs=n or 1)
    return rows
