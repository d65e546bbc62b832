# Per-env hyperparameters of HMMModes; keys are __init__ arguments.
default:
  covariance_type: full
  n_iter: 100
  tol: 0.001
  n_restarts: 3
  include_obs: true
