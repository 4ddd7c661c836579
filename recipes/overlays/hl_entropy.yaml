# Overlay: an entropy bonus on the high-level policy (TorchRL's ClipPPOLoss entropy_coeff; the
# paper's SpinningUp PPO has none). Under a sparse reward the high level's std decays from 0.6
# to 0.3 before its first rewarded episodes (Pyramid Stack, seed 1: 0.56 at 200k, 0.28 at 2M,
# benchmarks/results/pyramid_stack/block/seed1/logs), which ends its exploration; the bonus
# pushes back. TorchRL's default coefficient.
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml
hl:
  entropy_coeff: 0.01
