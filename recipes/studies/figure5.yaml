# Every run of the paper's Figure 5 and its ablations, the runs of recipes/reproduce_figure5.sh: the four
# Figure 5 tasks (`reskill envs --names figure5`) x eight methods x seeds 0-2, less the behaviour prior on
# Complex Hook (only the block behaviour prior is shipped): 93 runs. Budgets as the script's: 1M env steps,
# SAC and HAC 300k. SAC and HAC, gradient-bound (SAC about 2 h for 300k, docs/baselines.md), start first,
# so that the sweep does not end waiting on them. One CPU per run: the ReSkill recipes collect with one
# worker (--workers 1, as the benchmarks/results runs did; the script's take one per core). docs/scaling.md.
#   reskill sweep figure5 --out runs/figure5 && reskill compare runs/figure5 --out runs/figure5/figure5.png
tasks: [slippery_push, table_cleanup, pyramid_stack, complex_hook]
algos: [sac, hac, reskill, reskill_no_residual, reskill_no_prior, spirl, behaviour_prior, ppo]
seeds: [0, 1, 2]
env_steps:
  default: 1000000
  sac: 300000
  hac: 300000
exclude: [complex_hook/behaviour_prior]
workers: 1
