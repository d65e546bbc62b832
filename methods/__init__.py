"""Every suite method is registered here. Adding a method = one module + one ``register`` call
+ (optionally) ``methods/hparams/<id>.yaml``, keyed by env id, holding only what differs from the
code's defaults.

A method outside the suite registers the same way from a plugin (``bench.plugins``), or runs
unregistered by its class path, ``"package.module:Class"`` (``class_spec``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bench.registry import Registry, UnknownIdError, load_entry_point
from bench.specs import MethodSpec
from methods._ssm import INSTALL_HINT as SSM_INSTALL_HINT

HPARAMS_DIR = Path(__file__).resolve().parent / "hparams"
# capability -> the methods a class must have for it (the contract of methods/base.py)
CAPABILITY_METHODS = {"modes": ("fit", "predict_modes"), "control": ("learn", "act")}


def class_spec(path: str) -> MethodSpec:
    """The spec of a one-off method class named by its path ``"package.module:Class"``: its
    capabilities are those whose methods it has, its hyperparameters its code defaults."""
    try:
        cls = load_entry_point(path)
    except (ImportError, AttributeError, ValueError) as exc:
        raise UnknownIdError(f"unknown method {path!r}: cannot load it as module:Class ({type(exc).__name__}: "
                             f"{exc})") from None
    capabilities = tuple(c for c, needs in CAPABILITY_METHODS.items() if all(hasattr(cls, n) for n in needs))
    if not isinstance(cls, type) or not capabilities:
        raise UnknownIdError(f"method {path!r} is not a method class: it needs fit and predict_modes (modes) "
                             f"or learn and act (control)")
    doc = (cls.__doc__ or "").strip().splitlines()
    return MethodSpec(path, path, capabilities=capabilities, description=doc[0] if doc else "")


METHODS: Registry[MethodSpec] = Registry("method", resolve=class_spec)


def register(spec: MethodSpec) -> MethodSpec:
    """Register a method; its hyperparameter file defaults to ``hparams/<id>.yaml`` if present."""
    if spec.hparams_file is None and (HPARAMS_DIR / f"{spec.id}.yaml").exists():
        spec = dataclasses.replace(spec, hparams_file=str(HPARAMS_DIR / f"{spec.id}.yaml"))
    return METHODS.register(spec)


SSM = {"extra": "ssm", "extra_module": "ssm", "install_hint": SSM_INSTALL_HINT}

register(MethodSpec("oracle", "methods.reference:OracleModes", sees_labels=True, reference="exact",
                    description="reference: returns the ground-truth modes (scores 1.0)"))
register(MethodSpec("supervised", "methods.supervised:SupervisedModes", train_labels=True, reference="ceiling",
                    added_params={"decode": "independent"},
                    description="reference ceiling: QDA or forest on labelled offline [o, a, o' - o]"))
register(MethodSpec("random", "methods.reference:RandomModes", reference="floor",
                    description="reference: sticky random labels with the true mode count"))
# added_params: hyperparameters added after committed records of the method were made, with the
# value those runs had (bench.hparams.canonical).
register(MethodSpec("hmm", "methods.hmm:HMMModes", added_params={"decode": "viterbi"},
                    description="hmmlearn GaussianHMM on standardised [o, a, o' - o]"))
register(MethodSpec("swmpo", "methods.swmpo:SWMPO", capabilities=("modes", "control"),
                    added_params={"error_dims": None, "refine_assign": "error", "switch_rate": None,
                                  "synthesis_data": "active", "eq1_window": 1,
                                  "restart_select": "error", "partition_input": "eq1", "residual_window": 181,
                                  "repartition_rounds": 0, "history": 1, "sac_trainer": "sb3"},
                    description="SWMPO: soft modes, primitives, pruned FSM; control: MBPO in the FSM"))
register(MethodSpec("sac", "methods.sac:SACAgent", capabilities=("control",),
                    added_params={"sac_trainer": "sb3"},
                    description="SAC on the real env (model-free); stacked seeds, or Stable-Baselines3 by sac_trainer"))
register(MethodSpec("mbrl", "methods.mbrl:MBRL", capabilities=("control",),
                    added_params={"sac_trainer": "sb3"},
                    description="MBPO with a monolithic MLP-ensemble world model trained online"))
register(MethodSpec("slds", "methods.ssm_models:SLDSModes", **SSM, added_params={"latent_dim": None},
                    description="ssm SLDS (latent dim latent_dim, default obs dim; actions as inputs), Laplace-EM, "
                                "best-ELBO restarts"))
register(MethodSpec("rslds", "methods.ssm_models:RSLDSModes", **SSM, added_params={"latent_dim": None},
                    description="ssm recurrent SLDS (state-dependent switching), Laplace-EM, best-ELBO restarts"))
register(MethodSpec("arhmm", "methods.ssm_models:ARHMMModes", **SSM, added_params={"lags": 1},
                    description="ssm input-driven autoregressive HMM (sticky), EM, best-likelihood restarts"))
