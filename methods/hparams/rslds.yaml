# Hyperparameters of RSLDSModes (methods/ssm_models.py) that differ from its code defaults.
# Recurrent transitions make each Laplace-EM iteration ~3x dearer than plain SLDS, so fewer
# restarts and iterations fit the quick profile's limit; max_fit_seconds is the safety net.
default:
  n_restarts: 2
  num_iters: 15
  max_train_steps: 20000
  max_fit_seconds: 420.0
pointmass:
  max_fit_seconds: 600.0
