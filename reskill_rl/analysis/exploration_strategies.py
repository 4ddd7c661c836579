"""The metric and the four exploration strategies of the exploration study (:mod:`reskill_rl.analysis.exploration`).

See that module for what each strategy and the metric are; this one holds the pieces that act and measure per env step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import reskill_rl  # noqa: E402, F401  (registers the ids)
from reskill_rl.envs.registration import env_class  # noqa: E402
from reskill_rl.modules import BehaviourPrior, SkillModel, check_state_size, load_behaviour_prior, load_skill_model  # noqa: E402
from reskill_rl.shipped import resolve_behaviour_prior, resolve_skills  # noqa: E402

STRATEGIES = ("skill_prior", "skill_space", "behaviour_prior", "gaussian")
PAPER_INTERACTION_PCT = {"skill_prior": 45.4, "skill_space": 9.39, "behaviour_prior": 4.72, "gaussian": 0.560}
"""The paper's Table 1: % of the first 20k exploration steps that manipulate an object."""
INTERACTIONS = ("any", "contact", "moved")
MOVE_THRESHOLD = 1e-3
"""Displacement of an object during one step (m) above which the step moved it."""
GRIPPER_BODY = "robot0:gripper_link"
"""The gripper's root body: it and every body below it (the fingers) count as the gripper."""


# -- the metric ------------------------------------------------------------------------------
class InteractionProbe:
    """Per env step: did the gripper touch an object, did an object move (see the module's metric).

    Args:
        objects: body names of the relevant objects (``"object0"`` is the task's object in
            every reskill env; ``"object1"`` is Pyramid Stack's blue block, ``"hook"`` the hook).
        move_threshold: displacement during one step (m) that counts as moving an object.

    Call :meth:`attach` after every reset (Complex Hook builds a new scene each episode), then
    :meth:`positions` before a step and :meth:`flags` after it.
    """

    def __init__(self, objects: Sequence[str] = ("object0",), move_threshold: float = MOVE_THRESHOLD) -> None:
        if not objects:
            raise ValueError("name at least one object body")
        if not move_threshold > 0:
            raise ValueError(f"move_threshold must be positive (m), got {move_threshold}")
        self.objects, self.move_threshold = tuple(objects), float(move_threshold)

    def attach(self, env: gym.Env) -> None:
        """Look up the gripper's and the objects' geoms and bodies in ``env``'s current model."""
        sim = env.unwrapped
        model = sim.model
        ids = {name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) for name in (GRIPPER_BODY, *self.objects)}
        missing = sorted(name for name, body in ids.items() if body < 0)
        if missing:
            bodies = [model.body(b).name for b in range(model.nbody) if not model.body(b).name.startswith("robot0:")]
            raise ValueError(
                f"{env.spec.id if env.spec else type(sim).__name__} has no body {missing}; its other bodies: {bodies}"
            )
        gripper = {ids[GRIPPER_BODY]}
        for body in range(model.nbody):  # parents precede children in MuJoCo's body order
            if model.body_parentid[body] in gripper:
                gripper.add(body)
        self._sim = sim
        self._gripper_geoms = set().union(*(sim.geom_ids(model.body(b).name) for b in gripper))
        self._object_geoms = set().union(*(sim.geom_ids(name) for name in self.objects))
        self._object_bodies = np.array([ids[name] for name in self.objects])
        self._settled = False

    def positions(self) -> np.ndarray:
        """The objects' world positions now, ``[K, 3]`` (m)."""
        return self._sim.data.xpos[self._object_bodies].copy()

    def flags(self, before: np.ndarray) -> tuple[bool, bool, np.ndarray]:
        """``(contact, moved, positions)`` of the step just taken, given :meth:`positions` before it.

        ``moved`` stays ``False`` until the objects first spent a step at rest since :meth:`attach`.
        """
        after = self.positions()
        shifted = bool((np.linalg.norm(after - before, axis=-1) > self.move_threshold).any())
        moved, self._settled = shifted and self._settled, self._settled or not shifted
        return self._sim.touching(self._object_geoms, self._gripper_geoms), moved, after


# -- the strategies --------------------------------------------------------------------------
class Strategy:
    """An untrained policy: :meth:`reset` at each episode's start, then one :meth:`act` per step."""

    def reset(self) -> None:
        """A new episode begins."""

    def act(self, state: torch.Tensor) -> np.ndarray:
        """The action ``[A]`` (unclipped) for the raw flat state ``[S]`` (float32)."""
        raise NotImplementedError


class SkillStrategy(Strategy):
    """Skills of ``model``, closed loop; a new one at each episode's start and every ``H`` steps.

    ``latent="prior"``: ``z = f^-1(g, s_0)``, ``g ~ N(0, I)`` (``skill_prior``); ``latent="space"``:
    ``z ~ N(0, I)`` (``skill_space``). Draws from ``generator`` only.
    """

    def __init__(self, model: SkillModel, latent: str, generator: torch.Generator) -> None:
        if latent not in ("prior", "space"):
            raise ValueError(f"latent must be 'prior' or 'space', got {latent!r}")
        self.model, self.latent, self.generator = model.eval(), latent, generator
        self._t, self._z = 0, None

    def reset(self) -> None:
        self._t = 0

    def act(self, state: torch.Tensor) -> np.ndarray:
        state = state.unsqueeze(0)
        if self._t % self.model.horizon == 0:
            noise = torch.randn(1, self.model.z_dim, generator=self.generator)
            self._z = self.model.prior.inverse(noise, state) if self.latent == "prior" else noise
        self._t += 1
        return self.model.decoder(self._z, state)[0].numpy()


class BehaviourPriorStrategy(Strategy):
    """``a = f^-1(g, s)``, ``g ~ N(0, I)`` every step, through a :class:`BehaviourPrior`."""

    def __init__(self, prior: BehaviourPrior, generator: torch.Generator) -> None:
        self.prior, self.generator = prior.eval(), generator

    def act(self, state: torch.Tensor) -> np.ndarray:
        return self.prior.sample(state.unsqueeze(0), self.generator)[0].numpy()


class GaussianStrategy(Strategy):
    """``a ~ N(0, std^2 I_A)`` every step, whatever the state."""

    def __init__(self, action_dim: int, generator: torch.Generator, std: float = 1.0) -> None:
        if not std > 0:
            raise ValueError(f"std must be positive, got {std}")
        self.action_dim, self.generator, self.std = action_dim, generator, float(std)

    def act(self, state: torch.Tensor) -> np.ndarray:
        return (self.std * torch.randn(self.action_dim, generator=self.generator)).numpy()


@dataclass
class StrategyFactory:
    """Makes the named strategies from loaded models; :meth:`for_env` loads what they need."""

    skill_model: SkillModel | None = None
    behaviour_prior: BehaviourPrior | None = None
    action_dim: int = 4
    gaussian_std: float = 1.0

    @classmethod
    def for_env(
        cls,
        env_id: str,
        strategies: Sequence[str],
        skills: str | None = None,
        behaviour_prior: str | None = None,
        gaussian_std: float = 1.0,
    ) -> StrategyFactory:
        """Load the skill model (``skills``: a shipped name or path, default the env family's) and
        the behaviour prior (likewise) if ``strategies`` use them, checked against ``env_id``'s state."""
        unknown = sorted(set(strategies) - set(STRATEGIES))
        if unknown or not strategies:
            raise ValueError(f"unknown strategies {unknown or '(none given)'}; choose from {list(STRATEGIES)}")
        state_dim = env_class(env_id).layout.state_dim
        factory = cls(gaussian_std=gaussian_std)
        if {"skill_prior", "skill_space"} & set(strategies):
            factory.skill_model, _ = load_skill_model(resolve_skills(skills, env_id))
            check_state_size(factory.skill_model, state_dim, env_id)
        if "behaviour_prior" in strategies:
            factory.behaviour_prior, _ = load_behaviour_prior(resolve_behaviour_prior(behaviour_prior, env_id))
            check_state_size(factory.behaviour_prior, state_dim, env_id)
        return factory

    def __call__(self, name: str, seed: int) -> Strategy:
        """A fresh strategy ``name`` drawing from its own generator seeded ``seed``."""
        generator = torch.Generator().manual_seed(seed)
        if name in ("skill_prior", "skill_space"):
            return SkillStrategy(
                self._need(self.skill_model, name), "prior" if name == "skill_prior" else "space", generator
            )
        if name == "behaviour_prior":
            return BehaviourPriorStrategy(self._need(self.behaviour_prior, name), generator)
        if name == "gaussian":
            return GaussianStrategy(self.action_dim, generator, self.gaussian_std)
        raise ValueError(f"unknown strategy {name!r}; choose from {list(STRATEGIES)}")

    @staticmethod
    def _need(model, name: str):
        if model is None:
            raise ValueError(f"the {name} strategy needs a model this factory was not given")
        return model
