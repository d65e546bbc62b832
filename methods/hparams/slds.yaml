# Per-env hyperparameters of SLDSModes (methods/ssm_models.py); keys are __init__ arguments.
# Sizes are set so a quick-profile run (toy-switching ~8.6k, pointmass ~11.5k transitions) fits
# its time limit on a loaded 2-core machine; max_fit_seconds is the safety net (runs keep the
# best restart so far), leaving time for the per-episode test posteriors.
default:
  n_restarts: 3
  num_iters: 25
  init_em_iters: 25
  emission_variance: 0.001
  learn_emissions: true
  posterior_iters: 10
  max_train_steps: 20000
  max_fit_seconds: 420.0
pointmass:
  n_restarts: 2
  num_iters: 15
  max_fit_seconds: 600.0
