# Overlay: hl.epochs and ll.epochs 20, twice the PPO epochs on each batch (10 -> 20, 4 minibatches
# each): more gradient steps per env step. Pyramid Stack's success climbs slowly while the
# approximate KL per update stays near 0.01, so each batch seemed to have room for more steps
# (docs/agent.md, "Learning runs": "Why twice the PPO epochs was tried", after its result).
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/more_epochs.yaml
hl:
  epochs: 20
ll:
  epochs: 20
