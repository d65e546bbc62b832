# Hyperparameters of SLDSModes (methods/ssm_models.py) that differ from its code defaults.
# Sizes are set so a quick-profile run (toy-switching ~8.6k, pointmass ~11.5k transitions) fits
# its time limit on a loaded 2-core machine; max_fit_seconds is the safety net (runs keep the
# best restart so far), leaving time for the per-episode test posteriors.
default:
  max_train_steps: 20000
  max_fit_seconds: 420.0
pointmass:
  # bench tune: study records/tune/v2/slds-pointmass-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.8774; confirmed on dev seeds 1002, 1003, 1004: trials 0, 9, 10, 11, kept trial 11 (mean over 5 seeds 0.9226)
  emission_variance: 0.0016439639490027165
  latent_dim: 4
  num_iters: 38
  max_fit_seconds: 600.0
salamander:
  # bench tune: study records/tune/v2/slds-salamander-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.8421; confirmed on dev seeds 1002, 1003, 1004: trials 0, 4, 7, 11, kept trial 4 (mean over 5 seeds 0.8075)
  emission_variance: 0.00010844707618889973
  latent_dim: 2
  n_restarts: 2
  num_iters: 11
  # The fit budget was set for the observation-sized latent (35 dims), whose seed 0 with 420 s hit the
  # 600 s run limit (RunTimeout) in the test posteriors; 300 s left them about 300 s (quick seeds 0-9:
  # 374-538 s a run, all ok). With latent_dim 2 a run takes ~27 s, so it is only a safety net now.
  max_fit_seconds: 300.0
search_space:  # bench tune (bench/tune.py); the same for every env
  num_iters: {type: int, low: 10, high: 40}
  emission_variance: {type: float, low: 1.0e-4, high: 1.0e-1, log: true}
  n_restarts: {type: int, low: 1, high: 3}
  # null: the observation's size (as every record so far); 2-8: a latent of its own size, as the ssm
  # examples and REDSDS give their SLDS baselines (e.g. bouncing ball x_dim 4 for obs_dim 1)
  latent_dim: {type: categorical, choices: [null, 2, 4, 8]}
lidar-racing:
  # bench tune: study records/tune/v2/slds-lidar-racing-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.6170; confirmed on dev seeds 1002, 1003, 1004: trials 0, 8, 10, 12, kept trial 10 (mean over 5 seeds 0.5422)
  emission_variance: 0.058852110673431796
  latent_dim: 4
  n_restarts: 2
  num_iters: 10
bipedal-hardcore:
  # bench tune: study records/tune/v2/slds-bipedal-hardcore-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.5779; confirmed on dev seeds 1002, 1003, 1004: trials 0, 7, 8, 12, kept trial 7 (mean over 5 seeds 0.4870)
  emission_variance: 0.050548743824963466
  latent_dim: 8
  n_restarts: 2
  num_iters: 11
# Smoke-profile budgets (the test suite's runs), applied over the env entries (bench/hparams.py).
smoke:
  n_restarts: 1
  num_iters: 5
  init_em_iters: 5
cheetah-terrain:
  # bench tune: study records/tune/v2/slds-cheetah-terrain-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.6615; confirmed on dev seeds 1002, 1003, 1004: trials 0, 7, 8, 11, kept trial 7 (mean over 5 seeds 0.6638)
  emission_variance: 0.09603979143855795
  latent_dim: 4
  n_restarts: 1
  num_iters: 18
