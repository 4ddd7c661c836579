# ReSkill on Franka Kitchen (reskill train --task kitchen --skills RUN/skills.pt), appendix D.
# Keys are ReSkillConfig fields (reskill_rl/training/reskill_config.py); nested hl/ll are PPOConfig (training/config.py).
# The paper gives no kitchen-specific values: these are its Fetch settings (appendix B), with a
# budget of 1M env steps (this project's choice: the appendix does not state Figure 8's scale).
env_steps: 1000000
num_envs: 8
skills_per_batch: 400      # 4000 env steps (about 14 episodes of 280) per PPO update
gate_center: 10000
gate_rate: 0.0003
eval_every: 20000
eval_episodes: 10          # 2,800 env steps per evaluation: the kitchen steps 5-10x slower than Fetch
checkpoint_every: 50000
