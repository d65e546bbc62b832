# Hyperparameters of ARHMMModes (methods/ssm_models.py) that differ from its code defaults.
# max_fit_seconds keeps a fit inside the quick profile's limit (toy 600 s, others 900 s) with
# time left for prediction; the harness limit still applies.
default:
  max_train_steps: 20000
  max_fit_seconds: 480.0
search_space:  # bench tune (bench/tune.py); the same for every env
  kappa: {type: float, low: 1.0, high: 1000.0, log: true}
  num_em_iters: {type: int, low: 20, high: 100}
  n_restarts: {type: int, low: 1, high: 4}
  lags: {type: int, low: 1, high: 6}  # the autoregression's order
salamander:
  # bench tune: study records/tune/v2/arhmm-salamander-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.8872; confirmed on dev seeds 1002, 1003, 1004: trials 0, 4, 10, 11, kept trial 11 (mean over 5 seeds 0.8381)
  kappa: 2.511656540952971
  lags: 2
  n_restarts: 2
  num_em_iters: 21
lidar-racing:
  # bench tune: study records/tune/v2/arhmm-lidar-racing-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.4627; confirmed on dev seeds 1002, 1003, 1004: trials 0, 8, 10, 11, kept trial 8 (mean over 5 seeds 0.4897)
  kappa: 480.59574705348183
  lags: 5
  n_restarts: 1
  num_em_iters: 66
bipedal-hardcore:
  # bench tune: study records/tune/v2/arhmm-bipedal-hardcore-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.4644; confirmed on dev seeds 1002, 1003, 1004: trials 0, 5, 6, 11, kept trial 11 (mean over 5 seeds 0.4691)
  kappa: 684.5232438600044
  lags: 6
  n_restarts: 1
  num_em_iters: 45
cheetah-terrain:
  # bench tune: study records/tune/v2/arhmm-cheetah-terrain-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.5063; confirmed on dev seeds 1002, 1003, 1004: trials 0, 7, 8, 11, kept trial 11 (mean over 5 seeds 0.4837)
  kappa: 954.1545751687861
  lags: 4
  n_restarts: 1
  num_em_iters: 21
three-mode:
  # Chosen on dev seeds 1000, 1001 (quick profile, records/dev): lags 1-6 gave mean levenshtein_accuracy
  # 0.607, 0.597, 0.746, 0.745, 0.736, 0.679; the smallest of the best. A 2-D latent seen through a 1-D,
  # mode-dependent emission: an AR(1) on the observation cannot represent it, an AR(3) approximates it.
  lags: 3
# Smoke-profile budgets (the test suite's runs), applied over the env entries (bench/hparams.py).
smoke:
  n_restarts: 1
  num_em_iters: 10
pointmass:
  # bench tune: study records/tune/v2/arhmm-pointmass-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.9958; confirmed on dev seeds 1002, 1003, 1004: trials 0, 3, 5, 9, kept trial 9 (mean over 5 seeds 0.8259)
  kappa: 350.87427670113175
  lags: 2
  n_restarts: 1
  num_em_iters: 94
