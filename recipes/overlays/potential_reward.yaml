# Overlay: env.reward_style potential (Pyramid Stack): the sparse reward plus potential-based
# shaping (Ng et al., 1999), 0.99 * phi(s') - phi(s) with phi = 0.5 while the red block is on the
# blue one, held or not, else 0 (0.99: PPO's gamma). Its optimal policies are the sparse task's and
# the hold is no safe plateau (docs/agent.md, "Learning runs": "reward_style: potential").
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/potential_reward.yaml
env:
  reward_style: potential
