# Per-env hyperparameters of MBRL (methods/mbrl.py), keyed by env id (a `default:` entry for all
# envs); only what differs from the code defaults. model_train_steps (500) caps the Adam steps of
# one model update; early stopping (model_patience 5) often ends it sooner. At the code defaults
# (gradient_steps 1, sac_net_width 256), a 12,000-step PointMass run took about 1.8x the CPU time
# of the previous 5-member, 200-step model (which took 225 s on one thread on a quiet machine);
# the figures are in methods/mbrl.py (benchmarks/control_perf.py).
default:
  sac_trainer: stacked  # seeds train together (methods/sac_block.py); see sac.yaml
  # SAC updates per real step: MBPO runs 20-40; 10 here, for cost on one core (provisional: to be
  # chosen on development seeds 1000+ with the same budget for every method). The same as swmpo's.
  gradient_steps: 10
presets:
  pretrained:
    # The ensemble trains on the offline dataset first (the data SWMPO's primitives see), so a
    # board separates "offline data helps" from "the FSM helps".
    pretrain_offline: true
smoke:
  gradient_steps: 2  # more than one update per real step, at a test's cost
pointmass:
  # SAC's network width, the same for every control method (sac.yaml): chosen on development
  # seeds 1000-1004 (quick, sac, UTD 1): width 64 vs 256 gave AUC -34.1 vs -33.9 and final return
  # -2.95 vs -0.88 (one width-64 seed at -10.6), at 2.7x less time a run.
  sac_net_width: 64
