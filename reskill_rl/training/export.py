"""``reskill export``: a trained ReSkill policy as one ``torch.export`` program (``docs/deploy.md``).

The program is one control step of the policy that :class:`~reskill_rl.agent.skill_env.SkillEnv`
runs, for ``B`` envs at once: where ``step_in_skill == 0`` the high level's ``g`` (its mean, or
``loc + scale * g_noise``) goes through the flow prior's inverse to a new ``z = f^-1(g, s)`` (``z =
g`` for the no-prior ablation); then the closed-loop decoder gives ``a'_t = decoder(z, s_t)`` and
the residual ``delta_t`` (its mean, or ``loc + scale * residual_noise``), and the action is
``clip(a'_t + w * delta_t, -1, 1)`` with the gate's weight ``w`` at the checkpoint's env steps
baked in (no residual network at all when ``w = 0``, the no-residual ablation). The state
normalisers are buffers of the program. The file format and its reader are
:mod:`reskill_rl.deploy.program`; the skill clock is the caller's (:class:`reskill_rl.deploy.Controller`).

SPiRL's and the flat baselines' policies are other programs (a squashed latent and no residual,
or one network over the state) built by their recipes: not exported here.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from torch import Tensor, nn

from reskill_rl.agent.networks import GaussianHead, gated_action
from reskill_rl.deploy.program import (
    FORMAT,
    FORMAT_VERSION,
    METADATA_FILE,
    SIGNATURE,
    STOCHASTIC_SIGNATURE,
)
from reskill_rl.envs.params import HORIZON, resolve
from reskill_rl.envs.registration import env_class, task_named
from reskill_rl.files import write_atomic
from reskill_rl.modules import SkillModel
from reskill_rl.modules.flows import ConditionalRealNVP
from reskill_rl.modules.skill_vae import SkillDecoder
from reskill_rl.training.reskill import Agent, load_agent
from reskill_rl.training.reskill_config import ReSkillConfig
from reskill_rl.training.runs import CONFIG

__all__ = ["ExportablePolicy", "export_run", "policy_module", "program_metadata", "task_env", "to_program"]


def _frozen(module: nn.Module) -> nn.Module:
    """A copy of ``module`` in eval mode (BatchNorm at its running statistics) without gradients."""
    return copy.deepcopy(module).eval().requires_grad_(False)


class ExportablePolicy(nn.Module):
    """``(state [B, S], step_in_skill [B], z [B, Z][, g_noise [B, Z], residual_noise [B, A]]) ->
    (action [B, A], z [B, Z])``: the module ``torch.export`` traces (the module docstring says
    what it computes). It holds copies of the pieces, so exporting leaves the agent as it was.

    Args:
        high_level: the high level's :class:`~reskill_rl.agent.networks.GaussianHead`, ``state ->
            (loc, scale)`` of ``g``.
        prior: the flow whose inverse maps ``g`` to ``z``; ``None``: ``z = g``.
        decoder: the skill decoder (its step form).
        residual: the residual's head, ``(state, z, a') -> (loc, scale)`` of ``delta``; ``None``: no residual.
        residual_weight: the gate's ``w``.
    """

    def __init__(
        self,
        high_level: GaussianHead,
        prior: ConditionalRealNVP | None,
        decoder: SkillDecoder,
        residual: GaussianHead | None,
        residual_weight: float,
    ) -> None:
        super().__init__()
        self.high_level, self.decoder = _frozen(high_level), _frozen(decoder)
        self.prior = None if prior is None else _frozen(prior)
        self.residual = None if residual is None else _frozen(residual)
        self.residual_weight = float(residual_weight)

    def forward(
        self,
        state: Tensor,
        step_in_skill: Tensor,
        z: Tensor,
        g_noise: Tensor | None = None,
        residual_noise: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        fresh = step_in_skill == 0
        operands = (state, z) if g_noise is None else (state, z, g_noise)
        # the high level and the flow run only in a step where some skill starts (torch.cond), for every row
        new = torch.cond(fresh.any(), self._new_skill, self._same_skill, operands)
        z = torch.where(fresh.unsqueeze(-1), new, z)
        decoded = self.decoder(z, state)
        return self._executed(state, z, decoded, residual_noise), z

    def _new_skill(self, state: Tensor, z: Tensor, g_noise: Tensor | None = None) -> Tensor:
        """``z [B, Z]`` of a new skill in every row: ``f^-1(g, s)``, ``g`` the high level's mean or
        ``loc + scale * g_noise``; shaped as ``z`` so that both branches of the ``cond`` agree."""
        loc, scale = self.high_level(state)
        g = loc if g_noise is None else loc + scale * g_noise
        latent = g if self.prior is None else self.prior.inverse(g, state)
        return latent.reshape(z.shape)

    def _same_skill(self, state: Tensor, z: Tensor, g_noise: Tensor | None = None) -> Tensor:
        """``z`` as it came (a copy: a ``cond`` branch may not return its input)."""
        return z.clone()

    def _executed(self, state: Tensor, z: Tensor, decoded: Tensor, residual_noise: Tensor | None) -> Tensor:
        """The executed action ``clip(a' + w * delta, -1, 1) [B, A]``, ``clip(a')`` without a residual."""
        if self.residual is None:
            return decoded.clip(-1.0, 1.0)
        loc, scale = self.residual(state, z, decoded)
        delta = loc if residual_noise is None else loc + scale * residual_noise
        return gated_action(decoded, self.residual_weight, delta)


def policy_module(agent: Agent, skill_model: SkillModel, config: ReSkillConfig) -> ExportablePolicy:
    """The :class:`ExportablePolicy` of a loaded agent (:func:`~reskill_rl.training.reskill.load_agent`):
    its high level, the skill model's prior (unless the run is the no-prior ablation) and decoder,
    and its residual with the gate's weight now."""
    (high_level,) = [module for module in agent.hl_actor.modules() if isinstance(module, GaussianHead)]
    weight = agent.residual.gate.weight()
    residual = agent.residual.head if weight > 0.0 else None
    prior = skill_model.prior if config.prior else None
    return ExportablePolicy(high_level, prior, skill_model.decoder, residual, weight)


def to_program(module: ExportablePolicy, sizes: tuple[int, int, int], stochastic: bool) -> torch.export.ExportedProgram:
    """``torch.export`` of ``module`` with the batch ``B`` dynamic (1 and up), for ``sizes = (S, Z,
    A)``; ``stochastic`` adds the two noise inputs."""
    state_dim, z_dim, action_dim = sizes
    batch = torch.export.Dim("batch", min=1)
    example = [torch.zeros(2, state_dim), torch.zeros(2, dtype=torch.long), torch.zeros(2, z_dim)]
    if stochastic:
        example += [torch.zeros(2, z_dim), torch.zeros(2, action_dim)]
    with torch.no_grad():
        return torch.export.export(module, tuple(example), dynamic_shapes=tuple({0: batch} for _ in example))


def program_metadata(
    config: ReSkillConfig, skill_model: SkillModel, agent: Agent, progress: dict[str, Any], stochastic: bool
) -> dict[str, Any]:
    """The record saved with the program (:data:`reskill_rl.deploy.program.REQUIRED_KEYS`): plain JSON."""
    beta = agent.residual.noise_correlation
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "signature": STOCHASTIC_SIGNATURE if stochastic else SIGNATURE,
        "task": config.task,
        "env_id": config.env_id,
        "env": dict(config.env),
        "method": config.method,
        "env_steps": int(progress["env_steps"]),
        "state_dim": int(skill_model.state_dim),
        "z_dim": int(skill_model.z_dim),
        "action_dim": int(skill_model.action_dim),
        "skill_length": int(skill_model.horizon),
        "stochastic": bool(stochastic),
        "residual_weight": agent.residual.gate.weight(),
        "residual_noise_correlation": beta.tolist() if isinstance(beta, Tensor) else float(beta),
    }


def export_run(run_dir: str | Path, out: str | Path, stochastic: bool = False) -> tuple[Path, dict[str, Any]]:
    """Write the policy of the run folder ``run_dir``'s last checkpoint to ``out`` (atomically), a
    ``torch.export`` archive with its record; returns ``(out, record)``.

    Raises:
        FileNotFoundError: ``run_dir`` holds no ReSkill checkpoint.
        ValueError: ``run_dir`` is another algorithm's run, or ``out`` is a folder.
    """
    run_dir, out = Path(run_dir), Path(out)
    _check_reskill_run(run_dir)
    if out.is_dir():
        raise ValueError(f"--out {out} is a folder: name the program's file, e.g. {out / 'policy.pt2'}")
    agent, skill_model, config, progress = load_agent(run_dir)
    sizes = (skill_model.state_dim, skill_model.z_dim, skill_model.action_dim)
    program = to_program(policy_module(agent, skill_model, config), sizes, stochastic)
    metadata = program_metadata(config, skill_model, agent, progress, stochastic)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(out, lambda tmp: _save(tmp, program, metadata)), metadata


def _save(path: Path, program: torch.export.ExportedProgram, metadata: dict[str, Any]) -> None:
    with open(path, "wb") as file:
        torch.export.save(program, file, extra_files={METADATA_FILE: json.dumps(metadata, sort_keys=True)})


def _check_reskill_run(run_dir: Path) -> None:
    """``ValueError`` naming ``run_dir`` when its ``config.json`` is another recipe's (a folder
    without one is left to :func:`load_agent`, which names what is missing)."""
    path = run_dir / CONFIG
    if not path.is_file():
        return
    try:
        algo = json.loads(path.read_text()).get("algo", "reskill")
    except (json.JSONDecodeError, AttributeError) as error:
        raise ValueError(f"{path} is not a run's config (JSON of its settings): {error}") from error
    if algo != "reskill":
        raise ValueError(f"{run_dir} is a {algo} run: reskill export writes ReSkill policies (and its ablations') only")


def task_env(task: str, overrides: dict[str, Any]) -> gym.Env:
    """The gymnasium env of the task named ``task`` with a run's env settings ``overrides``
    (``horizon`` and task parameters, a config's ``env``), made as each sub-env of
    :class:`~reskill_rl.agent.skill_env.SkillEnv` is: so an exported policy meets the episodes
    the run folder's evaluation runs. ``ValueError``/``TypeError`` naming a bad task or setting."""
    entry = task_named(task)
    settings = dict(overrides)
    horizon = settings.pop("horizon", None)
    horizon = entry.horizon if horizon is None else HORIZON.validate("horizon", horizon)
    resolve(env_class(entry.env_id).params, settings, entry.env_id)
    return gym.make(entry.env_id, disable_env_checker=True, max_episode_steps=horizon, **settings)
