# Overlay: collector: async, TorchRL's MultiAsyncCollector: the workers (one included) keep
# collecting during the PPO updates, so a batch comes from weights up to `workers` updates old.
# Faster where a core is free and learning as the sync loop does, but not the paper's on-policy
# loop (docs/agent.md, "Two batches from one rollout"; benchmarks/README.md).
# reskill train --task slippery_push --config recipes/overlays/async_collection.yaml
collector: async
