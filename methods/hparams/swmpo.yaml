# Per-env hyperparameters of SWMPO (methods/swmpo/method.py) that differ from its code defaults.
toy-switching:
  # A switching linear system: linear primitives (no hidden layer), the model class of the env and
  # of hmm/arhmm here. Quick, 5 seeds: 0.9999 mean levenshtein accuracy; with the default MLPs 0.9997
  # (their few errors are single steps near the active layout's boundary, where the MLPs extrapolate).
  primitive_depth: 0
pointmass:
  # Positions and the goal vector carry no dynamics (as for hmm); with them the primitives learn
  # each mode only where the offline layouts put it (quick, seeds 0-2, best-primitive labels on
  # the held-out layout: 0.959 mean accuracy with all dims, 0.993 with the velocities, the env's
  # dynamics_dims).
  obs_dims: dynamics
multi-pointmass:
  # As pointmass; and the errors on the agent's own velocity only: the other agent's slots change
  # with the other agent's mode (quick, seed 0: 0.48 levenshtein accuracy with all dims, 0.58 with
  # obs_dims only, 0.92 with both on the env's dynamics_dims).
  obs_dims: dynamics
  error_dims: dynamics
search_space:  # bench tune (bench/tune.py): only the paper's stages' knobs, so a tuned default stays the paper's algorithm
  z_dim: {type: int, low: 1, high: 4}
  beta: {type: float, low: 1.0e-4, high: 1.0e-1, log: true}
  eq1_epochs: {type: float, low: 20.0, high: 120.0}
  primitive_epochs: {type: float, low: 20.0, high: 80.0}
  eps_quantile: {type: float, low: 0.01, high: 0.2}
  n_restarts: {type: int, low: 1, high: 5}
salamander:
  # bench tune: study swmpo-salamander-quick.journal, 6 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.6133
  beta: 0.013981961408994055
  eps_quantile: 0.09049441187439189
  eq1_epochs: 80.27633760716438
  n_restarts: 4
  primitive_epochs: 52.692990979813814
  z_dim: 3
lidar-racing:
  # bench tune: study swmpo-lidar-racing-quick.journal, 6 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.5710
  beta: 0.013981961408994055
  eps_quantile: 0.09049441187439189
  eq1_epochs: 80.27633760716438
  n_restarts: 4
  primitive_epochs: 52.692990979813814
  z_dim: 3
bipedal-hardcore:
  # bench tune: study swmpo-bipedal-hardcore-quick.journal, 6 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.5104
  beta: 0.04074144654166233
  eps_quantile: 0.09768107882805704
  eq1_epochs: 117.8618342232764
  n_restarts: 4
  primitive_epochs: 67.94951385300342
  z_dim: 4
