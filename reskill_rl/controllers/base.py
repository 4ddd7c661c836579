"""What every scripted controller is: a reactive map from the flat state to an action.

A controller reads the flat state of :mod:`reskill_rl.envs.layout` (numpy ``[S]``) and returns the
action it wants, ``[dx, dy, dz, gripper]``, *unclipped* (the env clips to ``[-1, 1]``; one unit of
position is 0.05 m). Controllers keep no memory between steps (Algorithms 2-4 of the paper are
reactive), so the same controller object can serve any number of episodes and envs.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from reskill_rl.envs.layout import StateLayout

OPEN, CLOSE = 1.0, -1.0
"""Gripper commands."""
METRES_PER_ACTION = 0.05
"""How far one action unit moves the end effector target (gymnasium-robotics Fetch)."""


class Controller:
    """Base class: subclasses implement :meth:`act` for their layout."""

    name: ClassVar[str]
    layout: ClassVar[StateLayout]
    gain: float = 10.0
    """Action per metre of position error (the reference's 10: 10 cm of error is a full step)."""

    def act(self, state: np.ndarray) -> np.ndarray:
        """Action ``[4]`` for the flat state ``[S]``."""
        raise NotImplementedError

    def settings(self) -> dict:
        """The constructor arguments this controller was made with (recorded in a dataset's
        manifest); empty for controllers without any."""
        return {}

    def __call__(self, state: np.ndarray) -> np.ndarray:
        state = np.asarray(state)
        if state.shape != (self.layout.state_dim,):
            raise ValueError(
                f"{self.name} controller expects a {self.layout.name} state of shape "
                f"({self.layout.state_dim},), got {state.shape}"
            )
        return self.act(state)

    def part(self, state: np.ndarray, field: str) -> np.ndarray:
        return state[self.layout.slice(field)]

    def move_to(self, grip: np.ndarray, target: np.ndarray, gripper: float) -> np.ndarray:
        """Proportional step of the end effector towards ``target`` (m), with a gripper command."""
        return np.concatenate([self.gain * (target - grip), [gripper]])


def unit(vector: np.ndarray) -> np.ndarray:
    """``vector`` scaled to length 1, or zeros for a (near) zero vector."""
    norm = np.linalg.norm(vector)
    return vector / norm if norm > 1e-9 else np.zeros_like(vector)
