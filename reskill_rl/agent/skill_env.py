"""``SkillEnv``: a TorchRL env whose action picks a skill, which runs for ``H`` env steps.

Why an ``EnvBase`` over gymnasium envs rather than a ``Transform`` looping ``parent.step``: a
TorchRL step round trip (TensorDict build, spec checks, ``step_mdp``) costs about as much as a
Fetch simulator step, and a skill makes ``H`` of them. Here the inner loop is plain tensors and
numpy, batched over the ``num_envs`` gymnasium envs the env holds (one decoder and one residual
pass per inner step for all of them), and one TensorDict is written per skill. TorchRL sees an
ordinary batched env: collectors, ``rollout`` and ``check_env_specs`` work unchanged. Between
simulator steps the decoder and the residual run as their numpy kernels (``numpy_kernel()``;
:mod:`reskill_rl.modules.numpy_kernels` says why numpy) into numpy buffers preallocated for the skill.
That ``Transform``, for any TorchRL env, is :class:`~reskill_rl.agent.skill_transform.SkillTransform`
(the general path; it writes the same transitions at about two thirds of this env's rate).

One outer step, per sub-env (appendix A.0.2, B; Eq. 4):

1. ``z = prior.inverse(g, s_0)`` at the skill's first state (``z = g`` without the prior);
2. for ``t < H``: ``a'_t = decoder(z, s_t)``; ``delta_t ~ pi_LL(s_t, z, a'_t)`` (its noise
   correlated over the skill's steps if the residual says so, ``ResidualPolicy.next_noise``);
   execute ``clip(a'_t + w * delta_t, -1, 1)``; stop early when the episode ends;
3. return the summed reward, the last state, done flags, ``skill_len`` and the inner steps.

Outer keys (batch ``[N]``): in ``"g" [Z]``; out ``"state" [S]``, ``"reward" [1]``,
``"done"``/``"terminated"``/``"truncated"`` ``[1]``, ``"is_success" [1]`` (at the skill's last
step), ``"episode_reward" [1]``, ``"skill_len" [1]``, ``"sim_unstable" [1]`` (the episode was
truncated by a simulator blow-up inside the skill, :data:`reskill_rl.keys.UNSTABLE`) and ``"inner"``,
a TensorDict of batch ``[N, H]`` holding per inner step ``state``, ``next_state`` ``[S]``, ``z [Z]``,
``decoded_action``, ``next_decoded_action``, ``residual``, ``action`` ``[A]``,
``residual_log_prob []``, ``residual_weight``, ``reward`` ``[1]`` and ``done``,
``terminated``, ``truncated``, ``is_success``, ``valid`` (bool ``[1]``). Rows after an episode
ended inside a skill have ``valid = False``, zero reward and ``done = True``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, exploration_type

from reskill_rl import keys
from reskill_rl.agent.networks import ResidualPolicy
from reskill_rl.agent.policy import collector_residual
from reskill_rl.envs.params import HORIZON, resolve
from reskill_rl.envs.registration import TASKS, env_class, register_envs
from reskill_rl.modules import SkillModel, check_state_size

_DETERMINISTIC = (ExplorationType.DETERMINISTIC, ExplorationType.MODE, ExplorationType.MEAN)
_BOOL_KEYS = (keys.VALID, "done", "terminated", "truncated", keys.SUCCESS)


class SkillEnv(EnvBase):
    """``num_envs`` copies of a gymnasium env (a reskill task by default), stepped one skill at a time.

    Args:
        env: a registered task id, e.g. ``"reskill/SlipperyPush-v0"``; or any gymnasium env id
            (``gymnasium.make(env, **overrides)``), or a factory called as ``gymnasium.make``
            would be (``env(**overrides)``, plus ``render_mode``/``width``/``height`` when recording
            frames) that returns a gymnasium env.
        skill_model: a trained :class:`~reskill_rl.modules.SkillModel` of the env's state size;
            it is put in eval mode and frozen.
        residual: the low-level policy; ``None`` executes the decoded actions unchanged. When the
            env is registered with a collector whose policy has a ``residual`` attribute (see
            :class:`~reskill_rl.agent.policy.ReSkillPolicy`), that one is used, so a worker
            always runs the weights the collector last synced. ``w`` is read from its
            :class:`~reskill_rl.agent.gate.ResidualGate` once per skill.
        state_fn: the skill model's state ``[S]`` (float32 numpy) from a gymnasium observation;
            default :func:`flat_state`, this project's layout (``observation`` then
            ``desired_goal``, :mod:`reskill_rl.envs.layout`). Its size is checked against the
            skill model's on an observation sampled from the env's observation space.
        num_envs: sub-envs, stepped in turn in this process; decoder and residual run batched.
        use_prior: ``False`` takes the action ``g`` as the skill latent ``z`` itself, without the
            flow (the "ReSkill, no prior" ablation: the high level explores the latent space).
        seed: sub-env ``i`` is reset with ``seed + i`` the first time, then draws from its own RNG.
        record_frames: render sub-env 0 after every inner step into :attr:`frames` (uint8
            ``[frame_size, frame_size, 3]``).
        **overrides: ``horizon`` (the episode length: gymnasium's ``max_episode_steps``) and, for a
            registered task, its parameters, as for :func:`reskill_rl.envs.make_env`; for other
            envs, keyword arguments of ``gymnasium.make`` or of the factory.

    Raises:
        ValueError: the state ``state_fn`` gives or the env's action is not of the skill model's
            size (the message names both sizes), or a task parameter is out of its range.

    :attr:`episode_steps` is the episode length (``None`` when the env declares none).
    """

    def __init__(
        self,
        env: str | Callable[..., gym.Env],
        skill_model: SkillModel,
        residual: ResidualPolicy | None = None,
        *,
        state_fn: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None,
        num_envs: int = 1,
        use_prior: bool = True,
        seed: int | None = None,
        record_frames: bool = False,
        frame_size: int = 480,
        **overrides: Any,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        register_envs()
        name = env if isinstance(env, str) else getattr(env, "__name__", repr(env))
        horizon = overrides.pop("horizon", None)
        if horizon is not None:
            horizon = HORIZON.validate("horizon", horizon)
        task = env_class(env) if isinstance(env, str) and env in TASKS else None
        if task is not None:
            horizon = TASKS[env].horizon if horizon is None else horizon
            resolve(task.params, overrides, env)
        if horizon is not None:
            overrides["max_episode_steps"] = horizon
        self._state_fn = flat_state if state_fn is None else state_fn
        source = name if state_fn is None else f"{name} through {getattr(state_fn, '__name__', 'its state_fn')}"
        if task is not None and state_fn is None:  # known before any env is made
            check_state_size(skill_model, task.layout.state_dim, source)
        render = dict(render_mode="rgb_array", width=frame_size, height=frame_size) if record_frames else {}
        if isinstance(env, str):
            self.envs = [gym.make(env, disable_env_checker=True, **render, **overrides) for _ in range(num_envs)]
        else:
            self.envs = [env(**render, **overrides) for _ in range(num_envs)]
        state_dim = len(np.asarray(self._state_fn(self.envs[0].observation_space.sample())).reshape(-1))
        check_state_size(skill_model, state_dim, source)
        action_shape = tuple(getattr(self.envs[0].action_space, "shape", None) or ())
        if action_shape != (int(skill_model.action_dim),):
            raise ValueError(
                f"skill model decodes actions of size {skill_model.action_dim}, but {name} takes actions "
                f"of shape {action_shape}"
            )
        spec = self.envs[0].spec
        self.env_id, self.num_envs = name, num_envs
        self.episode_steps = horizon if horizon is not None else getattr(spec, "max_episode_steps", None)
        self.skill_model = skill_model.eval().requires_grad_(False)
        self._decoder = self.skill_model.decoder.numpy_kernel()  # the frozen decoder's weights, copied now
        self.horizon = int(skill_model.horizon)
        self.state_dim, self.z_dim, self.action_dim = state_dim, skill_model.z_dim, skill_model.action_dim
        self._own_residual = residual
        self.use_prior = bool(use_prior)
        self.record_frames = record_frames
        self.frames: list[np.ndarray] = []
        self.env_steps = 0
        """Inner env steps taken by this env since it was made (all sub-envs)."""
        self._seed = seed
        self._seeded = np.zeros(num_envs, dtype=bool)
        self._state = torch.zeros(num_envs, self.state_dim)
        self._episode_reward = torch.zeros(num_envs, 1)
        self._make_specs()

    # -- specs ---------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        n, h, s, z, a = self.num_envs, self.horizon, self.state_dim, self.z_dim, self.action_dim
        flag = lambda *shape: Categorical(2, shape=shape, dtype=torch.bool)  # noqa: E731
        inner = Composite(
            {
                keys.STATE: Unbounded((n, h, s)),
                keys.NEXT_STATE: Unbounded((n, h, s)),
                keys.SKILL_Z: Unbounded((n, h, z)),
                keys.DECODED_ACTION: Bounded(-1.0, 1.0, (n, h, a)),
                keys.NEXT_DECODED_ACTION: Bounded(-1.0, 1.0, (n, h, a)),
                keys.RESIDUAL: Unbounded((n, h, a)),
                keys.RESIDUAL_LOG_PROB: Unbounded((n, h)),
                keys.RESIDUAL_WEIGHT: Unbounded((n, h, 1)),
                keys.ACTION: Bounded(-1.0, 1.0, (n, h, a)),
                "reward": Unbounded((n, h, 1)),
                **{key: flag(n, h, 1) for key in _BOOL_KEYS},
            },
            shape=(n, h),
        )
        self.observation_spec = Composite(
            {
                keys.STATE: Unbounded((n, s)),
                keys.SUCCESS: flag(n, 1),
                keys.EPISODE_REWARD: Unbounded((n, 1)),
                keys.SKILL_LEN: Unbounded((n, 1)),
                keys.UNSTABLE: flag(n, 1),
                keys.INNER: inner,
            },
            shape=(n,),
        )
        self.action_spec = Composite({keys.HL_ACTION: Unbounded((n, z))}, shape=(n,))
        self.reward_spec = Composite({"reward": Unbounded((n, 1))}, shape=(n,))
        self.done_spec = Composite({key: flag(n, 1) for key in ("done", "terminated", "truncated")}, shape=(n,))
        # zero-filled outputs to clone: Composite.zero() is ~7x slower than a clone (tensordict 0.14
        # probes for pandas once per field)
        self._reset_template = self.observation_spec.zero().update(self.done_spec.zero())

    # -- the residual in use -------------------------------------------------------------------
    @property
    def residual(self) -> ResidualPolicy | None:
        """The collector policy's ``residual`` when registered with one, else the constructor's."""
        residual = collector_residual(self.collector)
        return residual if residual is not None else self._own_residual

    # -- EnvBase -------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        self._seed = seed
        self._seeded[:] = False

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        which = range(self.num_envs) if mask is None else mask.reshape(-1).nonzero().flatten().tolist()
        for i in which:
            seed = None
            if not self._seeded[i] and self._seed is not None:
                seed = int(self._seed) + i
            self._seeded[i] = True
            obs, _ = self.envs[i].reset(seed=seed)
            self._state[i] = torch.from_numpy(self._state_fn(obs))
            self._episode_reward[i] = 0.0
            if i == 0 and self.record_frames:
                self.frames.append(self.envs[0].render())
        out = self._reset_template.clone()
        out.set(keys.STATE, self._state.clone())
        out.set(keys.EPISODE_REWARD, self._episode_reward.clone())
        return out

    @torch.no_grad()
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        g = tensordict.get(keys.HL_ACTION)
        if g.shape != (self.num_envs, self.z_dim) or not g.is_floating_point():
            raise ValueError(
                f"SkillEnv expects {keys.HL_ACTION!r} of shape {(self.num_envs, self.z_dim)} and a float dtype, "
                f"got shape {tuple(g.shape)} of {g.dtype}"
            )
        if not torch.isfinite(g).all():
            raise ValueError(
                f"SkillEnv got a non-finite {keys.HL_ACTION!r} (NaN or inf) for sub-envs "
                f"{(~torch.isfinite(g)).any(-1).nonzero().flatten().tolist()}: the policy diverged"
            )
        n, h = self.num_envs, self.horizon
        residual = self.residual
        kernel = residual.numpy_kernel() if residual is not None else None  # views of its weights now
        deterministic = exploration_type() in _DETERMINISTIC
        weight = residual.gate.weight() if residual is not None else 0.0

        z = self.skill_model.prior.inverse(g.float(), self._state) if self.use_prior else g.float()
        z_np = np.ascontiguousarray(z.numpy())
        # the skill's inner steps, in numpy buffers written in place (modules/numpy_kernels.py says why numpy):
        # states[:, t] / decoded[:, t] are s_t / a'_t; step t's next state is states[:, t + 1]. A sub-env
        # whose episode ended keeps its last state (and its decoder and residual outputs) to the skill's end.
        states = np.zeros((n, h + 1, self.state_dim), dtype=np.float32)
        decoded = np.zeros((n, h + 1, self.action_dim), dtype=np.float32)
        actions, deltas = (
            np.zeros((n, h, self.action_dim), dtype=np.float32),
            np.zeros((n, h, self.action_dim), dtype=np.float32),
        )
        log_probs, rewards = np.zeros((n, h), dtype=np.float32), np.zeros((n, h), dtype=np.float32)
        flags = np.zeros((n, h, 3), dtype=bool)  # terminated, truncated, success
        valid = np.zeros((n, h), dtype=bool)
        states[:, 0] = self._state.numpy()
        decoded[:, 0] = self._decoder(z_np, states[:, 0])
        alive = np.ones(n, dtype=bool)
        unstable = np.zeros(n, dtype=bool)
        noise = None
        taken = 0  # inner steps taken by the longest-living sub-env
        for t in range(h):
            taken = t + 1
            if kernel is not None:
                actions[:, t], deltas[:, t], log_probs[:, t], noise = kernel.act(
                    states[:, t], z_np, decoded[:, t], weight, deterministic, noise
                )
            else:
                actions[:, t] = decoded[:, t]
            states[:, t + 1] = states[:, t]
            for i in np.flatnonzero(alive):
                obs, reward, terminated, truncated, info = self.envs[i].step(actions[i, t])
                states[i, t + 1] = self._state_fn(obs)
                rewards[i, t] = reward
                flags[i, t] = terminated, truncated, bool(info.get(keys.SUCCESS, False))
                unstable[i] |= bool(info.get(keys.UNSTABLE, False))
                if i == 0 and self.record_frames:
                    self.frames.append(self.envs[0].render())
            decoded[:, t + 1] = self._decoder(z_np, states[:, t + 1])
            valid[:, t] = alive
            self.env_steps += int(alive.sum())
            alive &= ~(flags[:, t, 0] | flags[:, t, 1])
            if not alive.any():
                break

        def steps(buffer: np.ndarray, first: int) -> torch.Tensor:  # [n, h, ...] from index `first`, zero after `taken`
            out = buffer[:, first : first + h].copy()
            out[:, taken:] = 0
            return torch.from_numpy(out)

        done = flags[..., 0] | flags[..., 1] | ~valid
        done[:, taken:] = True  # steps never taken (every sub-env ended early)
        flag = lambda array: torch.from_numpy(array).unsqueeze(-1)  # noqa: E731
        inner = TensorDict(
            {
                keys.STATE: steps(states, 0),
                keys.NEXT_STATE: steps(states, 1),
                keys.SKILL_Z: z.unsqueeze(1).repeat(1, h, 1),
                keys.DECODED_ACTION: steps(decoded, 0),
                keys.NEXT_DECODED_ACTION: steps(decoded, 1),
                keys.RESIDUAL: torch.from_numpy(deltas),
                keys.RESIDUAL_LOG_PROB: torch.from_numpy(log_probs),
                keys.RESIDUAL_WEIGHT: torch.full((n, h, 1), weight),
                keys.ACTION: torch.from_numpy(actions),
                "reward": flag(rewards),
                keys.VALID: flag(valid),
                "done": flag(done),
                "terminated": flag(flags[..., 0].copy()),
                "truncated": flag(flags[..., 1].copy()),
                keys.SUCCESS: flag(flags[..., 2].copy()),
            },
            batch_size=(n, h),
        )

        reward = torch.from_numpy(rewards.sum(1, keepdims=True))
        self._state = torch.from_numpy(states[:, taken].copy())
        self._episode_reward += reward
        length = valid.sum(1)
        last = flags[np.arange(n), length - 1]  # each sub-env's last inner step
        out = TensorDict(
            {
                keys.STATE: self._state.clone(),
                "reward": reward,
                "done": flag(last[:, 0] | last[:, 1]),
                "terminated": flag(last[:, 0].copy()),
                "truncated": flag(last[:, 1].copy()),
                keys.SUCCESS: flag(last[:, 2].copy()),
                keys.EPISODE_REWARD: self._episode_reward.clone(),
                keys.SKILL_LEN: torch.from_numpy(length.astype(np.float32)).unsqueeze(-1),
                keys.UNSTABLE: flag(unstable),
                keys.INNER: inner,
            },
            batch_size=self.batch_size,
        )
        return out

    def close(self, *, raise_if_closed: bool = True) -> None:
        for env in getattr(self, "envs", []):
            env.close()
        super().close(raise_if_closed=raise_if_closed)


def flat_state(obs: dict[str, np.ndarray]) -> np.ndarray:
    """``observation`` followed by ``desired_goal``, float32 ``[S]`` (the layout of ``make_env``)."""
    return np.concatenate([obs[keys.OBSERVATION], obs[keys.DESIRED_GOAL]]).astype(np.float32)
