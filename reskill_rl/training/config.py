"""A recipe's settings: :class:`RecipeConfig` (what every recipe has), :class:`PPOConfig` (one PPO
level's), and how the shipped yamls and a user's overlays compose them (:meth:`RecipeConfig.for_task`).

Each recipe's settings are yamls in ``recipes/configs/<algo>/`` (installed with the package, so
``reskill train --task`` works from any install): ``default.yaml`` for every task, then
``<task>.yaml``; experiments are the overlays of ``recipes/overlays/`` (``--config``).
"""

from __future__ import annotations

import importlib.util
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

import yaml

from reskill_rl.envs.registration import task_named


def _recipes_dir() -> Path:
    """The folder of the recipes package (``recipes/`` of a checkout, ``reskill_rl/recipes`` of a
    wheel), found without importing it: the config classes read its yamls (data), while importing a
    recipe from here would turn the layers upside down."""
    spec = importlib.util.find_spec("reskill_rl.recipes")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the recipes package reskill_rl.recipes is not installed; reinstall reskill_rl")
    return Path(next(iter(spec.submodule_search_locations)))


RECIPES_DIR = _recipes_dir()
CONFIGS_DIR = RECIPES_DIR / "configs"
"""``<algo>/default.yaml`` (every task) and ``<algo>/<task>.yaml`` (one task), read in that order."""
OVERLAYS_DIR = RECIPES_DIR / "overlays"
"""Yaml overlays of experiments (``--config``), each opening with a comment saying what it changes."""


@dataclass
class PPOConfig:
    """One level's PPO (TorchRL ``ClipPPOLoss`` + ``GAE``) and its networks.

    Attributes:
        lr, critic_lr: Adam learning rates of the actor and the critic (SpinningUp: 3e-4, 1e-3).
        clip_epsilon, gamma, gae_lambda: PPO clip ratio; discount per env step (ReSkill: see
            ``ReSkillConfig.hl_discount``); GAE lambda.
        epochs, minibatches: at most ``epochs`` passes over each batch, of ``minibatches`` each.
        target_kl: stop the passes early once a minibatch's approximate KL to the collecting
            policy exceeds ``1.5 * target_kl`` (SpinningUp's rule; ``None``: never).
        entropy_coeff, critic_coeff, max_grad_norm: loss weights and gradient clipping.
        hidden, activation: actor and critic MLPs (SpinningUp: (64, 64), tanh).
        init_log_std, std_range: the Gaussian's state-independent log-std (one number, or one per
            action dimension) and its clamp range.
    """

    lr: float = 3e-4
    critic_lr: float = 1e-3
    clip_epsilon: float = 0.2
    gamma: float = 0.99
    gae_lambda: float = 0.97
    epochs: int = 10
    minibatches: int = 4
    target_kl: float | None = None
    entropy_coeff: float = 0.0
    critic_coeff: float = 1.0
    max_grad_norm: float = 0.5
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    init_log_std: float | list[float] = -0.5
    std_range: list[float] = field(default_factory=lambda: [0.2, 1.0])

    def __post_init__(self):
        if not (
            self.lr > 0
            and self.critic_lr > 0
            and self.clip_epsilon > 0
            and 0 < self.gamma <= 1
            and 0 <= self.gae_lambda <= 1
        ):
            raise ValueError(
                "bad PPO config: lr, critic_lr, clip_epsilon > 0; gamma in (0, 1]; gae_lambda in [0, 1]; "
                f"got {asdict(self)}"
            )
        if self.epochs < 1 or self.minibatches < 1:
            raise ValueError(
                f"bad PPO config: epochs and minibatches must be >= 1, got {self.epochs}, {self.minibatches}"
            )


@dataclass
class RecipeConfig:
    """Settings every recipe has; a recipe's ``Config`` subclasses it and sets :attr:`ALGO`.

    Attributes:
        algo: the recipe's name (``ppo``, ``sac``, ...), fixed per class; ``reskill train --resume``
            reads it from the run's ``config.json`` to pick the recipe.
        task: a task name of the registry (:func:`~reskill_rl.envs.registration.task_names`). env: task overrides
            (``horizon``, ``friction``, ...), as for ReSkill.
        env_steps: training budget in env steps. seed: seeds torch and the envs.
        num_envs: sub-envs of the training env.
        eval_every, eval_episodes: evaluate the deterministic policy every so many env steps on
            the same ``eval_episodes`` seeded episodes (seeds apart from training's).
        checkpoint_every: env steps between checkpoints (one is always written at the end).
        final_eval_episodes: episodes of the final evaluation, after the last checkpoint (``final_eval``).
        REPLAY_BUFFER: whether the recipe is off-policy, its run folder holding a replay buffer
            (``reskill train --missing-replay-buffer`` is for those).
        LEARNER_DEVICE: whether the recipe's ``train`` takes a ``device`` for its learner
            (``reskill train --device``, :mod:`reskill_rl.training.device`).
        COUNTS: the settings that must be integers >= 1 (a recipe adds its own).
        REMOVED: settings a recipe no longer has, each with the value every run now has. An older
            run's ``config.json`` holding one at that value loads (the setting is dropped); at
            another value it reproduced a superseded version, kept as data only, and
            :meth:`from_dict` refuses it, naming the setting (the run's ``summary.json`` names the
            commit that trained it).
    """

    ALGO: ClassVar[str] = ""
    REPLAY_BUFFER: ClassVar[bool] = False
    LEARNER_DEVICE: ClassVar[bool] = False
    REMOVED: ClassVar[dict[str, Any]] = {}
    COUNTS: ClassVar[tuple[str, ...]] = (
        "env_steps",
        "num_envs",
        "eval_every",
        "eval_episodes",
        "checkpoint_every",
        "final_eval_episodes",
    )
    algo: str = ""
    task: str = "slippery_push"
    env: dict[str, Any] = field(default_factory=dict)
    env_steps: int = 1_000_000
    seed: int = 0
    num_envs: int = 8
    eval_every: int = 20_000
    eval_episodes: int = 20
    checkpoint_every: int = 50_000
    final_eval_episodes: int = 100

    def __post_init__(self):
        if self.algo != self.ALGO:
            raise ValueError(f"a {type(self).__name__} is the {self.ALGO!r} recipe's config, got algo {self.algo!r}")
        task_named(self.task)  # ValueError naming the known tasks
        bad = [name for name in self.COUNTS if type(getattr(self, name)) is not int or getattr(self, name) < 1]
        if bad:
            raise ValueError(f"{', '.join(bad)} must be integers >= 1; got {[getattr(self, name) for name in bad]}")

    @property
    def env_id(self) -> str:
        return task_named(self.task).env_id

    @property
    def method(self) -> str:
        """The name runs are filed and compared under (``reskill compare``): the algorithm's."""
        return self.algo

    @property
    def episode_steps(self) -> int:
        """Env steps per episode: the ``horizon`` override or the task's own."""
        return int(self.env.get("horizon", task_named(self.task).horizon))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "config"):
        superseded = {k: v for k, v in values.items() if k in cls.REMOVED and v != cls.REMOVED[k]}
        if superseded:
            raise ValueError(
                f"{source}: {superseded} reproduced a superseded version of the {cls.ALGO} recipe, and the "
                f"setting{'s are' if len(superseded) > 1 else ' is'} gone (every run now has "
                f"{ {k: cls.REMOVED[k] for k in superseded} }); to rerun it, check out the commit in its summary.json"
            )
        kept = {k: v for k, v in values.items() if k not in cls.REMOVED}
        return checked_dataclass(cls, {"algo": cls.ALGO, **kept}, source)

    @classmethod
    def for_task(cls, task: str, overlays: tuple[str | Path, ...] = (), **overrides: Any):
        """The recipe's shipped yamls (:func:`config_files`), then each yaml of ``overlays``, then
        ``overrides`` (nested sections merge key by key)."""
        return cls.from_dict(
            composed(task, config_files(cls.ALGO, task), overlays, overrides), source=f"the {cls.ALGO} recipe"
        )


def config_files(algo: str, task: str) -> list[Path]:
    """``algo``'s shipped settings for ``task``: ``configs/<algo>/default.yaml`` then
    ``configs/<algo>/<task>.yaml``, those that exist (none: the config's own defaults, as for a
    recipe file of one's own)."""
    return [
        path for path in (CONFIGS_DIR / algo / "default.yaml", CONFIGS_DIR / algo / f"{task}.yaml") if path.is_file()
    ]


def composed(
    task: str, recipe: list[Path], overlays: tuple[str | Path, ...], overrides: dict[str, Any]
) -> dict[str, Any]:
    """A config's values for ``task``: the yamls ``recipe`` in order, then each yaml of ``overlays``, then
    ``overrides``, nested sections merged key by key; ``task`` set last. An unknown task is a
    ``ValueError`` naming the known ones."""
    task_named(task)
    values: dict[str, Any] = {}
    for path in (*recipe, *overlays):
        _merge(values, read_yaml(path))
    _merge(values, overrides)
    values["task"] = task
    return values


def read_yaml(path: str | Path) -> dict[str, Any]:
    """A yaml mapping; ``ValueError`` naming the file when it is missing, malformed or not a mapping."""
    try:
        values = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f"cannot read the config {path}: {error}") from error
    if not isinstance(values, dict):
        raise ValueError(f"the config {path} must be a mapping of settings, got {type(values).__name__}")
    return values


def _merge(into: dict[str, Any], values: dict[str, Any]) -> None:
    for key, value in values.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def checked_dataclass(cls, values: dict[str, Any], source: str):
    """``cls(**values)``, a setting ``cls`` lacks refused with a ``ValueError`` naming it, the known ones
    and ``source`` (the file or section it came from)."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{source}: unknown settings {unknown}; known: {sorted(known)}")
    return cls(**values)
