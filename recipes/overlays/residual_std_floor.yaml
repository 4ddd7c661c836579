# Overlay: ll.std_range [0.2, 1.0]: the residual's std held at or above its initial 0.2, as the
# reference clamps both levels' (the default residual floor is 0.05). Without reward the residual's
# std decays, faster with more updates, while releasing the held block is its exploration to do
# (docs/agent.md, "Learning runs": "The residual's exploration decays, and more updates ...").
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/residual_std_floor.yaml
ll:
  std_range: [0.2, 1.0]
