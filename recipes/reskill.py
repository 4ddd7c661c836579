"""ReSkill (and its ablations ``reskill_no_residual``, ``reskill_no_prior``): skill env, two-level
policy, one collector, two PPO losses (appendix B).

    python -m reskill_rl.recipes.reskill --task slippery_push --out runs/reskill/slippery_push/seed0
    reskill train --task slippery_push --out runs/reskill/slippery_push/seed0     # the same (--algo reskill)

The composition and its loop are :mod:`reskill_rl.training.reskill` (``make_skill_env``,
``Agent``, ``make_collector``, ``make_loss``, ``train_reskill``); the settings are
:class:`~reskill_rl.training.reskill_config.ReSkillConfig`, one yaml per task beside this file
(``slippery_push.yaml``, ...). The ablations are switches of the same config: ``residual: false``
(no residual policy, the gate at 0) and ``prior: false`` (the high level acts in the skill
latent ``z`` directly instead of the flow's base space).
"""

from reskill_rl.training.reskill import train_reskill as train
from reskill_rl.training.reskill_config import ReSkillConfig as Config

__all__ = ["Config", "train"]

if __name__ == "__main__":
    from reskill_rl.recipes import recipe_main

    raise SystemExit(recipe_main("reskill"))
