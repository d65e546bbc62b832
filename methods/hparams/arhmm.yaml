# Per-env hyperparameters of ARHMMModes (methods/ssm_models.py); keys are __init__ arguments.
# max_fit_seconds keeps a fit inside the quick profile's limit (toy 600 s, others 900 s) with
# time left for prediction; the harness limit still applies.
default:
  n_restarts: 3
  num_em_iters: 50
  kappa: 100.0
  max_train_steps: 20000
  max_fit_seconds: 480.0
