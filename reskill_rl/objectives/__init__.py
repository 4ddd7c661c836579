"""Losses: the joint skill loss (VAE + prior)."""

from reskill_rl.objectives.skill_loss import DEFAULT_BETA, SkillPriorLoss

__all__ = ["DEFAULT_BETA", "SkillPriorLoss"]
