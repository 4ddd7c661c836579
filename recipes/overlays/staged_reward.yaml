# Overlay: env.reward_style staged (Pyramid Stack): the reference's staged reward with the success
# test as its top stage: 0.5 a step with the red block on the blue one, held or not, 1 once stacked
# and released (PyramidStackEnv.STAGE_REWARD). The reference's own pays as much for the hold, which
# its run learned instead (docs/agent.md, "Learning runs": "The reference's shaped reward ...").
# reskill train --task pyramid_stack --config recipes/overlays/staged_reward.yaml
env:
  reward_style: staged
