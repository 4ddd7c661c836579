# Overlay (Pyramid Stack): the reference's staged reward with its top stage replaced by the
# success test: 0.5 per step with the red block on the blue one, held or not, 1 once it is
# stacked and released (PyramidStackEnv.STAGE_REWARD). The reference's own reward
# (reference_reward.yaml) pays as much for holding the block there, and its run learned to hold
# it (block+reference_reward seed 0 at 572k: 50 of 50 episodes ended on the blue block, held).
# Evaluation still measures the task's success test.
# reskill train --task pyramid_stack --config recipes/overlays/staged_reward.yaml
env:
  reward_style: staged
