"""``SkillTransform``: run skills on any TorchRL env, one skill per outer step.

Appended to a TorchRL env whose observation holds the skill model's state (``state_key``, the
``"state"`` of :func:`reskill_rl.envs.make_env` by default), it makes the env's action the
high-level action ``g`` and executes one skill per outer step through its parent env, as
:class:`~reskill_rl.agent.skill_env.SkillEnv` does over gymnasium envs (module docstring there):

1. ``_inv_call`` (the action path): ``z = prior^-1(g, s_0)`` (the skill model's
   ``prior_inverse_module``; ``z = g`` without the prior),
   ``a'_0 = decoder(z, s_0)``, the residual's ``delta_0``; the parent's action becomes
   ``clip(a'_0 + w * delta_0, -1, 1)`` and the wrapped env takes inner step 0;
2. ``_step``: inner steps ``1 .. H-1`` through ``parent.step`` (every transform before this one
   runs on every inner step: ``StepCounter`` counts env steps, ``RewardSum`` sums them), until
   the episode ends; in a batched parent, sub-envs whose episode ended are skipped through
   TorchRL's ``"_step"`` mask, the way :class:`~torchrl.envs.transforms.MultiAction` does;
3. the outer ``"next"``: the parent's last observation with ``reward`` the skill's summed reward,
   ``done``/``terminated``/``truncated`` OR-ed over the skill, ``is_success`` at its last step,
   ``sim_unstable`` OR-ed, ``skill_len [*B, 1]`` and ``inner``, a TensorDict of batch
   ``[*B, H]`` with exactly the keys, shapes and masks of :class:`SkillEnv`'s, so
   :func:`~reskill_rl.training.reskill.high_level_batch`, :func:`~reskill_rl.training.reskill.low_level_batch`
   and both PPO losses work unchanged.

On the same seeds and actions it gives the same inner actions, rewards and done flags as
``SkillEnv`` on a registered task (tested).

Cost: every inner step is a full TorchRL step of the parent (its ``inv`` and ``_step``
transforms, spec-shaped TensorDicts, ``step_mdp``), where ``SkillEnv`` steps gymnasium with
numpy arrays and writes one TensorDict per skill. ``reskill bench`` (stage ``skill_env``, row
``skill_env[skill_transform]``) measures both on one env: on this project's 2-core machine the
transform ran 448 env steps/s against ``SkillEnv``'s 674 (ratio 0.65; 917 for ``SkillEnv`` with 8
envs), ``docs/skills_anywhere.md``. Use it for envs that are not gymnasium envs, or whose state
needs TorchRL transforms; use ``SkillEnv`` for gymnasium envs.

Collectors: like ``SkillEnv``, the transform runs the residual of the registered collector's
policy (:func:`~reskill_rl.agent.policy.collector_residual`, a
:class:`~reskill_rl.agent.policy.ReSkillPolicy`'s) when
there is one, so ``update_policy_weights_()`` reaches it in every worker of a
``MultiSyncCollector``. Inside a ``ParallelEnv`` no collector is registered (TorchRL does not
pass it to the env workers), and the transform's own residual runs unsynced: put the
transform outside the ``ParallelEnv`` (``TransformedEnv(ParallelEnv(...), SkillTransform(...))``)
or use collector workers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import Transform, TransformedEnv
from torchrl.envs.utils import ExplorationType, exploration_type

from reskill_rl import keys
from reskill_rl.agent.networks import ResidualPolicy
from reskill_rl.agent.policy import collector_residual
from reskill_rl.envs import make_env
from reskill_rl.modules import SkillModel, check_state_size

_DETERMINISTIC = (ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN)


@dataclass
class _Skill:
    """A skill in execution, between ``_inv_call`` (inner step 0) and ``_step`` (the rest).

    Lists hold one tensor per inner step: ``states``/``decodeds`` ``s_t``/``a'_t`` ``[*B, S]``/``[*B, A]``
    (one more entry than steps taken: the last is the next state's), ``actions``, ``deltas``
    ``[*B, A]``, ``log_probs [*B]``.
    """

    z: torch.Tensor
    residual: ResidualPolicy | None
    weight: float
    deterministic: bool
    noise: torch.Tensor | None
    states: list[torch.Tensor]
    decodeds: list[torch.Tensor]
    actions: list[torch.Tensor] = field(default_factory=list)
    deltas: list[torch.Tensor] = field(default_factory=list)
    log_probs: list[torch.Tensor] = field(default_factory=list)


class SkillTransform(Transform):
    """Turns a step-rate TorchRL env into a skill env: action ``g [*B, Z]``, one skill per step.

    Args:
        skill_model: a trained :class:`~reskill_rl.modules.SkillModel`; it is put in eval mode
            and frozen. Its ``state_dim`` must be the size of the parent's ``state_key`` entry
            (checked when the env's specs are built, e.g. at the first ``reset``).
        residual: the low-level policy; ``None`` executes the decoded actions unchanged. A
            collector policy's ``residual`` takes its place when the env is registered with a
            collector (module docstring).
        state_key: the parent's observation entry that holds the skill model's state ``[*B, S]``.
        use_prior: ``False`` takes ``g`` as the skill latent ``z`` itself (no flow).

    The parent must have one action entry ``[*B, A]`` (``A`` the skill model's action size),
    root ``done``/``terminated`` entries ``[*B, 1]`` (``truncated`` optional) and may have
    ``is_success``/``sim_unstable`` (read as bool, any shape of ``*B`` elements).

    Example:
        >>> env = make_env("reskill/SlipperyPush-v0", seed=0).append_transform(SkillTransform(model, residual))
        >>> rollout = env.rollout(5)          # [5] skills; rollout["next", "inner"]: [5, 10]
    """

    def __init__(
        self,
        skill_model: SkillModel,
        residual: ResidualPolicy | None = None,
        *,
        state_key: str = keys.STATE,
        use_prior: bool = True,
    ) -> None:
        super().__init__()
        self.skill_model = skill_model.eval().requires_grad_(False)
        self.prior_inverse = skill_model.prior_inverse_module(state_key=state_key)  # (g, state) -> z
        self._own_residual = residual
        self.state_key = state_key
        self.use_prior = bool(use_prior)
        self.horizon = int(skill_model.horizon)
        self._pending: _Skill | None = None
        self._templates: dict[torch.Size, TensorDictBase] = {}

    # -- the residual in use -------------------------------------------------------------------
    @property
    def residual(self) -> ResidualPolicy | None:
        """The collector policy's ``residual`` when registered with one, else the constructor's."""
        container = self.container
        residual = collector_residual(container.collector if container is not None else None)
        return residual if residual is not None else self._own_residual

    # -- specs ---------------------------------------------------------------------------------
    def _inner_spec(self, batch: torch.Size, device) -> Composite:
        """The ``inner`` spec, batch ``[*batch, H]`` (the keys of :class:`SkillEnv`)."""
        m, shape = self.skill_model, (*batch, self.horizon)
        s, z, a = int(m.state_dim), int(m.z_dim), int(m.action_dim)
        return Composite(
            {
                keys.STATE: Unbounded((*shape, s), device=device),
                keys.NEXT_STATE: Unbounded((*shape, s), device=device),
                keys.SKILL_Z: Unbounded((*shape, z), device=device),
                keys.DECODED_ACTION: Bounded(-1.0, 1.0, (*shape, a), device=device),
                keys.NEXT_DECODED_ACTION: Bounded(-1.0, 1.0, (*shape, a), device=device),
                keys.RESIDUAL: Unbounded((*shape, a), device=device),
                keys.RESIDUAL_LOG_PROB: Unbounded(shape, device=device),
                keys.RESIDUAL_WEIGHT: Unbounded((*shape, 1), device=device),
                keys.ACTION: Bounded(-1.0, 1.0, (*shape, a), device=device),
                "reward": Unbounded((*shape, 1), device=device),
                **{
                    key: _flag((*shape, 1), device)
                    for key in (keys.VALID, "done", "terminated", "truncated", keys.SUCCESS)
                },
            },
            shape=shape,
            device=device,
        )

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        state = observation_spec.get(self.state_key, None)
        if state is None:
            raise KeyError(
                f"SkillTransform reads the skill model's state from {self.state_key!r}, which the env's "
                f"observation does not have; it has {list(observation_spec.keys(True, True))}"
            )
        check_state_size(self.skill_model, state.shape[-1], f"the env's {self.state_key!r}")
        batch, device = observation_spec.shape, observation_spec.device
        observation_spec[keys.SKILL_LEN] = Unbounded((*batch, 1), device=device)
        observation_spec[keys.SUCCESS] = _flag((*batch, 1), device)
        observation_spec[keys.UNSTABLE] = _flag((*batch, 1), device)
        observation_spec[keys.INNER] = self._inner_spec(batch, device)
        return observation_spec

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        action_spec = input_spec["full_action_spec"]
        leaves = list(action_spec.keys(True, True))
        if len(leaves) != 1 or action_spec[leaves[0]].shape[-1] != self.skill_model.action_dim:
            raise ValueError(
                f"SkillTransform needs an env with one action entry of size {self.skill_model.action_dim} "
                f"(the skill model's), got {action_spec}"
            )
        batch, device = action_spec.shape, action_spec.device
        input_spec["full_action_spec"] = Composite(
            {keys.HL_ACTION: Unbounded((*batch, int(self.skill_model.z_dim)), device=device)},
            shape=batch,
            device=device,
        )
        return input_spec

    # -- reset and step ------------------------------------------------------------------------
    def _template(self, batch: torch.Size, device) -> TensorDictBase:
        """Zero ``skill_len``, ``is_success``, ``sim_unstable`` and ``inner`` of batch ``batch``, to clone
        (``Composite.zero()`` costs about 7 clones)."""
        if batch not in self._templates:
            spec = Composite(
                {
                    keys.SKILL_LEN: Unbounded((*batch, 1), device=device),
                    keys.SUCCESS: _flag((*batch, 1), device),
                    keys.UNSTABLE: _flag((*batch, 1), device),
                    keys.INNER: self._inner_spec(batch, device),
                },
                shape=batch,
                device=device,
            )
            self._templates[batch] = spec.zero()
        return self._templates[batch]

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset.update(self._template(tensordict_reset.batch_size, tensordict_reset.device).clone())

    @torch.no_grad()
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        g, state = tensordict.get(keys.HL_ACTION), tensordict.get(self.state_key)
        z_dim = int(self.skill_model.z_dim)
        if g.shape != (*tensordict.batch_size, z_dim) or not g.is_floating_point():
            raise ValueError(
                f"SkillTransform expects {keys.HL_ACTION!r} of shape {(*tensordict.batch_size, z_dim)} and a "
                f"float dtype, got shape {tuple(g.shape)} of {g.dtype}"
            )
        if not torch.isfinite(g).all():
            raise ValueError(f"SkillTransform got a non-finite {keys.HL_ACTION!r} (NaN or inf): the policy diverged")
        residual = self.residual
        if self.use_prior:
            prior_in = TensorDict({keys.HL_ACTION: g.float()}, batch_size=tensordict.batch_size)
            z = self.prior_inverse(prior_in.set(self.state_key, state)).get(keys.SKILL_Z)
        else:
            z = g.float()
        skill = _Skill(
            z=z,
            residual=residual,
            weight=residual.gate.weight() if residual is not None else 0.0,
            deterministic=exploration_type() in _DETERMINISTIC,
            noise=None,
            states=[state],
            decodeds=[self.skill_model.decoder(z, state)],
        )
        self._pending = skill
        return tensordict.set(self.parent.action_key, self._act(skill))

    def _act(self, skill: _Skill) -> torch.Tensor:
        """The action ``[*B, A]`` at the skill's latest state; records it (and the residual's draw)."""
        state, decoded = skill.states[-1], skill.decodeds[-1]
        if skill.residual is None:
            action = decoded
        else:
            action, delta, log_prob, skill.noise = skill.residual.act(
                state, skill.z, decoded, skill.weight, skill.deterministic, skill.noise
            )
            skill.deltas.append(delta)
            skill.log_probs.append(log_prob)
        skill.actions.append(action)
        return action

    @torch.no_grad()
    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        skill, self._pending = self._pending, None
        if skill is None:
            raise RuntimeError("SkillTransform._step without a skill: step the env through env.step, not its base env")
        parent, batch, device = self.parent, next_tensordict.batch_size, next_tensordict.device
        decoder = self.skill_model.decoder
        alive = torch.ones(batch, dtype=torch.bool, device=device)
        unstable = torch.zeros((*batch, 1), dtype=torch.bool, device=device)
        rewards, flags, valids = [], [], []  # per step: [*B, 1], [*B, 3] (terminated, truncated, success), [*B, 1]
        td, nxt = tensordict, next_tensordict
        for t in range(self.horizon):
            valid = alive.unsqueeze(-1)
            state = torch.where(valid, nxt.get(self.state_key), skill.states[-1])  # skipped sub-envs keep theirs
            terminated = _read_flag(nxt, "terminated", batch) & valid
            truncated = _read_flag(nxt, "truncated", batch) & valid
            rewards.append(torch.where(valid, nxt.get(parent.reward_key), 0.0))
            flags.append(torch.cat([terminated, truncated, _read_flag(nxt, keys.SUCCESS, batch) & valid], -1))
            valids.append(valid)
            unstable |= _read_flag(nxt, keys.UNSTABLE, batch) & valid
            skill.states.append(state)
            skill.decodeds.append(decoder(skill.z, state))
            alive = alive & ~(terminated | truncated).squeeze(-1)
            if t == self.horizon - 1 or not alive.any():
                break
            td = parent.step_mdp(td.clone(False).set("next", nxt))
            td.set(parent.action_key, self._act(skill))
            if not alive.all():
                td.set("_step", alive)
            nxt = parent.step(td).get("next")
        return self._write(nxt, skill, rewards, flags, valids, unstable)

    def _write(self, nxt: TensorDictBase, skill: _Skill, rewards, flags, valids, unstable) -> TensorDictBase:
        """The outer ``"next"``: ``nxt`` (the parent's last) with the skill's reward, flags and ``inner``."""
        batch, dim, taken = nxt.batch_size, nxt.batch_dims, len(valids)
        out = self._template(batch, nxt.device).clone()
        inner = out.get(keys.INNER)

        def put(key, steps):  # write a stack of ``taken`` steps [*B, taken, ...] into inner[key]
            inner.get(key).narrow(dim, 0, taken).copy_(torch.stack(steps, dim))

        states, decodeds = skill.states, skill.decodeds
        put(keys.STATE, states[:-1])
        put(keys.NEXT_STATE, states[1:])
        put(keys.DECODED_ACTION, decodeds[:-1])
        put(keys.NEXT_DECODED_ACTION, decodeds[1:])
        put(keys.ACTION, skill.actions)
        if skill.residual is not None:
            put(keys.RESIDUAL, skill.deltas)
            put(keys.RESIDUAL_LOG_PROB, skill.log_probs)
        inner.get(keys.SKILL_Z).copy_(skill.z.unsqueeze(dim).expand_as(inner.get(keys.SKILL_Z)))
        inner.get(keys.RESIDUAL_WEIGHT).fill_(skill.weight)
        put("reward", rewards)
        flag, valid = torch.stack(flags, dim), torch.stack(valids, dim)  # [*B, taken, 3], [*B, taken, 1]
        put(keys.VALID, valids)
        put("terminated", [f[..., 0:1] for f in flags])
        put("truncated", [f[..., 1:2] for f in flags])
        put(keys.SUCCESS, [f[..., 2:3] for f in flags])
        done = inner.get("done")
        done.fill_(True)  # steps never taken
        done.narrow(dim, 0, taken).copy_(flag[..., 0:1] | flag[..., 1:2] | ~valid)

        last = (valid.sum(dim, keepdim=True) - 1).squeeze(-1)  # [*B, 1]: each sub-env's last step
        ended = flag.any(dim)  # [*B, 3]: OR over the skill (no valid step follows an episode's end)
        nxt.set(self.state_key, states[-1])
        nxt.set(self.parent.reward_key, torch.stack(rewards, dim).sum(dim))
        nxt.set("terminated", ended[..., 0:1])
        nxt.set("truncated", ended[..., 1:2])
        nxt.set("done", ended[..., 0:1] | ended[..., 1:2])
        nxt.set(keys.SUCCESS, flag[..., 2].gather(dim, last))
        nxt.set(keys.UNSTABLE, unstable)
        nxt.set(keys.SKILL_LEN, valid.sum(dim).float())
        nxt.set(keys.INNER, inner)
        return nxt

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("SkillTransform executes skills in its parent env; it has no offline (forward) use")


def _flag(shape, device) -> Categorical:
    return Categorical(2, shape=shape, dtype=torch.bool, device=device)


def _read_flag(tensordict: TensorDictBase, key: str, batch: torch.Size) -> torch.Tensor:
    """``tensordict[key]`` as bool ``[*batch, 1]``; False where the env does not write it."""
    value = tensordict.get(key, None)
    if value is None:
        return torch.zeros((*batch, 1), dtype=torch.bool, device=tensordict.device)
    return value.reshape(*batch, 1).bool()


def skill_transform_env(
    env_id: str,
    skill_model: SkillModel,
    residual: ResidualPolicy | None = None,
    *,
    seed: int | None = None,
    use_prior: bool = True,
    **overrides: Any,
) -> TransformedEnv:
    """:func:`reskill_rl.envs.make_env` with a :class:`SkillTransform` appended: a registered task's
    skill env on the general path (``overrides`` as for ``make_env``). A module-level function, so
    ``functools.partial(skill_transform_env, ...)`` can be a collector worker's env factory."""
    return make_env(env_id, seed=seed, **overrides).append_transform(
        SkillTransform(skill_model, residual, use_prior=use_prior)
    )
