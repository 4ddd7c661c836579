# Skill model for Franka Kitchen (appendix D) from D4RL's teleoperated demonstrations (or the scripted
# ones: reskill collect --env reskill/FrankaKitchen-v0 --controllers kitchen; the shipped kitchen.pt):
# reskill collect --from-minari D4RL/kitchen/mixed-v2 --out data/kitchen
# reskill train-skills --data data/kitchen --out runs/skills_kitchen --config recipes/configs/skills/kitchen.yaml
# Fields: reskill_rl.training.skills.SkillTrainingConfig (paper values: Adam 1e-4, batch 128, H = 10).
# State: FrankaKitchen-v1's 59-d observation (joint positions and velocities of the robot and the
# objects); action: the 9 joint velocities.
steps: 20000               # 2.6M windows: about 16 passes over the 156,560 steps of mixed-v2
batch_size: 128
lr: 1.0e-4
horizon: 10
val_every: 1000
checkpoint_every: 2000
seed: 0
# The closed-loop check runs the prior's skills on the downstream task, whose success is all four
# sub-tasks in order, which no demonstration does: the check would cost 32 x 280 kitchen steps per
# round (about a minute) for a success rate expected to be 0. ReSkill's evaluations measure the kitchen.
rollout_episodes: 0
