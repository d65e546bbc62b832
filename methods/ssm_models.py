"""slds, rslds, arhmm: switching-dynamics baselines from the ssm package (optional extra ``ssm``).

All three see the observation sequence o_0..o_T of each episode (standardised with the training
mean and std) with the actions as inputs, shifted by one step: ``input[0] = 0`` and
``input[t] = a_{t-1}``, so that the discrete state z_t at time t >= 1 explains o_t given
o_{t-1} and a_{t-1}, that is transition t - 1. ``predict_modes`` returns ``z[1:]``, one label
per transition (o_t, a_t, o_{t+1}), aligned with ``Episode.transition_modes``.

- ``arhmm``: ``ssm.HMM(K, N, M, observations="ar", transitions="sticky")``, an input-driven
  autoregressive HMM fitted with EM; test episodes are decoded with Viterbi.
- ``slds``: ``ssm.SLDS(N, K, D, M, emissions="gaussian")`` fitted with Laplace-EM and a
  structured mean-field posterior; the latent size D is ``latent_dim`` (None: D = N, the
  observation's size). ssm 0.0.1's ``GaussianEmissions.initialize`` is a no-op that
  leaves C, F, d random, and its ARHMM initialisation then runs on a random projection of the
  data; at D = N we start the emissions at the identity (C = I, F = 0, d = 0, a small
  variance ``emission_variance``, as the suite's observations are the nearly noiseless state),
  so the ARHMM initialisation sees the data itself (on one toy-switching seed this lifts
  framewise accuracy from 0.56 to 0.997); at D < N at the D leading principal directions of the
  training observations, at D > N at the identity on the first N latent dims (the rest start
  unobserved, for a latent the emission hides, e.g. three-mode's 2-D rotation behind a 1-D
  emission). A test episode gets its own
  Laplace-EM posterior (parameters fixed) and is decoded with ``most_likely_states``.
- ``rslds``: the same with ``transitions="recurrent"`` (switch probabilities depend on x_{t-1});
  its transitions' M-step runs with the gradient in closed form (``methods/_ssm_recurrent.py``)
  instead of ssm's autograd one, the same objective and optimiser at a fraction of the cost.

Every fit runs ``n_restarts`` restarts (restart r seeds numpy's global RNG, which ssm uses, with
``seed * 1000 + r``, restoring the caller's RNG state after) and keeps the restart with the best
final objective (the ELBO for SLDS, the log joint probability for the ARHMM).

Subsampling rule (``max_train_steps``): every active-budget episode is kept; offline episodes
are taken whole, round-robin over the offline variants in dataset order (first episode of each
variant, then the second of each, ...), skipping an episode that would take the total past
``max_train_steps`` transitions. ``None`` keeps everything. ``run_info`` records what was used.

Time: with ``max_fit_seconds`` set, fitting checks the clock every few iterations and stops
(keeping the best model so far, ``stopped_early`` in ``run_info``) once it is spent; the
harness's own time limit still applies to the run as a whole. A fit that stops early has run what
the machine's pace allowed, so its result depends on the machine: records keep its speed
(``info["machine"]["speed_probe_ms"]``) and ``bench tune`` resumes such a study only at its speed.
"""

from __future__ import annotations

import contextlib
import functools
import io
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from bench.episode import Episode, ModeDataset
from methods._ssm import import_ssm
from methods._ssm_recurrent import fast_recurrent
from methods.base import ModeMethod

_CHECK_EVERY = 5  # iterations between clock checks when max_fit_seconds is set
# ssm does many tiny (D x D) linear-algebra calls; multithreaded BLAS made Laplace-EM ~10x slower
# on a loaded 2-core machine (145 s vs 14 s for one toy-switching restart), so fits use 1 thread.
_BLAS_THREADS = 1


def _no_m_step(*args: Any, **kwargs: Any) -> None:
    """An M-step that keeps a factor's parameters fixed."""


def _fit_in_chunks(total: int, deadline: float | None,
                   fit: Callable[[int, bool], list[float]]) -> tuple[list[float], bool]:
    """Run ``total`` iterations as ``fit(n, first)`` calls, checking the clock between chunks.

    Returns the objective trace and whether the deadline stopped it early.
    """
    chunk = total if deadline is None else _CHECK_EVERY
    trace: list[float] = []
    done = 0
    while done < total:
        n = min(chunk, total - done)
        values = list(fit(n, done == 0))
        trace.extend(values if done == 0 else values[1:])  # each call re-reports its start
        done += n
        if deadline is not None and time.perf_counter() >= deadline and done < total:
            return trace, True
    return trace, False


@contextlib.contextmanager
def _global_seed(seed: int) -> Iterator[None]:
    """Seed numpy's global RNG (ssm draws from it) and restore the previous state after."""
    state = np.random.get_state()
    np.random.seed(seed % 2**32)
    try:
        yield
    finally:
        np.random.set_state(state)


def select_episodes(dataset: ModeDataset, max_train_steps: int | None) -> tuple[list[Episode], dict[str, Any]]:
    """The training episodes under the module's subsampling rule, and a summary of them."""
    active = [ep for ep in dataset.active if len(ep) >= 1]
    offline = [ep for ep in dataset.offline if len(ep) >= 1]
    if max_train_steps is None:
        chosen = offline
    else:
        by_variant: dict[str, list[Episode]] = {}
        for ep in offline:
            by_variant.setdefault(ep.variant, []).append(ep)
        budget = max_train_steps - sum(len(ep) for ep in active)
        chosen, used = [], 0
        for i in range(max((len(v) for v in by_variant.values()), default=0)):
            for episodes in by_variant.values():
                if i < len(episodes) and used + len(episodes[i]) <= budget:
                    chosen.append(episodes[i])
                    used += len(episodes[i])
    per_variant: dict[str, dict[str, int]] = {}
    for ep in chosen:
        row = per_variant.setdefault(ep.variant, {"episodes": 0, "steps": 0})
        row["episodes"] += 1
        row["steps"] += len(ep)
    summary = {
        "offline_episodes": len(chosen),
        "offline_steps": sum(len(ep) for ep in chosen),
        "offline_episodes_available": len(dataset.offline),
        "offline_steps_available": sum(len(ep) for ep in dataset.offline),
        "active_episodes": len(active),
        "active_steps": sum(len(ep) for ep in active),
        "per_variant": per_variant,
        "subsampled": len(chosen) < len(dataset.offline),
    }
    return [*chosen, *active], summary


def _emission_start(datas: list[np.ndarray], n: int, d: int) -> np.ndarray:
    """The (N, D) emission matrix an SLDS starts from on the standardised training observations:
    the identity at D = N, the D leading principal directions at D < N, the identity on the first
    N latent dims at D > N."""
    if d >= n:
        return np.eye(n, d)
    y = np.concatenate(datas)
    _, _, vt = np.linalg.svd(y - y.mean(0), full_matrices=False)
    return vt[:d].T.copy()


def _least_norm_invert(em: Any, data: np.ndarray, input: np.ndarray | None = None, mask: Any = None,
                       tag: Any = None) -> np.ndarray:
    """ssm's ``_invert`` (x from y = C x + F u + d) with the pseudo-inverse of C, which exists for
    any latent size; the suite's observations have no missing entries, so ``mask`` is unused."""
    c, f, d = em.Cs[0], em.Fs[0], em.ds[0]
    return (data - input.dot(f.T) - d).dot(np.linalg.pinv(c).T)


class _SSMModes(ModeMethod):
    """Shared data handling: selection, standardisation, shifted inputs, restarts, run_info."""

    _objective_name = "objective"

    def _prepare(self, dataset: ModeDataset) -> tuple[list[np.ndarray], list[np.ndarray]]:
        self.ssm_ = import_ssm()
        episodes, self.data_used_ = select_episodes(dataset, self.max_train_steps)
        if not episodes:
            raise ValueError("no training episodes with at least one transition")
        obs = np.concatenate([ep.observations for ep in episodes]).astype(np.float64)
        act = np.concatenate([ep.actions for ep in episodes]).astype(np.float64)
        # Constant observation dims (flags that never fire, saturated ranges) would get a zero
        # noise variance and NaNs in Laplace-EM: the models see only the varying dims.
        self.obs_keep_ = np.flatnonzero(obs.std(0) > 1e-6)
        obs = obs[:, self.obs_keep_]
        self.obs_mean_ = obs.mean(0)
        self.obs_std_ = obs.std(0)
        self.act_std_ = np.where(act.std(0) > 1e-8, act.std(0), 1.0)
        self.n_modes_ = self._resolved_n_modes(dataset)
        self.obs_dim_ = obs.shape[1]
        self.act_dim_ = act.shape[1]
        pairs = [self._arrays(ep) for ep in episodes]
        return [p[0] for p in pairs], [p[1] for p in pairs]

    def _arrays(self, episode: Episode) -> tuple[np.ndarray, np.ndarray]:
        """(T + 1, N) standardised observations and (T + 1, M) inputs with input[t] = a_{t-1}."""
        y = (np.asarray(episode.observations, dtype=np.float64)[:, self.obs_keep_] - self.obs_mean_) / self.obs_std_
        a = np.asarray(episode.actions, dtype=np.float64).reshape(len(episode), -1) / self.act_std_
        u = np.vstack([np.zeros((1, a.shape[1])), a])
        return y, u

    def fit(self, dataset: ModeDataset) -> _SSMModes:
        start = time.perf_counter()
        with threadpool_limits(limits=_BLAS_THREADS):
            datas, inputs = self._prepare(dataset)
            self._fit_restarts(datas, inputs, start)
        return self

    def _deadline(self, start: float) -> float | None:
        return None if self.max_fit_seconds is None else start + float(self.max_fit_seconds)

    def _fit_restarts(self, datas: list[np.ndarray], inputs: list[np.ndarray], start: float) -> None:
        deadline = self._deadline(start)
        best, best_score, scores, iters = None, -np.inf, [], []
        self.stopped_early_ = False
        for r in range(self.n_restarts):
            if deadline is not None and best is not None and time.perf_counter() >= deadline:
                self.stopped_early_ = True
                break
            with _global_seed(self.seed * 1000 + r):
                model, trace, stopped = self._fit_one(datas, inputs, deadline)
            self.stopped_early_ |= stopped
            score = float(trace[-1])
            scores.append(score)
            iters.append(len(trace) - 1)
            if np.isfinite(score) and (best is None or score > best_score):
                best, best_score = model, score
        if best is None:
            raise RuntimeError(f"every restart ended with a non-finite {self._objective_name}: {scores}")
        self.model_ = best
        self.objective_ = best_score
        self.restart_objectives_ = scores
        self.iterations_ = iters
        self.fit_time_s_ = time.perf_counter() - start

    def _fit_one(self, datas, inputs, deadline):  # pragma: no cover - abstract
        raise NotImplementedError

    def run_info(self) -> dict[str, Any]:
        return {
            "fit_time_s": float(self.fit_time_s_),
            self._objective_name: float(self.objective_),
            "restart_scores": [float(s) for s in self.restart_objectives_],
            "iterations": [int(i) for i in self.iterations_],
            "stopped_early": bool(self.stopped_early_),
            "data_used": self.data_used_,
        }


class ARHMMModes(_SSMModes):
    """Input-driven autoregressive HMM (``ssm.HMM``, observations "ar", sticky transitions), EM.

    Args:
        n_modes: discrete states K (None: the dataset's true count).
        n_restarts: EM restarts; the one of highest final log joint probability is kept.
        num_em_iters: EM iterations per restart.
        kappa: stickiness of the sticky transition prior (ssm's default is 100).
        lags: the autoregression's order L: o_t depends on o_{t-1}..o_{t-L} (1: the first-order
            model every record before this parameter ran).
        max_train_steps: subsampling cap on training transitions (None: all); see the module.
        max_fit_seconds: soft fit-time budget (None: none); see the module.
        seed: restart r uses ``seed * 1000 + r``.
    """

    _objective_name = "log_probability"
    param_constraints = {
        "n_modes": (None, "[1, inf)"),
        "n_restarts": "[1, inf)",
        "num_em_iters": "[1, inf)",
        "kappa": "[0, inf)",
        "lags": "[1, inf)",
        "max_train_steps": (None, "[1, inf)"),
        "max_fit_seconds": (None, "(0, inf)"),
    }

    def __init__(
        self,
        n_modes: int | None = None,
        n_restarts: int = 3,
        num_em_iters: int = 50,
        kappa: float = 100.0,
        lags: int = 1,
        max_train_steps: int | None = None,
        max_fit_seconds: float | None = None,
        seed: int = 0,
    ):
        self.n_modes = n_modes
        self.n_restarts = n_restarts
        self.num_em_iters = num_em_iters
        self.kappa = kappa
        self.lags = lags
        self.max_train_steps = max_train_steps
        self.max_fit_seconds = max_fit_seconds
        self.seed = seed

    def _fit_one(self, datas, inputs, deadline):
        model = self.ssm_.HMM(self.n_modes_, self.obs_dim_, M=self.act_dim_, observations="ar",
                              transitions="sticky", transition_kwargs={"kappa": float(self.kappa)},
                              observation_kwargs={"lags": int(self.lags)})
        trace, stopped = _fit_in_chunks(
            self.num_em_iters, deadline,
            lambda n, first: model.fit(datas, inputs=inputs, method="em", num_em_iters=n, initialize=first))
        return model, trace, stopped

    def predict_modes(self, episode: Episode) -> np.ndarray:
        if len(episode) == 0:
            return np.zeros(0, dtype=np.int64)
        y, u = self._arrays(episode)
        with threadpool_limits(limits=_BLAS_THREADS):
            z = self.model_.most_likely_states(y, input=u)
        return np.asarray(z[1:], dtype=np.int64)


class SLDSModes(_SSMModes):
    """Switching linear dynamical system (``ssm.SLDS``), Laplace-EM.

    Args:
        n_modes: discrete states K (None: the dataset's true count).
        latent_dim: the continuous latent's size D (None: the observation's size N, as every
            record before this parameter ran); the emissions' start depends on D vs N (module doc).
        n_restarts: restarts; the one of highest final ELBO is kept.
        num_iters: Laplace-EM iterations per restart.
        init_em_iters: EM iterations of ssm's ARHMM initialisation.
        emission_variance: initial emission noise variance (standardised units).
        learn_emissions: False keeps the emissions at their identity start (y = x + noise of
            variance ``emission_variance``): the observations are the state, and a learned
            emission model can drift into explaining whole dimensions as noise.
        posterior_iters: Laplace-EM iterations (parameters fixed) for a test episode's posterior.
        max_train_steps: subsampling cap on training transitions (None: all); see the module.
        max_fit_seconds: soft fit-time budget (None: none); see the module.
        seed: restart r uses ``seed * 1000 + r``; a test episode's posterior uses ``seed``.
    """

    _objective_name = "elbo"
    _transitions = "standard"
    param_constraints = {
        "n_modes": (None, "[1, inf)"),
        "latent_dim": (None, "[1, inf)"),
        "n_restarts": "[1, inf)",
        "num_iters": "[1, inf)",
        "init_em_iters": "[1, inf)",
        "emission_variance": "(0, inf)",
        "posterior_iters": "[1, inf)",
        "max_train_steps": (None, "[1, inf)"),
        "max_fit_seconds": (None, "(0, inf)"),
    }

    def __init__(
        self,
        n_modes: int | None = None,
        latent_dim: int | None = None,
        n_restarts: int = 3,
        num_iters: int = 25,
        init_em_iters: int = 25,
        emission_variance: float = 1e-3,
        learn_emissions: bool = True,
        posterior_iters: int = 10,
        max_train_steps: int | None = None,
        max_fit_seconds: float | None = None,
        seed: int = 0,
    ):
        self.n_modes = n_modes
        self.latent_dim = latent_dim
        self.n_restarts = n_restarts
        self.num_iters = num_iters
        self.init_em_iters = init_em_iters
        self.emission_variance = emission_variance
        self.learn_emissions = learn_emissions
        self.posterior_iters = posterior_iters
        self.max_train_steps = max_train_steps
        self.max_fit_seconds = max_fit_seconds
        self.seed = seed

    def _new_model(self, datas: list[np.ndarray]):
        n = self.obs_dim_
        d = n if self.latent_dim is None else int(self.latent_dim)
        model = self.ssm_.SLDS(n, self.n_modes_, d, M=self.act_dim_, emissions="gaussian",
                               transitions=self._transitions)
        em = model.emissions  # the start of C: see the module docstring
        em.Cs = _emission_start(datas, n, d)[None]
        if d > n:  # ssm inverts C^T C, singular for a latent larger than the observation
            em._invert = functools.partial(_least_norm_invert, em)
        em.Fs = np.zeros_like(em.Fs)
        em.ds = np.zeros_like(em.ds)
        em.inv_etas = np.full_like(em.inv_etas, np.log(self.emission_variance))
        if not self.learn_emissions:
            em.m_step = _no_m_step  # ssm has no switch to freeze one factor's M-step
        if self._transitions == "recurrent":
            fast_recurrent(model)  # the same M-step with its gradient in closed form
        return model

    def _posterior(self, model, datas, inputs):
        from ssm.variational import SLDSStructuredMeanFieldVariationalPosterior

        return SLDSStructuredMeanFieldVariationalPosterior(model, datas, inputs=inputs)

    def _fit_one(self, datas, inputs, deadline):
        model = self._new_model(datas)
        with contextlib.redirect_stdout(io.StringIO()):  # ssm prints "Initializing with an ARHMM"
            model.initialize(datas, inputs=inputs, num_em_iters=self.init_em_iters)
        posterior = self._posterior(model, datas, inputs)
        trace, stopped = _fit_in_chunks(
            self.num_iters, deadline,
            lambda n, first: model.fit(datas, inputs=inputs, method="laplace_em", variational_posterior=posterior,
                                       initialize=False, num_iters=n)[0])
        return model, trace, stopped

    def predict_modes(self, episode: Episode) -> np.ndarray:
        if len(episode) == 0:
            return np.zeros(0, dtype=np.int64)
        y, u = self._arrays(episode)
        with _global_seed(self.seed), threadpool_limits(limits=_BLAS_THREADS):
            posterior = self._posterior(self.model_, [y], [u])
            self.model_.approximate_posterior([y], inputs=[u], method="laplace_em",
                                              variational_posterior=posterior, num_iters=self.posterior_iters)
            x = posterior.mean_continuous_states[0]
            z = self.model_.most_likely_states(x, y, input=u)
        return np.asarray(z[1:], dtype=np.int64)


class RSLDSModes(SLDSModes):
    """Recurrent SLDS: :class:`SLDSModes` with ``transitions="recurrent"``."""

    _transitions = "recurrent"
