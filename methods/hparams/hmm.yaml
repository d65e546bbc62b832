# Per-env hyperparameters of HMMModes (methods/hmm.py) that differ from its code defaults.
pointmass:
  # bench tune: study records/tune/v2/hmm-pointmass-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.9970; confirmed on dev seeds 1002, 1003, 1004: trials 0, 4, 9, kept trial 4 (mean over 5 seeds 0.8370)
  n_iter: 45
  n_restarts: 5
  # Positions and the goal vector carry no dynamics; with them EM splits the map by place
  # (quick, seeds 1-2: 0.41 / 0.39 levenshtein accuracy with all dims, 0.99 / 0.99 with the
  # velocities, the env's dynamics_dims).
  obs_dims: dynamics
multi-pointmass:
  # As pointmass, and the other agent's slots as well (quick, seed 0: 0.58 levenshtein accuracy
  # with all dims, 0.99 with the agent's own velocity, the env's dynamics_dims).
  obs_dims: dynamics
search_space:  # bench tune (bench/tune.py); the same for every env
  covariance_type: {type: categorical, choices: [full, diag]}
  n_iter: {type: int, low: 20, high: 200, log: true}
  n_restarts: {type: int, low: 1, high: 5}
  include_obs: {type: categorical, choices: [true, false]}
lidar-racing:
  # bench tune: study records/tune/v2/hmm-lidar-racing-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.4397; confirmed on dev seeds 1002, 1003, 1004: trials 0, 1, 7, kept trial 1 (mean over 5 seeds 0.4795)
  include_obs: false
  n_iter: 25
  n_restarts: 5
bipedal-hardcore:
  # bench tune: study records/tune/v2/hmm-bipedal-hardcore-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.4963; confirmed on dev seeds 1002, 1003, 1004: trials 0, 7, 10, 11, kept trial 10 (mean over 5 seeds 0.4827)
  covariance_type: diag
  include_obs: false
  n_iter: 69
  n_restarts: 1
salamander:
  # bench tune: study records/tune/v2/hmm-salamander-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.8347; confirmed on dev seeds 1002, 1003, 1004: trials 0, 3, 4, 11, kept trial 0 (mean over 5 seeds 0.8319)
cheetah-terrain:
  # bench tune: study records/tune/v2/hmm-cheetah-terrain-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.3673; confirmed on dev seeds 1002, 1003, 1004: trials 0, 1, 3, 10, kept trial 10 (mean over 5 seeds 0.3748)
  n_iter: 20
  n_restarts: 2
