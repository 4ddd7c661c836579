# The reference code's Pyramid Stack control period: 50 MuJoCo substeps of 2 ms per env step
# (0.1 s) instead of the 20 (0.04 s) its skills were collected at (docs/reference_differences.md
# section 8, item 3), so a 50-step episode lasts 5 s instead of 2 s and a full action moves the
# gripper 4.7 cm per step instead of 3.2. Each env step costs 2.5x the simulator time.
# Measured (benchmarks/untrained_reward.py, Pyramid Stack, 200 seeded episodes; in brackets the
# same at 20 substeps, docs/agent.md): rewarded episodes of the untrained agent with the block
# skills 0.000 residual off, 0.000 at residual std 0.2 (0.000, 0.002); with block_ref 0.035 and
# 0.015 (0.035, 0.002).
# reskill train --task pyramid_stack --skills block_ref --config recipes/overlays/reference_substeps.yaml
env:
  n_substeps: 50
