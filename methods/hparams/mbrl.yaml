# Per-env hyperparameters of MBRL (methods/mbrl.py), keyed by env id (a `default:` entry for all
# envs); only what differs from the code defaults. model_train_steps (500) caps the Adam steps of
# one model update; early stopping (model_patience 5) often ends it sooner. At the code defaults
# (gradient_steps 1, sac_net_width 256), a 12,000-step PointMass run took about 1.8x the CPU time
# of the previous 5-member, 200-step model (which took 225 s on one thread on a quiet machine);
# the figures are in methods/mbrl.py (benchmarks/control_perf.py).
default:
  sac_trainer: stacked  # seeds train together (methods/sac_block.py); see sac.yaml
  # The update ratio and the model schedule of the quick matrix, the same as swmpo's (swmpo.yaml), set by
  # cost, not chosen on development seeds (no other value was compared). MBPO runs 20 SAC updates per real
  # step (mbrl-lib's mbpo configs 10-40) and refits its ensemble every 250 steps. Here an ensemble fit costs
  # ~5 s on one core at pointmass's quick data (10-seed quick pointmass at 10 updates and a fit every 250
  # steps: ~16,000 core-s for pointmass alone, over the issue's 3-hour target for the whole matrix).
  gradient_steps: 3
  # Refit and refill every 1000 real steps with 4x the rollouts, so the rollouts per real step (1.6) stay the
  # loop's default; each model transition is then sampled ~15 times by SAC, MBPO's ~12 (400 rollouts of
  # horizon 1 a step against 20 x 256 x 0.95 model samples).
  model_update_every: 1000
  rollout_batch_size: 1600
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
lidar-racing:
  # SAC's network width, the same for every control method (sac.yaml): chosen on development seeds
  # 1000-1002 (quick, sac, UTD 1): width 64 vs 256 gave mean AUC 48.1 vs 49.4 and final return 84.7 vs
  # 72.4, at 3.8x less time a block (124 s vs 475 s for the 3 seeds).
  sac_net_width: 64
cheetah-terrain:
  # SAC's network width, the same for every control method (sac.yaml), set by cost against the
  # development seeds: on seeds 1000-1002 (quick, sac, UTD 1) width 256 did better than 64 (mean AUC 95.2
  # vs 67.8, final return 162.5 vs 142.1) at 4.2x the time (525 s vs 125 s for the 3 seeds); at 256 the
  # quick matrix's cheetah rows alone would take ~6 core-hours here. Run 256 with --set sac_net_width=256.
  sac_net_width: 64
