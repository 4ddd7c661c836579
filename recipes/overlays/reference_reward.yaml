# Overlay: env.reward_style reference (Table Cleanup, Pyramid Stack): train on the reference code's
# shaped reward instead of the paper's sparse success reward; evaluation still measures the task's
# success test (docs/reference_differences.md, section 2). On Pyramid Stack it taught holding, not
# stacking (docs/agent.md, "Learning runs": "The reference's shaped reward on Pyramid Stack").
# reskill train --task pyramid_stack --config recipes/overlays/reference_reward.yaml
env:
  reward_style: reference
