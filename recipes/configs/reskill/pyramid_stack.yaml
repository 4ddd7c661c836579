# ReSkill on Pyramid Stack (reskill train --task pyramid_stack): the paper's settings.
# Keys are ReSkillConfig fields (reskill_rl/training/reskill_config.py); nested hl/ll are PPOConfig (training/config.py).
env_steps: 2000000
num_envs: 8
skills_per_batch: 400
gate_center: 10000
gate_rate: 0.0003
eval_every: 20000
eval_episodes: 20
