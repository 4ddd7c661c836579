# Overlay (Pyramid Stack): the sparse reward plus potential-based shaping (Ng et al., 1999) whose
# potential is the staged reward's first stage: phi = 0.5 with the red block on the blue one,
# held or not, else 0; each step adds 0.99 * phi(s') - phi(s) (0.99: PPO's gamma). The staged
# reward (staged_reward.yaml) learned the hold on every seed and the release on one of three: it
# pays 0.5 a step for holding, so a failed release (the block falls off) loses 0.5 a step for the
# rest of the episode and the hold is a safe plateau. Here reaching the blue block pays 0.5 once,
# holding costs 0.005 a step and a failed release 0.5 once; the optimal policies are the sparse
# task's. Evaluation still measures the task's success test.
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/potential_reward.yaml
env:
  reward_style: potential
