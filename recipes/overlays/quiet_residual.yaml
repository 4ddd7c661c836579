# Overlay: ll.init_log_std -4.6 and ll.std_range [0.01, 1.0]: the residual starts almost noiseless
# (std 0.01 on every dimension, floor 0.01; the default is 0.2, floor 0.05), so that its noise does
# not undo the block_ref skills' drops while it still learns a mean correction (docs/agent.md,
# "Learning runs": "The reference's 10 cm skills on Pyramid Stack", the quiet_residual.yaml item).
# reskill train --task pyramid_stack --skills block_ref --config recipes/overlays/quiet_residual.yaml
ll:
  init_log_std: -4.6
  std_range: [0.01, 1.0]
