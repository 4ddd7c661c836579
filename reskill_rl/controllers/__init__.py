"""Scripted controllers (appendix E.1) and the Perlin noise that perturbs them.

``CONTROLLERS`` maps the names the CLI takes to the controller classes; a controller is a
reactive map from the flat state (numpy ``[S]``) to an unclipped action: ``[4]`` for the Fetch
controllers, ``[9]`` for the Franka Kitchen ones (:mod:`reskill_rl.controllers.kitchen`: one per
sub-task, and ``kitchen``, which runs them one after another). For TorchRL,
:class:`ControllerPolicy` runs a Fetch one on the ``"state"`` key of a TensorDict.
"""

from reskill_rl.controllers.base import Controller
from reskill_rl.controllers.block import PickPlaceController, PushController
from reskill_rl.controllers.hook import HookController
from reskill_rl.controllers.kitchen import KITCHEN_CONTROLLERS, KitchenSequenceController
from reskill_rl.controllers.noise import PerlinNoise, PerlinNoiseConfig

CONTROLLERS: dict[str, type[Controller]] = {
    "push": PushController,
    "pick_place": PickPlaceController,
    "hook": HookController,
    **KITCHEN_CONTROLLERS,
    "kitchen": KitchenSequenceController,
}


def make_controller(name: str, **settings) -> Controller:
    """The controller called ``name``, made with ``settings`` (e.g. ``max_lift=0.1`` for
    ``"pick_place"``); ``ValueError`` listing the known names, or naming a setting it has not."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    try:
        return CONTROLLERS[name](**settings)
    except TypeError as error:
        raise ValueError(f"controller {name!r} does not take the settings {sorted(settings)}: {error}") from None


__all__ = [
    "CONTROLLERS",
    "Controller",
    "ControllerPolicy",
    "HookController",
    "PerlinNoise",
    "PerlinNoiseConfig",
    "PickPlaceController",
    "PushController",
    "make_controller",
]


def __getattr__(name: str):
    """``ControllerPolicy`` on first use: it brings torch and tensordict, which the controllers
    themselves (numpy) and the ``reskill`` command's parsing do not need."""
    if name == "ControllerPolicy":
        from reskill_rl.controllers.policy import ControllerPolicy

        return ControllerPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
