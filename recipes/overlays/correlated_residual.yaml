# Overlay: residual_noise_correlation 1.0: the residual's exploration noise drawn once per skill and
# held over its inner steps (the paper draws it afresh each step); each draw is still N(0, std^2),
# so PPO's per-step log-probabilities are unchanged (ResidualPolicy.next_noise). Held noise is not
# averaged away by the closed-loop decoder (docs/agent.md, "Why Table Cleanup was never rewarded").
# reskill train --task pyramid_stack --config recipes/overlays/correlated_residual.yaml
residual_noise_correlation: 1.0
