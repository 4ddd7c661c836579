# Skill model for the hook tasks (Complex Hook).
# reskill train-skills --data data/hook --out runs/skills_hook --config recipes/skills_hook.yaml
# Fields: reskill_rl.training.skills.SkillTrainingConfig (paper values: Adam 1e-4, batch 128).
steps: 20000
batch_size: 128
lr: 1.0e-4
horizon: 10
val_every: 1000
checkpoint_every: 2000
seed: 0
