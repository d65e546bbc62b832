# Per-env hyperparameters of HMMModes; keys are __init__ arguments.
default:
  covariance_type: full
  n_iter: 100
  tol: 0.001
  n_restarts: 3
  include_obs: true
pointmass:
  # Positions and the goal vector carry no dynamics; with them EM splits the map by place
  # (quick, seeds 1-2: 0.41 / 0.39 levenshtein accuracy with all dims, 0.99 / 0.99 with these).
  obs_dims: [2, 3]
