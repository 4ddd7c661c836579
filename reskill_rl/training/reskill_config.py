"""``ReSkillConfig``: everything a ReSkill training run depends on.

Defaults are the paper's (appendix B): SpinningUp-style PPO at both levels, clip 0.2, policy lr
3e-4, gamma 0.99, the gate's ``C = 10k`` and ``k = 3e-4``. Each task's settings are a yaml in
``recipes/configs/reskill/``; ``recipes/overlays/reference.yaml`` holds the reference code's values
(``docs/reference_differences.md`` section 6) as an overlay.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from reskill_rl.training.config import PPOConfig, RecipeConfig, checked_dataclass

RESIDUAL_INIT_LOG_STD = -1.6
"""The residual starts at std 0.2, not the reference's 0.61, whose noise, once the gate is open,
wrecked the prior's pushes on Slippery Push (docs/agent.md, "Defaults")."""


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
    COUNTS = (*RecipeConfig.COUNTS, "workers", "skills_per_batch")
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
            self.hl = checked_dataclass(PPOConfig, self.hl, "hl")
        if isinstance(self.ll, dict):  # a partial section keeps the residual's defaults (its std), not PPOConfig's
            self.ll = checked_dataclass(PPOConfig, {**asdict(residual_ppo()), **self.ll}, "ll")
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
