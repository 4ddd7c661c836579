# Overlay: asynchronous collection (ReSkillConfig.collector, TorchRL's MultiAsyncCollector). The
# workers keep collecting while the trainer runs its PPO updates, so a batch is collected by
# weights up to `workers` updates old; PPO's ratio is taken against the log-probs stored at
# collection. With 1 worker the collection moves to its own process, next to the updates.
# Faster where a core is free (benchmarks/README.md), but not the paper's on-policy loop.
# reskill train --task slippery_push --config recipes/overlays/async_collection.yaml
collector: async
