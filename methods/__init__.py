"""Every suite method is registered here. Adding a method = one module + one ``register`` call
+ ``methods/hparams/<id>.yaml`` (keyed by env id with a ``default:`` entry)."""

from __future__ import annotations

from bench.registry import Registry
from bench.specs import MethodSpec

METHODS: Registry[MethodSpec] = Registry("method")
register = METHODS.register

register(MethodSpec("oracle", "methods.reference:OracleModes", sees_labels=True,
                    description="reference: returns the ground-truth modes (scores 1.0)"))
register(MethodSpec("random", "methods.reference:RandomModes",
                    description="reference: sticky random labels with the true mode count"))
register(MethodSpec("hmm", "methods.hmm:HMMModes",
                    description="hmmlearn GaussianHMM on standardised [o, a, o' - o]"))
register(MethodSpec("swmpo", "methods.swmpo:SWMPO", description="SWMPO: soft modes, primitives, pruned FSM"))
register(MethodSpec("slds", "methods.ssm_models:SLDSModes", extra="ssm",
                    description="ssm SLDS (latent dim = obs dim, actions as inputs), Laplace-EM, best-ELBO restarts"))
register(MethodSpec("rslds", "methods.ssm_models:RSLDSModes", extra="ssm",
                    description="ssm recurrent SLDS (state-dependent switching), Laplace-EM, best-ELBO restarts"))
register(MethodSpec("arhmm", "methods.ssm_models:ARHMMModes", extra="ssm",
                    description="ssm input-driven autoregressive HMM (sticky), EM, best-likelihood restarts"))
