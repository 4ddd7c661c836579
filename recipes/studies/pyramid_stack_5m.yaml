# Pyramid Stack with the paper's recipe (`block`: ReSkill on the shipped block skills, the setting
# benchmarks/results/pyramid_stack/block holds at 1M) for 5M env steps, seeds 0-2: 3 runs.
#   reskill sweep pyramid_stack_5m --out runs/pyramid_stack_5m
tasks: [pyramid_stack]
algos: [block]
seeds: [0, 1, 2]
env_steps: 5000000
workers: 1
