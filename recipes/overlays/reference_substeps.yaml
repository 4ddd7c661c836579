# Overlay: env.n_substeps 50: the reference code's Pyramid Stack control period, 50 MuJoCo substeps
# of 2 ms per env step instead of the 20 its skills were collected at (docs/reference_differences.md
# section 8, item 3); an env step costs 2.5x the simulator time. It did not make the untrained
# agent luckier (docs/agent.md, "Learning runs": "The reference's control period").
# reskill train --task pyramid_stack --skills block_ref --config recipes/overlays/reference_substeps.yaml
env:
  n_substeps: 50
