# Hyperparameters of RSLDSModes (methods/ssm_models.py) that differ from its code defaults.
# Recurrent transitions make each Laplace-EM iteration ~3x dearer than plain SLDS, so fewer
# restarts and iterations fit the quick profile's limit; max_fit_seconds is the safety net.
default:
  n_restarts: 2
  num_iters: 15
  max_train_steps: 20000
  max_fit_seconds: 420.0
pointmass:
  # bench tune: study records/tune/v2/rslds-pointmass-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.9823; confirmed on dev seeds 1002, 1003, 1004: trials 0, 7, 10, 11, kept trial 10 (mean over 5 seeds 0.8785)
  emission_variance: 0.0046775792088634815
  latent_dim: 4
  n_restarts: 1
  num_iters: 40
  max_fit_seconds: 600.0
salamander:
  # bench tune: study records/tune/v2/rslds-salamander-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.9093; confirmed on dev seeds 1002, 1003, 1004: trials 0, 4, 12, kept trial 4 (mean over 5 seeds 0.8328)
  emission_variance: 0.00130725047139155
  n_restarts: 3
  num_iters: 20
  # Seed 0 with 420 s hit the 600 s run limit (RunTimeout): the test posteriors need the rest
  # (35 dims, 10 episodes of 600 steps); 300 s leaves them about 300 s (quick seeds 0-9 at
  # this budget with two processes on the box: 378-587 s a run, all ok; a third process pushed
  # three of them past 600 s).
  max_fit_seconds: 300.0
bipedal-hardcore:
  # bench tune: study rslds-bipedal-hardcore-quick.journal, 6 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.4610
  emission_variance: 0.013981961408994055
  num_iters: 27
  # Seed 0 at the default (420 s, 20000 steps) hit the 900 s run limit (RunTimeout): the clock is
  # read only between 5-iteration chunks, and a chunk on 20000 steps of 24 dims and 4 modes
  # overshoots by minutes. Half the steps halve each iteration; 300 s leaves room for the chunk
  # in flight and the test posteriors (quick seed 0 at this budget: 574 s, ok).
  max_train_steps: 10000
  max_fit_seconds: 300.0
search_space:  # bench tune (bench/tune.py); the same for every env
  num_iters: {type: int, low: 10, high: 40}
  emission_variance: {type: float, low: 1.0e-4, high: 1.0e-1, log: true}
  n_restarts: {type: int, low: 1, high: 3}
  # null: the observation's size (as every record so far); 2-8: a latent of its own size, as the ssm
  # examples and REDSDS give their SLDS baselines (e.g. bouncing ball x_dim 4 for obs_dim 1)
  latent_dim: {type: categorical, choices: [null, 2, 4, 8]}
lidar-racing:
  # bench tune: study rslds-lidar-racing-quick.journal, 6 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.3995 (the values the env inherits: n_restarts 2, num_iters 15)
# Smoke-profile budgets (the test suite's runs), applied over the env entries (bench/hparams.py).
smoke:
  n_restarts: 1
  num_iters: 5
  init_em_iters: 5
