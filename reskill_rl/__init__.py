"""reskill_rl: Residual Skill Policies (Rana et al., CoRL 2022) on TorchRL and MuJoCo.

Importing the package registers the gymnasium ids ``reskill/...`` (see :mod:`reskill_rl.envs`).
"""


def _silence_adroit_notice() -> None:
    """gymnasium-robotics 1.4.2 prints a notice about its Adroit hand envs' rewards to stderr on
    import (through ``farama_notifications``, not ``warnings``, so no warning filter reaches it).
    No reskill env uses those envs; drop that one entry before gymnasium-robotics is imported."""
    try:
        from farama_notifications import notifications
    except ImportError:
        return
    notifications.pop("gymnasium_robotics", None)


_silence_adroit_notice()


def _silence_torchrl_legacy_updaters() -> None:
    """TorchRL 0.14.1 warns (``DeprecationWarning``) as it defines its own four legacy weight
    updaters on the first import of ``torchrl.collectors``, whoever imports it: a notice about
    TorchRL's internals that no caller can act on (tutorial outputs showed four of them). Only
    that message is filtered; a deprecated API a caller uses still warns."""
    import warnings

    warnings.filterwarnings(
        "ignore",
        message=r"Creating \w+ which inherits from WeightUpdaterBase is deprecated",
        category=DeprecationWarning,
    )


_silence_torchrl_legacy_updaters()

from reskill_rl.envs.registration import register_envs  # noqa: E402

register_envs()

__version__ = "0.1.0"
