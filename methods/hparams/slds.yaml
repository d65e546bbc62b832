# Hyperparameters of SLDSModes (methods/ssm_models.py) that differ from its code defaults.
# Sizes are set so a quick-profile run (toy-switching ~8.6k, pointmass ~11.5k transitions) fits
# its time limit on a loaded 2-core machine; max_fit_seconds is the safety net (runs keep the
# best restart so far), leaving time for the per-episode test posteriors.
default:
  max_train_steps: 20000
  max_fit_seconds: 420.0
pointmass:
  n_restarts: 2
  num_iters: 15
  max_fit_seconds: 600.0
