# Per-env hyperparameters of MBRL (methods/mbrl.py), keyed by env id (a `default:` entry for all
# envs); only what differs from the code defaults, none so far. The defaults (model_train_steps
# 200, model_update_every 250, rollout_batch_size 400, gradient_steps 1) keep a 12,000-step
# PointMass run near 4 minutes on one thread (benchmarks/control_perf.py).
