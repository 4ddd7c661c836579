# Overlay: twice the PPO epochs on each batch, both levels (10 -> 20, 4 minibatches each): more
# gradient steps per env step. On Pyramid Stack the first rewards come by 600k-800k env steps, but
# the climb from 0.1 to 0.8 then takes about 1M more (benchmarks/results/pyramid_stack/block+hl_entropy);
# the approximate KL per update stays near 0.01, far from where PPO's clipping binds, so each batch
# has room for more steps. The reference takes 180 full-batch steps per batch (pi_lr 1e-4).
# reskill train --task pyramid_stack --config recipes/overlays/hl_entropy.yaml --config recipes/overlays/more_epochs.yaml
hl:
  epochs: 20
ll:
  epochs: 20
