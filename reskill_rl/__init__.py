"""reskill_rl: Residual Skill Policies (Rana et al., CoRL 2022) on TorchRL and MuJoCo.

Importing the package registers the gymnasium ids ``reskill/...`` (see :mod:`reskill_rl.envs`).
"""

from reskill_rl.envs.registration import register_envs

register_envs()

__version__ = "0.1.0"
