# Hyperparameters of RSLDSModes (methods/ssm_models.py) that differ from its code defaults.
# Fits are bounded by iterations, not by a wall-clock budget (max_fit_seconds): with the analytic
# transition M-step (methods/_ssm_recurrent.py) they run what num_iters and n_restarts say, and a
# seed scores the same on any machine (methods/NOTES-ssm.md). A fit too dear for the quick profile's
# time limit fails with RunTimeout, in the records, instead of scoring what a machine's pace bought.
default:
  n_restarts: 2
  num_iters: 15
  max_train_steps: 20000
pointmass:
  # bench tune: study records/tune/v2/rslds-pointmass-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.9823; confirmed on dev seeds 1002, 1003, 1004: trials 0, 7, 10, 11, kept trial 10 (mean over 5 seeds 0.8785)
  emission_variance: 0.0046775792088634815
  latent_dim: 4
  n_restarts: 1
  num_iters: 40
salamander:
  # bench tune: study records/tune/v3-obs-size/rslds-salamander-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.9094; confirmed on dev seeds 1002, 1003, 1004: trials 0, 4, 11, kept trial 0 (mean over 5 seeds 0.8328)
  emission_variance: 0.00130725047139155
  n_restarts: 1
  num_iters: 5
  # Trial 0 is this entry (the v2 study's values as its budget-bound fits ran them: 5 iterations of one
  # restart); the iteration-bounded trials at the observation's size scored 0.888-0.909 on dev seeds
  # 1000-1001, and the v3 study of latents 2-8 (records/tune/v3/rslds-salamander-quick.journal) kept
  # latent 2, 13 x 1 at 0.7286 over the five dev seeds: not applied (methods/NOTES-ssm.md).
bipedal-hardcore:
  # bench tune: study records/tune/v3/rslds-bipedal-hardcore-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.5301; confirmed on dev seeds 1002, 1003, 1004: trials 0, 6, 10 and the current configuration, kept trial 6 (mean over 5 seeds 0.4852)
  emission_variance: 0.0008409022338544146
  latent_dim: 8
  n_restarts: 3
  # num_iters: the default's 15. The entry it replaced (the observation's size, 5 iterations of one
  # restart, the v2 study's values as its budget-bound fits ran them) scored 0.4283 over the same five
  # dev seeds (methods/NOTES-ssm.md). Half the default's steps halve each iteration (24 dims, 4 modes).
  max_train_steps: 10000
search_space:  # bench tune (bench/tune.py); search_space_by_env replaces some of it on three envs
  num_iters: {type: int, low: 10, high: 40}
  emission_variance: {type: float, low: 1.0e-4, high: 1.0e-1, log: true}
  n_restarts: {type: int, low: 1, high: 3}
  # null: the observation's size (as every record so far); 2-8: a latent of its own size, as the ssm
  # examples and REDSDS give their SLDS baselines (e.g. bouncing ball x_dim 4 for obs_dim 1)
  latent_dim: {type: categorical, choices: [null, 2, 4, 8]}
search_space_by_env:
  # lidar-racing, bipedal-hardcore: a latent of its own size only, since at the observation's size
  # (21 and 32 varying dims) a fit of the space's upper corner (40 iterations x 3 restarts) is far dearer
  # than the quick profile's time limit (900 s), and so is the old configuration: v3's lidar-racing
  # trial 0 (15 x 2 at 21 dims, 16600 steps) stopped with RunTimeout at 904 s on the slow box
  # (methods/NOTES-ssm.md). A timed-out trial scores 0 and costs the study 15 minutes.
  lidar-racing:
    latent_dim: {type: categorical, choices: [2, 4, 8]}
  salamander:
    # Latents 2-8 (the v3 study) scored below the observation's size; at its size (35 dims) an iteration
    # of one restart costs ~20 s on 20000 steps, so iterations x restarts stay at most 30 (~600 s a fit,
    # under the quick profile's 900 s with a margin for a slower machine).
    latent_dim: {type: categorical, choices: [null]}
    num_iters: {type: int, low: 5, high: 15}
    n_restarts: {type: int, low: 1, high: 2}
  bipedal-hardcore:
    latent_dim: {type: categorical, choices: [2, 4, 8]}
lidar-racing:
  # bench tune: study records/tune/v3/rslds-lidar-racing-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.7322; confirmed on dev seeds 1002, 1003, 1004: trials 0, 6, 9, 12, kept trial 9 (mean over 5 seeds 0.7342)
  emission_variance: 0.07456736657591488
  latent_dim: 8
  n_restarts: 3
  num_iters: 20
cheetah-terrain:
  # bench tune: study records/tune/v3/rslds-cheetah-terrain-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.6178; confirmed on dev seeds 1002, 1003, 1004: trials 0, 6, 8, 13, kept trial 6 (mean over 5 seeds 0.6017)
  emission_variance: 0.06100052035910122
  latent_dim: 4
  n_restarts: 3
  num_iters: 37
# Smoke-profile budgets (the test suite's runs), applied over the env entries (bench/hparams.py).
smoke:
  n_restarts: 1
  num_iters: 5
  init_em_iters: 5
