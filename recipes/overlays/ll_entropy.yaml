# Overlay: ll.entropy_coeff 0.01, an entropy bonus on the residual's PPO (TorchRL's ClipPPOLoss
# default, as hl_entropy.yaml; the paper's SpinningUp PPO has none). Without it the residual's std
# decays from before the first rewards, while releasing the held block is its exploration to do
# (docs/agent.md, "Learning runs": "The residual's exploration decays, and more updates ...").
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/ll_entropy.yaml
ll:
  entropy_coeff: 0.01
