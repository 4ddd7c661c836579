# Overlay: the residual's exploration noise held for the whole skill (AR(1) correlation 1 between
# its inner steps; the paper draws it afresh every step). Each draw is still N(0, std^2), so PPO's
# per-step log-probabilities are unchanged (ResidualPolicy.next_noise).
# reskill train --task pyramid_stack --config recipes/overlays/correlated_residual.yaml
residual_noise_correlation: 1.0
