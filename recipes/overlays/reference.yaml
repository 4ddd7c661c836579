# The reference implementation's values (docs/reference_differences.md section 6), as an
# overlay: reskill train --task slippery_push --config recipes/overlays/reference.yaml
# Its gate (k 0.001, C 18000) counted per-process steps of 15 processes; here x is global.
# Pyramid Stack used k 1.25e-4, C 45000 instead.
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
