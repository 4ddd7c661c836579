# Overlay: the residual starts almost noiseless (std 0.01 on every action dimension, floor 0.01;
# the project's residual default is 0.2 with a 0.05 floor), so that its exploration noise does not
# undo skills that need precision. Measured on Pyramid Stack with the block_ref skills, whose
# demonstrations drop the block from above the goal (benchmarks/untrained_reward.py, the untrained
# agent, 200 seeded episodes): rewarded in 4.0% of episodes with the residual off, 4.5% with it
# fully on at std 1e-4, 0.5% at std 0.05 and 0.2% at 0.2 (400 episodes). The residual still
# learns a mean correction from the high level's rewarded episodes. (Its runs before 2026-12-19
# had the std pinned at 0.01, not floored: docs/agent.md says why.)
# reskill train --task pyramid_stack --skills block_ref --config recipes/overlays/quiet_residual.yaml
ll:
  init_log_std: -4.6
  std_range: [0.01, 1.0]
