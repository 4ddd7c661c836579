# HAC, two levels on the task's goals (reskill train --algo hac --task TASK), the same for every task.
# Keys are HACConfig fields (recipes/hac.py); Levy et al.'s settings where they have one.
env_steps: 300000
num_envs: 2
subgoal_horizon: 10                   # H: env steps per subgoal, the -H penalty, Q in [-H, 0] (ReSkill's skill length)
subgoal_centre: [1.35, 0.75, 0.55]    # the subgoal box (m): x 0.85-1.85, y 0.3-1.2, z 0.4-0.7, the table of all
subgoal_half_range: [0.5, 0.45, 0.15]  #   four tasks (Complex Hook's object starts at x 1.8, the tray is at y 1.06)
subgoal_threshold: 0.04               # m, the block tasks' success radius
test_prob: 0.3                        # lambda (Levy et al.)
hindsight_goals: 3                    # per segment / episode (Levy et al.'s num_replay_goals)
noise_high: 0.1                       # Gaussian exploration std, fraction of the half range (Levy et al.)
noise_low: 0.1
random_action_prob: 0.2               # Levy et al.'s code
frames_per_batch: 100                 # env steps (both envs) between update rounds
updates_per_batch: 40                 # per level (Levy et al.: 40 per episode)
batch_size: 1024                      # Levy et al.
buffer_size: 500000                   # per level, in transitions (hindsight copies included)
update_after: 1000
gamma: 0.98                           # per action of a level (Levy et al.)
tau: 0.05
lr: 0.001                             # actor and critic (Levy et al.)
hidden: [64, 64, 64]                  # Levy et al.
activation: relu
normalizer_steps: 2000
eval_every: 20000
eval_episodes: 20
checkpoint_every: 50000
