# Overlay: an entropy bonus on the residual policy (TorchRL's ClipPPOLoss entropy_coeff; the paper's
# SpinningUp PPO has none). Without it the residual's std decays steadily from 0.2 to about 0.09
# over 2M env steps on Pyramid Stack, on every seed and with or without hl_entropy, from before
# the first rewards (benchmarks/results/pyramid_stack/*/logs, ll/entropy); the runs that plateau
# fail mostly by still holding the red block at the episode's end (reskill evaluate --outcomes),
# and opening the gripper against a closed-loop decoder that keeps it shut is the residual's
# exploration to do. TorchRL's default coefficient, as hl_entropy.yaml.
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/ll_entropy.yaml
ll:
  entropy_coeff: 0.01
