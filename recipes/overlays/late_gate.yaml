# Overlay: the residual faded in when the reference code's gate effectively does, in global env
# steps. The reference counts its gate's steps per process (k 0.001, C 18000 for Slippery Push,
# Table Cleanup and Complex Hook) over 15 processes, so its residual is half on at about 270k
# global env steps, not at the appendix's 10k; reference.yaml applies its constants to the global
# count instead. Until then the high level learns on the prior's skills alone. Measured on
# Pyramid Stack with the block_ref skills (untrained agent, 400 seeded episodes,
# docs/agent.md): 3.5% of episodes are rewarded with the residual off, 0.2% with it fully on at
# its starting std of 0.2. While the gate is below 1% the residual is not trained
# (MIN_RESIDUAL_WEIGHT_TO_LEARN in reskill_rl/training/reskill.py).
# reskill train --task pyramid_stack --skills block_ref --config recipes/overlays/late_gate.yaml
gate_center: 270000
gate_rate: 0.0000667
