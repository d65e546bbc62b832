# Per-env hyperparameters of RandomModes; keys are __init__ arguments.
default:
  stickiness: 0.95
