# Per-env hyperparameters of SACAgent (methods/sac.py), keyed by env id (a `default:` entry for
# all envs); only what differs from the code defaults (SAC_DEFAULTS).
# Every control method shares the SAC settings with the same names and defaults, so an override
# here should be made for mbrl and swmpo too, or the comparison changes two things at once
# (tests/test_control.py checks it). The one exception is the update ratio, gradient_steps: sac's
# default row is SAC's own, 1 update per real step; the model-based methods run 3, and the
# model-utd preset is sac at their ratio, so a board separates "more updates" from "a model".
default:
  # Seeds of a configuration train together in one process (methods/sac_block.py); a seed's record
  # is the one it gets alone. The code default, sac_trainer=sb3, is Stable-Baselines3's SAC, the
  # reference, and what every control record made before the stacked trainer used.
  sac_trainer: stacked
presets:
  model-utd:
    # The fairness control (cf. REDQ, DroQ): SAC at the model-based methods' update ratio
    # (mbrl.yaml, swmpo.yaml default gradient_steps), on real data only.
    gradient_steps: 3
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
