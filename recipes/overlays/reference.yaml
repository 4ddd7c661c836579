# Overlay: the reference code's PPO values at both levels, its gate and its per-skill high-level
# discount, to train as the reference does (docs/reference_differences.md, section 6). Its gate
# (k 0.001, C 18000) counted each of its 15 processes' own steps; here x is the global count
# (late_gate.yaml converts it), and its Pyramid Stack gate (k 1.25e-4, C 45000) is not used.
# reskill train --task slippery_push --config recipes/overlays/reference.yaml
gate_center: 18000
gate_rate: 0.001
hl_discount: skill          # gamma 0.99 per skill
hl: &reference_ppo
  lr: 0.0001
  critic_lr: 0.001
  clip_epsilon: 0.3
  gae_lambda: 0.97
  epochs: 180                # 180 full-batch policy and value iterations
  minibatches: 1
  entropy_coeff: 0.0
  max_grad_norm: 1000000.0   # no gradient clipping
  hidden: [64, 64]
  activation: tanh
  init_log_std: -0.5
  std_range: [0.2, 1.0]
ll: *reference_ppo
