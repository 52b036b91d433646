"""`seamgen tune`: an Optuna study of the PPO settings (docs/tune.md).

profile.py: the best.yaml profile (write, read, merge into a TrainConfig's keys); no Optuna.
objective.py: the search space, the gate of a periodic evaluation and the scalar a trial
minimises. study.py: the storage (SQLite or PostgreSQL), the sampler and pruner, the
worker loop, best.yaml and study.html."""
