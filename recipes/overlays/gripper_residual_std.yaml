# Overlay: ll.init_log_std per action dimension: the residual's gripper std starts at 0.61 (the
# reference's), its position deltas at 0.2 (the default); Slippery Push's fingers are held shut.
# Opening the gripper against the decoder's closing command takes a residual of about +1, under
# two stds at 0.61 (docs/agent.md, "Learning runs": "Why a noisy residual still does not open ...").
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/gripper_residual_std.yaml
ll:
  init_log_std: [-1.6, -1.6, -1.6, -0.5]
