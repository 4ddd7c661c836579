# Overlay: the residual's std held at or above its initial 0.2 (the reference clamps both levels'
# std to [0.2, 1.0]; this project's residual default is [0.05, 1.0]). Without reward, the
# residual's std still decays, from 0.2 to about 0.09 over 2M env steps on Pyramid Stack on every
# seed, and faster with more updates: with twice the PPO epochs (more_epochs.yaml) it reached the
# 0.05 floor and the run never learned (seed 1, 0.00 at 2M, where hl_entropy alone had 0.80).
# Plateaued runs fail mostly by still holding the red block at the episode's end
# (reskill evaluate --outcomes): releasing it above the blue block is the residual's exploration.
# Its seed 1 run of 2026-12-18 had the std pinned at 0.2, not floored (docs/agent.md says why).
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/residual_std_floor.yaml
ll:
  std_range: [0.2, 1.0]
