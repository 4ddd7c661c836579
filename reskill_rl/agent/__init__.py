"""The ReSkill agent's pieces: the skill env, the residual gate, policies and critics
(and HAC's two-level policy and hindsight transitions: :mod:`reskill_rl.agent.hac`, :mod:`reskill_rl.agent.hindsight`).

The recipe that composes them is ``recipes/reskill.py``, its building blocks
:mod:`reskill_rl.training.reskill`; see ``docs/agent.md``.
"""

from reskill_rl.agent.episodes import finished_episodes
from reskill_rl.agent.gate import ResidualGate
from reskill_rl.agent.networks import GaussianHead, ResidualPolicy, StateMLP, high_level_actor, residual_actor
from reskill_rl.agent.policy import ReSkillPolicy
from reskill_rl.agent.skill_env import SkillEnv
from reskill_rl.agent.skill_transform import SkillTransform, skill_transform_env

__all__ = [
    "GaussianHead",
    "ReSkillPolicy",
    "ResidualGate",
    "ResidualPolicy",
    "SkillEnv",
    "SkillTransform",
    "StateMLP",
    "finished_episodes",
    "high_level_actor",
    "residual_actor",
    "skill_transform_env",
]
