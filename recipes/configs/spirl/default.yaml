# SPiRL, closed-loop decoder (reskill train --algo spirl --task TASK), the same for every task.
# Keys are SPiRLConfig fields (recipes/spirl.py); SPiRL's SAC settings (clvrai/spirl).
env_steps: 1000000
num_envs: 8
frames_per_batch: 8        # one skill per env, then 8 updates
utd_ratio: 1.0
batch_size: 256
buffer_size: 100000        # skills: every one of 1M env steps
update_after: 5000         # env steps
gamma: 0.99                # per skill
tau: 0.005
lr: 0.0003
alpha_init: 0.1
target_divergence: 5.0     # SPiRL's kitchen and block-stacking configs, per latent dimension
max_divergence: 100.0      # each sample's divergence clamped to +-100 (SPiRL's max_divergence_range), gradient passed
latent_range: 2.0          # z = 2 tanh(u), as SPiRL's max_action_range for its unit-variance prior
hidden: [256, 256]
activation: relu
eval_every: 20000
eval_episodes: 20
checkpoint_every: 50000
