# Per-env hyperparameters of HMMModes (methods/hmm.py) that differ from its code defaults.
pointmass:
  # Positions and the goal vector carry no dynamics; with them EM splits the map by place
  # (quick, seeds 1-2: 0.41 / 0.39 levenshtein accuracy with all dims, 0.99 / 0.99 with the
  # velocities, the env's dynamics_dims).
  obs_dims: dynamics
