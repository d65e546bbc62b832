# Per-env hyperparameters of SWMPO (methods/swmpo/method.py); keys are __init__ arguments.
# Budgets are epochs clipped to [min_steps, max_steps] Adam steps per training call.
default:
  z_dim: 2
  eq1_width: 128
  eq1_depth: 2
  eq1_predictor: linear
  beta: 0.001
  eq1_epochs: 60.0
  primitive_width: 128
  primitive_depth: 2
  primitive_epochs: 40.0
  refine_rounds: 3
  refine_epochs: 15.0
  min_steps: 300
  max_steps: 8000       # 3000 undertrained Eq. 1 at 100k transitions (benchmarks/swmpo_perf.py: 0.920 vs 0.998)
  batch_size: 256
  lr: 0.001
  eps: null            # null: derived from the errors between primitives (pruning.default_eps)
  eps_quantile: 0.05
  predicate_features: transition+errors
  counterfactual_weight: 0.3
  tree_max_depth: 4
  tree_min_samples_leaf: 10
  decode: viterbi        # methods/swmpo/decoding.py; segment | track for the others
  viterbi_temperature: 0.5
  n_restarts: 3           # stages 1-3 from 3 seeds, kept by offline primitive error
toy-switching:
  # A switching linear system: linear primitives (no hidden layer), the model class of the env and
  # of hmm/arhmm here. Quick, 5 seeds: 0.9999 mean levenshtein accuracy; with the default MLPs 0.9997
  # (their few errors are single steps near the active layout's boundary, where the MLPs extrapolate).
  primitive_depth: 0
pointmass:
  # Positions and the goal vector carry no dynamics (as for hmm); with them the primitives learn
  # each mode only where the offline layouts put it (quick, seeds 0-2, best-primitive labels on
  # the held-out layout: 0.959 mean accuracy with all dims, 0.993 with these).
  obs_dims: [2, 3]
