# Per-env hyperparameters of OracleModes; keys are __init__ arguments.
default: {}
