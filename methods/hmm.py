"""hmm: a Gaussian HMM (hmmlearn) over per-transition features.

Each transition t is the feature vector [o_t, a_t, o_{t+1} - o_t] (``include_obs=False`` drops
o_t; ``obs_dims`` keeps only those observation dims in o_t and o_{t+1} - o_t, e.g. an env's
velocities where positions carry no dynamics), standardised on the training data. The HMM is
fitted with EM on all training episodes (offline and the unlabelled active budget) from
``n_restarts`` random initialisations, keeping the one of highest log-likelihood. Test episodes
are decoded with Viterbi (``decode="viterbi"``, reads the whole episode) or, for a causal
comparison with SWMPO's FSM tracker, by forward filtering (``decode="filter"``: the state of
transition t is the most probable one given transitions 0..t).
"""

from __future__ import annotations

import time

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from sklearn.preprocessing import StandardScaler

from bench.episode import Episode, ModeDataset, transition_features
from methods.base import ModeMethod


def stay_where_empty(model: GaussianHMM) -> None:
    """EM can leave a state unoccupied, its row of ``transmat_`` all zero (bipedal-hardcore seed 103, diagonal
    covariances), which hmmlearn's ``score`` then refuses; such a state gets a self-loop: EM gave it no
    occupancy, so its row changes no path the fitted model weighs."""
    empty = model.transmat_.sum(axis=1) == 0
    if empty.any():
        transmat = model.transmat_.copy()
        transmat[empty] = np.eye(len(transmat))[empty]
        model.transmat_ = transmat


class HMMModes(ModeMethod):
    """hmmlearn ``GaussianHMM`` on standardised transition features."""

    param_constraints = {
        "n_modes": (None, "[1, inf)"),
        "covariance_type": {"full", "diag", "spherical", "tied"},
        "n_iter": "[1, inf)",
        "tol": "[0, inf)",
        "n_restarts": "[1, inf)",
        "decode": {"viterbi", "filter"},
    }

    def __init__(
        self,
        n_modes: int | None = None,
        covariance_type: str = "full",
        n_iter: int = 100,
        tol: float = 1e-3,
        n_restarts: int = 3,
        include_obs: bool = True,
        obs_dims: list | None = None,
        decode: str = "viterbi",
        seed: int = 0,
    ):
        self.decode = decode
        self.n_modes = n_modes
        self.covariance_type = covariance_type
        self.n_iter = n_iter
        self.tol = tol
        self.n_restarts = n_restarts
        self.include_obs = include_obs
        self.obs_dims = obs_dims
        self.seed = seed

    def _features(self, episodes: list[Episode]) -> np.ndarray:
        feats = transition_features(episodes)
        obs_dim = episodes[0].observations.shape[1]
        act_dim = feats.shape[1] - 2 * obs_dim
        dims = np.arange(obs_dim) if self.obs_dims is None else np.asarray(self.obs_dims, dtype=int)
        obs_part = feats[:, dims] if self.include_obs else feats[:, :0]
        action_part = feats[:, obs_dim : obs_dim + act_dim]
        delta_part = feats[:, obs_dim + act_dim :][:, dims]
        return np.hstack([obs_part, action_part, delta_part])

    def fit(self, dataset: ModeDataset) -> HMMModes:
        if self.decode not in ("viterbi", "filter"):
            raise ValueError(f"decode must be 'viterbi' or 'filter', got {self.decode!r}")
        start = time.perf_counter()
        episodes = dataset.episodes
        k = self._resolved_n_modes(dataset)
        self.scaler_ = StandardScaler().fit(self._features(episodes))
        x = self.scaler_.transform(self._features(episodes))
        lengths = [len(ep) for ep in episodes]
        best, best_score, scores = None, -np.inf, []
        for r in range(self.n_restarts):
            model = GaussianHMM(
                n_components=k,
                covariance_type=self.covariance_type,
                n_iter=self.n_iter,
                tol=self.tol,
                random_state=self.seed * 1000 + r,
                min_covar=1e-3,
            )
            model.fit(x, lengths)
            stay_where_empty(model)
            score = float(model.score(x, lengths))
            scores.append(score)
            if score > best_score:
                best, best_score = model, score
        self.model_ = best
        self.log_likelihood_ = best_score
        self.restart_scores_ = scores
        self.fit_time_s_ = time.perf_counter() - start
        return self

    def predict_modes(self, episode: Episode) -> np.ndarray:
        if len(episode) == 0:  # hmmlearn and the scaler refuse zero rows
            return np.zeros(0, dtype=np.int64)
        x = self.scaler_.transform(self._features([episode]))
        if self.decode == "viterbi":
            return self.model_.predict(x).astype(np.int64)
        return self.filter_states(x)

    def filter_states(self, x: np.ndarray) -> np.ndarray:
        """(T, F) standardised features -> (T,) argmax of the forward (filtering) posterior."""
        m = self.model_
        log_lik = np.stack([multivariate_normal(m.means_[k], m.covars_[k], allow_singular=True).logpdf(x)
                            for k in range(m.n_components)], axis=-1).reshape(len(x), -1)
        log_a = np.log(np.maximum(m.transmat_, 1e-300))
        alpha = np.log(np.maximum(m.startprob_, 1e-300)) + log_lik[0]
        out = np.empty(len(x), dtype=np.int64)
        out[0] = int(alpha.argmax())
        for t in range(1, len(x)):
            alpha = logsumexp(alpha[:, None] + log_a, axis=0) + log_lik[t]
            out[t] = int(alpha.argmax())
        return out

    def run_info(self) -> dict:
        return {
            "fit_time_s": self.fit_time_s_,
            "log_likelihood": self.log_likelihood_,
            "restart_log_likelihoods": self.restart_scores_,
            "converged": bool(self.model_.monitor_.converged),
            "em_iterations": int(self.model_.monitor_.iter),
        }
