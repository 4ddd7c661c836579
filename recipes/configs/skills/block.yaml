# Skill model for the block tasks (Slippery Push, Table Cleanup, Pyramid Stack).
# reskill train-skills --data data/block --out runs/skills_block --config recipes/configs/skills/block.yaml
# Fields: reskill_rl.training.skills.SkillTrainingConfig (paper values: Adam 1e-4, batch 128).
steps: 20000
batch_size: 128
lr: 1.0e-4
horizon: 10
val_every: 1000
checkpoint_every: 2000
seed: 0
