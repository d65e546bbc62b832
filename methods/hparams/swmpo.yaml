# Per-env hyperparameters of SWMPO (methods/swmpo/method.py) that differ from its code defaults.
# predicate_features is what the modes task's FSM reads on real episodes; the control task's world
# model is synthesised on control_predicate_features ("transition", the only value a rollout has in
# full: methods/swmpo/fsm.py module doc), so setting predicate_features here leaves control unchanged.
toy-switching:
  # A switching linear system: linear primitives (no hidden layer), the model class of the env and
  # of hmm/arhmm here. Quick, 5 seeds: 0.9999 mean levenshtein accuracy; with the default MLPs 0.9997
  # (their few errors are single steps near the active layout's boundary, where the MLPs extrapolate).
  primitive_depth: 0
pointmass:
  # bench tune: study records/tune/v2/swmpo-pointmass-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.9975; confirmed on dev seeds 1002, 1003, 1004: trials 0, 3, 7, kept trial 7 (mean over 5 seeds 0.9971)
  beta: 0.0010354723651841776
  eps_quantile: 0.051622739086813245
  eq1_epochs: 96.92765410314682
  n_restarts: 5
  primitive_epochs: 29.45746916735228
  z_dim: 3
  # Positions and the goal vector carry no dynamics (as for hmm); with them the primitives learn
  # each mode only where the offline layouts put it (quick, seeds 0-2, best-primitive labels on
  # the held-out layout: 0.959 mean accuracy with all dims, 0.993 with the velocities, the env's
  # dynamics_dims).
  obs_dims: dynamics
  # SAC's network width, control only, the same for every control method (sac.yaml): chosen on development
  # seeds 1000-1004 (quick, sac, UTD 1): width 64 vs 256 gave AUC -34.1 vs -33.9 and final return
  # -2.95 vs -0.88 (one width-64 seed at -10.6), at 2.7x less time a run.
  sac_net_width: 64
multi-pointmass:
  # As pointmass (the error dims, beyond the paper, are the preset error-dynamics).
  obs_dims: dynamics
search_space:  # bench tune (bench/tune.py): only the paper's stages' knobs, so a tuned default stays the paper's algorithm
  z_dim: {type: int, low: 1, high: 4}
  beta: {type: float, low: 1.0e-4, high: 1.0e-1, log: true}
  eq1_epochs: {type: float, low: 20.0, high: 120.0}
  primitive_epochs: {type: float, low: 20.0, high: 80.0}
  eps_quantile: {type: float, low: 0.01, high: 0.2}
  n_restarts: {type: int, low: 1, high: 5}
salamander:
  # bench tune: study records/tune/v2/swmpo-salamander-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.6592; confirmed on dev seeds 1002, 1003, 1004: trials 0, 3, 5, 10, kept trial 5 (mean over 5 seeds 0.7333)
  beta: 0.077166517967375
  eps_quantile: 0.011999223819980101
  eq1_epochs: 65.80820850030871
  n_restarts: 4
  primitive_epochs: 32.44251646048663
  z_dim: 1
lidar-racing:
  # bench tune: study records/tune/v2/swmpo-lidar-racing-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.5770; confirmed on dev seeds 1002, 1003, 1004: trials 0, 5, 6, kept trial 5 (mean over 5 seeds 0.6014)
  beta: 0.0867000200459044
  eps_quantile: 0.11367434392418024
  eq1_epochs: 103.4535478348635
  n_restarts: 5
  primitive_epochs: 56.415791356125226
  z_dim: 3
  # SAC's network width, control only, the same for every control method (sac.yaml): chosen on development seeds
  # 1000-1002 (quick, sac, UTD 1): width 64 vs 256 gave mean AUC 48.1 vs 49.4 and final return 84.7 vs
  # 72.4, at 3.8x less time a block (124 s vs 475 s for the 3 seeds).
  sac_net_width: 64
bipedal-hardcore:
  # bench tune: study records/tune/v2/swmpo-bipedal-hardcore-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.5170; confirmed on dev seeds 1002, 1003, 1004: trials 0, 7, 14, kept trial 14 (mean over 5 seeds 0.4745)
  beta: 0.018104293933430934
  eps_quantile: 0.015893154112729638
  eq1_epochs: 107.33558656352213
  n_restarts: 5
  primitive_epochs: 70.40332166037757
  z_dim: 4
# Named configurations beyond the paper's algorithm (bench run --preset NAME; methods/swmpo/method.py
# documents each hyperparameter). A preset is applied over the env entry, and --set over it.
presets:
  dynamics-focus:
    # The networks read and score the dims that carry the dynamics only (lidar-racing: the car's speed
    # and yaw rate, not the LiDAR ranges), 8 restarts and 8 hard-EM rounds, the FSM synthesised from all
    # unlabelled data; Eq. 1 and the primitives at the code's budgets.
    obs_dims: dynamics
    error_dims: dynamics
    n_restarts: 8
    refine_rounds: 8
    synthesis_data: all
    beta: 0.001
    eps_quantile: 0.05
    eq1_epochs: 60.0
    primitive_epochs: 40.0
    z_dim: 2
  dynamics-restarts:
    # dynamics-focus with 16 restarts: its failures on lidar-racing are Eq. 1 initialisations that hard EM
    # cannot escape (methods/swmpo/NOTES.md, n_restarts), and the restart of lowest error is kept from twice
    # as many. Chosen on dev seeds (quick, records/dev): 1000 / 1001 / 1003 / 1004 at 0.939 / 0.993 / 0.897 /
    # 0.961 (mean 0.948) against dynamics-focus's 0.761 / 0.915 / 0.897 / 0.992 (0.891), at ~2x the time a run.
    base: dynamics-focus
    n_restarts: 16
  dynamics-sticky:
    # dynamics-restarts decoded by the sticky chain of residual-sticky (switch_rate 0.01, temperature
    # 0.1) instead of the labels' own rate: the same fit (the stage accuracies and the kept restart equal
    # dynamics-restarts' on every dev seed), whose refined labels switch every 5-8 steps where lidar-racing's
    # surfaces last 75-183. Chosen on dev seeds (quick, records/dev): 1000 / 1001 / 1003 / 1004 at 0.9945 /
    # 1.000 / 0.9365 / 0.9885 (mean 0.980) against dynamics-restarts' 0.939 / 0.993 / 0.897 / 0.961 (0.948).
    base: dynamics-restarts
    switch_rate: 0.01
    viterbi_temperature: 0.1
  residual-sticky:
    # Stage 2 clusters a monolithic model's windowed residuals instead of Eq. 1's soft modes, one
    # re-partition by the primitives' windowed errors, decoded by a sticky chain.
    base: residual
    repartition_rounds: 1
    n_restarts: 1
    switch_rate: 0.01
    viterbi_temperature: 0.1
  sticky:
    # The paper's fit decoded by a sticky chain (switch_rate 0.03, viterbi_temperature 0.1) instead of the
    # synthesis labels' own rate. Chosen on bouncing-ball dev seeds (quick, records/dev): 1000-1003 at 0.982
    # (rate 0.01: 0.973; default 0.944), confirmed on 1004-1007 at 0.967 against the default's 0.940; Viterbi
    # training there raised the refined labels (0.86-0.89 -> 0.93-0.98) but not the test (0.80-0.93).
    switch_rate: 0.03
    viterbi_temperature: 0.1
  residual-restarts:
    # residual-sticky from 3 restarts (the residual k-means, primitives and re-partition of each), the one of
    # lowest error kept: one restart's k-means occasionally splits cheetah-terrain wrongly (dev seed 1013: k-means
    # stage 0.798, 0.806; untouched seed 106: 0.649). Chosen on dev seeds 1010-1039 (quick, records/dev): mean 0.9777
    # (min 0.953) against residual-sticky's 0.9728 (min 0.806), the same on the other 29 seeds (paired mean
    # difference 0.000 without 1013), at 2.7x the time a run (38 s vs 14 s); 5 restarts on 1000-1009 0.9721 vs 0.9769.
    base: residual-sticky
    n_restarts: 3
  residual:
    # The residual partition alone.
    partition_input: residual
  history:
    # A delay embedding [o_t, o_t - o_{t-1}, o_{t-1} - o_{t-2}] for an observation that hides part of the
    # state, with linear primitives.
    history: 3
    primitive_depth: 0
  history-sticky:
    # history refined by Viterbi training: 15 hard-EM rounds that relabel by the sticky chain (refine_assign
    # viterbi) at switch_rate 0.05 (three-mode's segments last 6-20 steps and often repeat their mode), the
    # same chain decoding. Chosen on dev seeds 1000-1005 (quick, records/dev): mean 0.859 against history's
    # 0.744 (1000-1003), 8 rounds 0.852, the decoder's rate alone 0.808 (methods/swmpo/NOTES.md, refine_assign).
    base: history
    refine_assign: viterbi
    refine_rounds: 15
    switch_rate: 0.05
  error-dynamics:
    # Errors on the env's dynamics dims only (multi-pointmass: the agent's own velocity; the other
    # agent's slots change with the other agent's mode).
    error_dims: dynamics
  error-dynamics-sticky:
    # error-dynamics refined by Viterbi training (refine_assign viterbi, 8 hard-EM rounds) on the sticky chain of
    # residual-sticky (switch_rate 0.01, viterbi_temperature 0.1), which also decodes. Chosen on multi-pointmass
    # dev seeds 1000-1003 (quick, records/dev): 0.961 against error-dynamics' 0.848 (the sticky decoder alone
    # 0.858, switch_rate 0.03 alone 0.848); confirmed on 1004-1007: 0.964 against 0.786, higher on all eight seeds
    # (the refined labels 0.65-0.90 -> 0.88-0.98).
    base: error-dynamics
    refine_assign: viterbi
    refine_rounds: 8
    switch_rate: 0.01
    viterbi_temperature: 0.1
# Each env's best known configuration (bench run --preset best); the leaderboard's rows show the numbers.
best:
  lidar-racing: dynamics-sticky
  salamander: residual-sticky
  # Chosen on dev seeds 1000-1002 (records/dev, quick): residual-sticky 0.978 mean levenshtein accuracy,
  # residual with the same sticky decoder (switch_rate 0.01, viterbi_temperature 0.1) 0.978, residual
  # alone 0.893 (the same fit as the sticky one, another decoder), residual with switch_rate 0.002 0.940;
  # then 3 restarts of it on dev seeds 1010-1039 (residual-restarts' comment).
  cheetah-terrain: residual-restarts
  three-mode: history-sticky
  multi-pointmass: error-dynamics-sticky
  bouncing-ball: sticky
# Smoke-profile budgets (the test suite's runs), applied over the env entry and any preset.
smoke:
  n_restarts: 1
  refine_rounds: 1
  max_steps: 300
  gradient_steps: 2  # control: more than one update per real step, at a test's cost
default:
  # Control only (the modes task reads none of these).
  sac_trainer: stacked  # seeds train together (methods/sac_block.py); see sac.yaml
  # The update ratio and the model schedule of the quick matrix, the same as mbrl's (mbrl.yaml says why:
  # set by cost, not chosen on development seeds).
  gradient_steps: 3
  model_update_every: 1000
  rollout_batch_size: 1600
cheetah-terrain:
  # bench tune: study records/tune/v2/swmpo-cheetah-terrain-quick.journal, 12 trials, quick profile, dev seeds 1000, 1001, best mean levenshtein_accuracy 0.6703; confirmed on dev seeds 1002, 1003, 1004: trials 0, 4, 8, 9, kept trial 8 (mean over 5 seeds 0.6291)
  beta: 0.01183068621218196
  eps_quantile: 0.19574132382622556
  eq1_epochs: 87.34559747907366
  n_restarts: 5
  primitive_epochs: 64.3335384091524
  z_dim: 1
  # SAC's network width, control only, the same for every control method (sac.yaml), set by cost against the
  # development seeds: on seeds 1000-1002 (quick, sac, UTD 1) width 256 did better than 64 (mean AUC 95.2
  # vs 67.8, final return 162.5 vs 142.1) at 4.2x the time (525 s vs 125 s for the 3 seeds); at 256 the
  # quick matrix's cheetah rows alone would take ~6 core-hours here. Run 256 with --set sac_net_width=256.
  sac_net_width: 64
