# Behaviour-prior RL, PARROT (reskill train --algo behaviour_prior --task TASK), the same for every task:
# PPO acting in the single-step behaviour prior's base space.
# Keys are BehaviourPriorConfig fields (recipes/behaviour_prior.py); ppo is a PPOConfig
# (reskill_rl/training/config.py): SpinningUp's PPO, as the paper's ReSkill uses it.
env_steps: 1000000
num_envs: 8
frames_per_batch: 4000     # SpinningUp's steps per epoch
prior: null               # the task family's shipped behaviour prior (behaviour_block)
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
  init_log_std: 0.0         # g ~ N(0, I): the untrained policy samples the prior
  std_range: [0.2, 1.0]
