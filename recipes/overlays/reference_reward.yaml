# Overlay (Table Cleanup, Pyramid Stack): train on the reference code's shaped reward instead of
# the paper's sparse success reward (docs/reference_differences.md section 2; the env
# classes' docstrings). Evaluation still measures the task's success test.
# reskill train --task pyramid_stack --config recipes/overlays/reference_reward.yaml
env:
  reward_style: reference
