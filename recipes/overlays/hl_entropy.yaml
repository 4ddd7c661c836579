# Overlay: hl.entropy_coeff 0.01, an entropy bonus on the high-level PPO (TorchRL's ClipPPOLoss
# default; the paper's SpinningUp PPO has none). Under a sparse reward the high level's std decays
# before its first rewarded episodes, which ends its exploration; the bonus pushes back
# (docs/agent.md, "Learning runs": "An entropy bonus on the high level lifts ...").
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml
hl:
  entropy_coeff: 0.01
