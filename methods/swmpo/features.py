"""Standardisation shared by every SWMPO stage (per-transition arrays: ``bench.episode.Transitions``).

``OfflineData`` is the pipeline's first stage: the offline transitions standardised once, as every
later stage reads them.

All networks see standardised inputs ``[(o - mu_o) / sd_o, (a - mu_a) / sd_a]`` and predict the
standardised observation change ``(o' - o - mu_d) / sd_d``; the statistics come from the offline
transitions. Prediction errors are mean squared errors in these standardised units, so every
observation dimension counts alike whatever its scale. The predicate trees, in contrast, read raw
observations so that their thresholds are readable in the env's own units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench.episode import Episode, Transitions
from methods.swmpo.history import embedded_error_dims, embedded_input_dims

_MIN_STD = 1e-6  # constant dimensions (e.g. a wall-clamped coordinate) must not divide by zero


@dataclass
class Scaler:
    """Per-dimension affine standardisation ``(x - mean) / std``."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> Scaler:
        x = np.asarray(x, dtype=np.float64)
        return cls(x.mean(axis=0), np.maximum(x.std(axis=0), _MIN_STD))

    def transform(self, x: np.ndarray) -> np.ndarray:
        return ((np.asarray(x, dtype=np.float64) - self.mean) / self.std).astype(np.float32)

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scaler:
        return cls(np.asarray(data["mean"], dtype=np.float64), np.asarray(data["std"], dtype=np.float64))


@dataclass
class Standardiser:
    """Scalers of observations, actions and observation changes (fitted on offline data).

    ``input_dims`` (None: all) are the observation dims the networks read; they always predict
    the change of every dim. An env's positions can carry no dynamics, and a network that
    reads them learns each mode only where the offline layouts put it.
    """

    obs: Scaler
    act: Scaler
    delta: Scaler
    input_dims: tuple[int, ...] | None = None
    error_dims: tuple[int, ...] | None = None

    @classmethod
    def fit(cls, obs: np.ndarray, act: np.ndarray, nxt: np.ndarray, input_dims: Sequence[int] | None = None,
            error_dims: Sequence[int] | None = None) -> Standardiser:
        def checked(name: str, given: Sequence[int] | None) -> tuple[int, ...] | None:
            dims = None if given is None else tuple(int(d) for d in given)
            if dims is not None and (not dims or min(dims) < 0 or max(dims) >= obs.shape[1]):
                raise ValueError(f"{name} must be observation dims in [0, {obs.shape[1]}), got {list(dims)}")
            return dims

        return cls(Scaler.fit(obs), Scaler.fit(act), Scaler.fit(nxt - obs), checked("obs_dims", input_dims),
                   checked("error_dims", error_dims))

    def error_part(self, target: np.ndarray) -> np.ndarray:
        """The ``error_dims`` columns of a standardised change (all of them when None)."""
        return target if self.error_dims is None else target[:, list(self.error_dims)]

    def obs_inputs(self, obs: np.ndarray) -> np.ndarray:
        """(N, len(input_dims)) float32 standardised observation dims the networks read."""
        z = self.obs.transform(obs)
        return z if self.input_dims is None else z[:, list(self.input_dims)]

    def inputs(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        """(N, n_input_dims + act_dim) float32 network input ``[o_std[input_dims], a_std]``."""
        return np.hstack([self.obs_inputs(obs), self.act.transform(act)])

    def target(self, obs: np.ndarray, nxt: np.ndarray) -> np.ndarray:
        """(N, obs_dim) float32 standardised change ``(o' - o - mu_d) / sd_d``."""
        return self.delta.transform(np.asarray(nxt, dtype=np.float64) - obs)

    def to_dict(self) -> dict[str, Any]:
        return {"obs": self.obs.to_dict(), "act": self.act.to_dict(), "delta": self.delta.to_dict(),
                "input_dims": None if self.input_dims is None else list(self.input_dims),
                "error_dims": None if self.error_dims is None else list(self.error_dims)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Standardiser:
        dims, err = data.get("input_dims"), data.get("error_dims")
        return cls(*(Scaler.from_dict(data[k]) for k in ("obs", "act", "delta")),
                   None if dims is None else tuple(dims), None if err is None else tuple(err))


@dataclass
class OfflineData:
    """The offline transitions as every stage reads them.

    Attributes:
        transitions: the raw transitions with their episode boundaries.
        std: the standardiser fitted on them.
        x: (N, n_in) float32 network inputs ``std.inputs``.
        y: (N, obs_dim) float32 standardised observation changes ``std.target``.
        y_id: the ``error_dims`` columns of ``y``: what identifies the mode (Eq. 1's input and
            target, and the errors that label, prune, select restarts and decode).
    """

    transitions: Transitions
    std: Standardiser
    x: np.ndarray
    y: np.ndarray
    y_id: np.ndarray

    @classmethod
    def of(cls, episodes: Sequence[Episode], obs_dims: Sequence[int] | None, error_dims: Sequence[int] | None,
           history: int) -> OfflineData:
        """``episodes`` already delay-embedded by ``history`` (``history`` module); ``obs_dims`` and
        ``error_dims`` index the raw observation."""
        tr = Transitions.of(episodes)
        raw_dim = tr.obs.shape[1] // history
        std = Standardiser.fit(tr.obs, tr.act, tr.nxt, embedded_input_dims(obs_dims, raw_dim, history),
                               embedded_error_dims(error_dims, raw_dim, history))
        y = std.target(tr.obs, tr.nxt)
        return cls(tr, std, std.inputs(tr.obs, tr.act), y, std.error_part(y))

    def __len__(self) -> int:
        return len(self.transitions)

    @property
    def n_error_dims(self) -> int:
        return self.y_id.shape[1]


__all__ = ["OfflineData", "Scaler", "Standardiser", "Transitions"]
