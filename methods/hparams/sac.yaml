# Per-env hyperparameters of SACAgent (methods/sac.py), keyed by env id (a `default:` entry for
# all envs); only what differs from the code defaults (SAC_DEFAULTS), none so far.
# Every control method shares the SAC settings with the same names and defaults, so an override
# here should be made for mbrl and swmpo too, or the comparison changes two things at once.
