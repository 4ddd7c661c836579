# Overlay: gate_center 270000, gate_rate 0.0000667: the reference's gate (k 0.001, C 18000) in
# global env steps, as its 15 processes, each counting its own, ran it (half on at 270k, not 10k).
# The high level first learns on the skills alone, whose drops the residual's noise undoes
# (docs/agent.md, "Learning runs", late_gate.yaml; docs/reference_differences.md, section 6).
# reskill train --task pyramid_stack --skills block_ref --config recipes/overlays/late_gate.yaml
gate_center: 270000
gate_rate: 0.0000667
