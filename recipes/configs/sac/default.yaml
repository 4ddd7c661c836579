# Flat SAC on raw actions (reskill train --algo sac --task TASK), the same for every task.
# Keys are SACRecipeConfig fields (recipes/sac.py): SpinningUp's SAC defaults.
env_steps: 300000
num_envs: 1
frames_per_batch: 50        # SpinningUp's update_every
utd_ratio: 1.0              # one gradient step per env step
batch_size: 256
buffer_size: 300000        # every transition of the 300k budget (SpinningUp: 1M)
init_random_frames: 10000   # SpinningUp's start_steps
update_after: 1000
gamma: 0.99
tau: 0.005                  # SpinningUp's polyak 0.995
lr: 0.0003
alpha_init: 1.0             # learned toward entropy -4 (-action_dim)
hidden: [256, 256]
activation: relu
normalizer_steps: 2000
eval_every: 20000
eval_episodes: 20
checkpoint_every: 50000
