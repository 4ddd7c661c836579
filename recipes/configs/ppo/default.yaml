# Flat PPO on raw actions (reskill train --algo ppo --task TASK), the same for every task.
# Keys are PPORecipeConfig fields (recipes/ppo.py); ppo is a PPOConfig
# (reskill_rl/training/config.py): SpinningUp's PPO, as the paper's ReSkill uses it.
env_steps: 1000000
num_envs: 8
frames_per_batch: 4000     # SpinningUp's steps per epoch
normalizer_steps: 2000
eval_every: 20000
eval_episodes: 20
checkpoint_every: 50000
ppo:
  lr: 0.0003
  critic_lr: 0.001
  clip_epsilon: 0.2
  gamma: 0.99
  gae_lambda: 0.97
  epochs: 10
  minibatches: 4
  hidden: [64, 64]
  activation: tanh
  init_log_std: -0.5
  std_range: [0.2, 1.0]
