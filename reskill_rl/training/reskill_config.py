"""``ReSkillConfig``: everything a ReSkill training run depends on, and the per-task recipes.

Defaults are the paper's (appendix B): SpinningUp-style PPO at both levels, clip 0.2, policy lr
3e-4, gamma 0.99, the gate's ``C = 10k`` and ``k = 3e-4``. Each task's settings are a yaml in
``recipes/configs/reskill/`` (installed with the package, so ``reskill train --task`` works from
any install); ``recipes/overlays/reference.yaml`` holds the reference code's values
(``docs/reference_differences.md`` section 6) as an overlay.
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

RESIDUAL_INIT_LOG_STD = -1.6
"""The residual starts at std 0.2 (the reference: 0.61, clamped to at least 0.2). Measured on
Slippery Push, seed 0, 150k env steps: with 0.61 the fully gated-in residual's noise wrecked the
prior's pushes (eval return 7.3 -> 0 at 40k steps, 0.0-0.1 success at 300k); with 0.2 the return
rose to 17-21 and success to 0.1-0.25 by 150k (docs/agent.md)."""


@dataclass
class PPOConfig:
    """One level's PPO (TorchRL ``ClipPPOLoss`` + ``GAE``) and its networks.

    Attributes:
        lr, critic_lr: Adam learning rates of the actor and the critic (SpinningUp: 3e-4, 1e-3).
        clip_epsilon, gamma, gae_lambda: PPO clip ratio; discount per env step (see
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
        positive = ("env_steps", "num_envs", "eval_every", "eval_episodes", "checkpoint_every")
        bad = [name for name in positive if not isinstance(getattr(self, name), int) or getattr(self, name) < 1]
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
        return _from_dict(cls, {"algo": cls.ALGO, **kept}, source)

    @classmethod
    def for_task(cls, task: str, overlays: tuple[str | Path, ...] = (), **overrides: Any):
        """The recipe's shipped yamls (:func:`config_files`), then each yaml of ``overlays``, then
        ``overrides`` (nested sections merge key by key)."""
        return cls.from_dict(
            composed(task, config_files(cls.ALGO, task), overlays, overrides), source=f"the {cls.ALGO} recipe"
        )


@dataclass
class ReSkillConfig(RecipeConfig):
    """A ReSkill run: :class:`RecipeConfig`'s settings (``env_steps`` in env, inner, steps;
    ``num_envs`` sub-envs of the skill env, stepped in one process and decoded in one batch) and

    Attributes:
        skills: a shipped skill model's name (``block``, ``block_ref``, ``hook``) or a checkpoint
            path; ``None`` uses the default shipped model of the task's family.
        workers: collector processes; 1 collects in the training process.
        backend: ``"local"`` (the collectors' processes on this machine) or ``"ray"``: ``workers``
            remote collectors through TorchRL's ``RayCollector``, synchronous, on a local Ray or
            the cluster of ``RAY_ADDRESS`` (docs/scaling.md).
        collector: ``"sync"`` (the paper's on-policy loop: collect a batch, update on it, collect
            the next with the new weights) or ``"async"`` (local backend only): TorchRL's
            ``MultiAsyncCollector``, ``workers`` processes (1 included, which moves collection
            out of the trainer) that keep collecting while the trainer updates, each batch of
            ``skills_per_batch`` from one worker. A batch is then collected by weights up to
            ``workers`` updates old, partly by the newer ones (weights land mid-batch); PPO's
            ratio is taken against the log-probs stored at collection (``ClipPPOLoss``), as in
            TorchRL's asynchronous PPO. Faster on a free core, not the paper's loop.
        skills_per_batch: skills per collection batch over all envs (x H env steps).
        residual: ``False`` is the "ReSkill, no residual" ablation (gate at 0, no residual PPO).
        prior: ``False`` is the "ReSkill, no prior" ablation: the high level acts in the skill
            latent ``z`` directly (a Gaussian policy there, no flow), the residual as usual.
        residual_noise_correlation: correlation ``beta`` of the residual's exploration noise
            between consecutive steps of a skill (``ResidualPolicy.next_noise``): 0 (the paper's)
            draws it afresh each step, 1 holds one draw per skill; one number, or one per action
            dimension (``[0, 0, 0, 1]``: only the gripper's held).
        gate_center, gate_rate: ``C`` and ``k`` of Eq. 4.
        hl_discount: ``"env_step"`` discounts a skill by ``gamma ** skill_len`` (TorchRL's
            ``steps_to_next_obs``), ``"skill"`` by ``gamma`` (the reference).
        hl, ll: :class:`PPOConfig` of the high-level and the residual policy (the residual starts
            narrower: :data:`RESIDUAL_INIT_LOG_STD`).
    """

    ALGO = "reskill"
    algo: str = "reskill"
    skills: str | None = None
    env_steps: int = 2_000_000
    workers: int = 1
    backend: str = "local"
    collector: str = "sync"
    skills_per_batch: int = 400
    residual: bool = True
    prior: bool = True
    residual_noise_correlation: float | list[float] = 0.0
    gate_center: float = 10_000.0
    gate_rate: float = 3e-4
    hl_discount: str = "env_step"
    hl: PPOConfig = field(default_factory=PPOConfig)
    ll: PPOConfig = field(default_factory=lambda: residual_ppo())

    def __post_init__(self):
        super().__post_init__()
        if isinstance(self.hl, dict):
            self.hl = _from_dict(PPOConfig, self.hl, "hl")
        if isinstance(self.ll, dict):  # a partial section keeps the residual's defaults (its std), not PPOConfig's
            self.ll = _from_dict(PPOConfig, {**asdict(residual_ppo()), **self.ll}, "ll")
        betas = self.residual_noise_correlation
        if not all(
            isinstance(b, (int, float)) and 0.0 <= b <= 1.0 for b in (betas if isinstance(betas, list) else [betas])
        ):
            raise ValueError(
                f"residual_noise_correlation must be in [0, 1] (a number or one per action dimension), got {betas!r}"
            )
        if self.backend not in ("local", "ray"):
            raise ValueError(f"backend must be 'local' or 'ray', got {self.backend!r}")
        if self.collector not in ("sync", "async"):
            raise ValueError(f"collector must be 'sync' or 'async', got {self.collector!r}")
        if self.collector == "async" and self.backend != "local":
            raise ValueError(f"collector 'async' runs on the local backend only, got backend {self.backend!r}")
        if self.hl_discount not in ("env_step", "skill"):
            raise ValueError(f"hl_discount must be 'env_step' or 'skill', got {self.hl_discount!r}")
        bad = [
            name
            for name in ("workers", "skills_per_batch")
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1
        ]
        if bad:
            raise ValueError(f"{', '.join(bad)} must be integers >= 1; got {[getattr(self, name) for name in bad]}")
        if self.skills_per_batch % (self.num_envs * self.workers):
            raise ValueError(
                f"skills_per_batch ({self.skills_per_batch}) must be a multiple of num_envs x workers "
                f"({self.num_envs} x {self.workers})"
            )

    @property
    def method(self) -> str:
        """``reskill``, or the ablation its switches make: ``reskill_no_residual``, ``reskill_no_prior``."""
        if not self.residual:
            return "reskill_no_residual"
        return "reskill" if self.prior else "reskill_no_prior"


def residual_ppo() -> PPOConfig:
    """The residual level's default PPO: :class:`PPOConfig` with a narrower initial std
    (:data:`RESIDUAL_INIT_LOG_STD`) and a lower std bound of 0.05."""
    return PPOConfig(init_log_std=RESIDUAL_INIT_LOG_STD, std_range=[0.05, 1.0])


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


def _from_dict(cls, values: dict[str, Any], source: str):
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{source}: unknown settings {unknown}; known: {sorted(known)}")
    return cls(**values)
