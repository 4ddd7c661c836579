"""Training loops that compose data, modules and objectives (the recipes' engines)."""

from reskill_rl.training.skills import SkillTrainingConfig, train_skills

__all__ = ["SkillTrainingConfig", "train_skills"]
