# Hyperparameters of ARHMMModes (methods/ssm_models.py) that differ from its code defaults.
# max_fit_seconds keeps a fit inside the quick profile's limit (toy 600 s, others 900 s) with
# time left for prediction; the harness limit still applies.
default:
  max_train_steps: 20000
  max_fit_seconds: 480.0
