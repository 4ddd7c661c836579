"""What the flat agents (PPO, SAC on raw actions) share: their config, env, state normaliser and evaluation.

A flat agent acts every env step on the task's TorchRL env
(:func:`reskill_rl.envs.torchrl_env.make_env`: ``state`` ``[S]`` in, ``action`` ``[4]`` in
``[-1, 1]`` out, sparse reward, ``is_success``), ``num_envs`` of them in one TorchRL
``SerialEnv``. Its networks read states through a :class:`~reskill_rl.modules.StateNormalizer`
fitted on ``normalizer_steps`` random-action steps before training (as TorchRL's
``ObservationNorm.init_stats``; these steps are not counted in ``env_steps``), saved with the agent.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, SerialEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from reskill_rl import keys
from reskill_rl.agent.batches import finished_episodes
from reskill_rl.envs.registration import TASKS
from reskill_rl.envs.torchrl_env import make_env
from reskill_rl.modules import StateNormalizer
from reskill_rl.training.reskill_config import RECIPES_DIR, TASK_IDS, _from_dict, _merge, read_yaml


@dataclass
class FlatConfig:
    """Settings every flat recipe has; a recipe's config subclasses it and sets :attr:`ALGO`.

    Attributes:
        algo: the recipe's name (``ppo``, ``sac``), fixed per class; ``reskill train --resume``
            reads it from the run's ``config.json`` to pick the recipe.
        task: a key of :data:`~reskill_rl.training.reskill_config.TASK_IDS`. env: task overrides
            (``horizon``, ``friction``, ...), as for ReSkill.
        env_steps: training budget in env steps. seed: seeds torch and the envs.
        num_envs: sub-envs of the training ``SerialEnv``.
        normalizer_steps: random-action env steps whose states fit the normaliser.
        eval_every, eval_episodes, checkpoint_every: as :class:`~reskill_rl.training.reskill_config.ReSkillConfig`'s.
    """

    ALGO: ClassVar[str] = ""
    algo: str = ""
    task: str = "slippery_push"
    env: dict[str, Any] = field(default_factory=dict)
    env_steps: int = 1_000_000
    seed: int = 0
    num_envs: int = 8
    normalizer_steps: int = 2_000
    eval_every: int = 20_000
    eval_episodes: int = 20
    checkpoint_every: int = 50_000

    def __post_init__(self):
        if self.algo != self.ALGO:
            raise ValueError(f"a {type(self).__name__} is the {self.ALGO!r} recipe's config, got algo {self.algo!r}")
        if self.task not in TASK_IDS:
            raise ValueError(f"unknown task {self.task!r}; tasks: {', '.join(TASK_IDS)}")
        positive = ("env_steps", "num_envs", "normalizer_steps", "eval_every", "eval_episodes", "checkpoint_every")
        bad = [name for name in positive if not isinstance(getattr(self, name), int) or getattr(self, name) < 1]
        if bad:
            raise ValueError(f"{', '.join(bad)} must be integers >= 1; got {[getattr(self, name) for name in bad]}")

    @property
    def env_id(self) -> str:
        return TASK_IDS[self.task]

    @property
    def episode_steps(self) -> int:
        """Env steps per episode: the ``horizon`` override or the task's own."""
        return int(self.env.get("horizon", TASKS[self.env_id][1]))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "config"):
        return _from_dict(cls, {"algo": cls.ALGO, **values}, source)

    @classmethod
    def for_task(cls, task: str, overlays: tuple[str | Path, ...] = (), **overrides: Any):
        """The recipe's shipped yaml (``reskill_rl/recipes/<algo>.yaml``, the same for every task),
        then each yaml of ``overlays``, then ``overrides`` (nested sections merge key by key)."""
        if task not in TASK_IDS:
            raise ValueError(f"unknown task {task!r}; tasks: {', '.join(TASK_IDS)}")
        values: dict[str, Any] = {}
        for path in (RECIPES_DIR / f"{cls.ALGO}.yaml", *overlays):
            _merge(values, read_yaml(path))
        _merge(values, overrides)
        values["task"] = task
        return cls.from_dict(values, source=f"the {cls.ALGO} recipe")


def make_flat_env(config: FlatConfig, seed: int, num_envs: int) -> SerialEnv:
    """``num_envs`` task envs in a ``SerialEnv`` (batch ``[num_envs]``), seeded from ``seed``."""
    env = SerialEnv(num_envs, functools.partial(make_env, config.env_id, **config.env))
    env.set_seed(seed)
    return env


@torch.no_grad()
def fit_normalizer(normalizer: StateNormalizer, env: EnvBase, steps: int) -> StateNormalizer:
    """Fit ``normalizer`` on the states of (at least) ``steps`` uniformly random actions in ``env``."""
    rollout = env.rollout(max(2, math.ceil(steps / env.batch_size.numel())), break_when_any_done=False)
    return normalizer.fit(rollout.get(keys.STATE))


@torch.no_grad()
def evaluate_flat(env: SerialEnv, policy: TensorDictModuleBase, episodes: int, seed: int, episode_steps: int) -> dict[str, float]:
    """The deterministic policy (the distribution's mode) on ``episodes`` episodes of
    ``episode_steps`` steps, the env seeded ``seed`` (then ``seed + k * num_envs`` per round):
    success rate (``is_success`` at the episode's last step) and mean episode return."""
    successes, returns = [], []
    n = env.batch_size.numel()
    for r in range(math.ceil(episodes / n)):
        env.set_seed(seed + r * n)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout = env.rollout(episode_steps, policy, break_when_any_done=False)
        ended = finished_episodes(rollout)
        successes.append(ended["success"].float())
        returns.append(ended["episode_return"])
    success, ret = torch.cat(successes)[:episodes], torch.cat(returns)[:episodes]
    return {"success_rate": float(success.mean()), "episode_return": float(ret.mean())}
