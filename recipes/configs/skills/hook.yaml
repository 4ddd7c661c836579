# Skill model for the hook tasks (Complex Hook).
# reskill train-skills --data data/hook --out runs/skills_hook --config recipes/configs/skills/hook.yaml
# Fields: reskill_rl.training.skills.SkillTrainingConfig (paper values: Adam 1e-4, batch 128).
steps: 20000
batch_size: 128
lr: 1.0e-4
horizon: 10
val_every: 1000
checkpoint_every: 2000
rollout_every: 2000  # closed-loop success of the prior's skills on the collection env
seed: 0
# The block of the hook data never turns: its orientation and angular velocity vary by a few
# mrad of jitter (std 1-10 mrad), so a normalised input of them is noise the model learns to
# read, and Complex Hook's unseen objects lie 100-170 stds away. Zeroed, the prior's skills
# solve 72% of the collection env instead of 50% and Complex Hook 41% instead of 0% (a 6k-step
# model on 5k episodes, 32 episodes each; docs/agent.md).
ignore_fields: [object_rot, object_ang_vel]
