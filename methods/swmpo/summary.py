"""What a fit reports, read from ``pipeline.learn``'s result only: ``SWMPO.info_`` (in the run
record through ``run_info``) and ``SWMPO.stage_labels_`` (scored by the harness for diagnosis)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from methods.swmpo.primitives import error_matrix

if TYPE_CHECKING:
    from methods.swmpo.method import SWMPO
    from methods.swmpo.pipeline import Learnt


def primitive_error_matrix(learnt: Learnt) -> np.ndarray:
    """(k, k) mean error of the kept primitives (columns) on each refined mode's transitions (rows)."""
    best = learnt.best.primitives
    return error_matrix(best.errors, best.labels, learnt.best.partition.k)


def fit_info(learnt: Learnt, hp: SWMPO, emat: np.ndarray) -> dict[str, Any]:
    """JSON-ready facts of the fit: k, the restarts, eps, budgets, stage sizes, errors, the chain;
    ``emat``: ``primitive_error_matrix(learnt)``."""
    best, active = learnt.best, learnt.dataset.active
    k, kmeans, pruned = best.partition.k, best.partition.labels, learnt.pruned.labels
    eq1, synthesis = best.points.eq1, learnt.synthesis
    return {
        "n_modes": k,
        "auto_silhouette": best.partition.auto_scores,
        "restart_errors": [r.primitives.mean_best_error for r in learnt.restarts],
        "restart_scores": learnt.scores,
        "restart_kept": learnt.kept,
        "eps": learnt.pruned.eps,
        "eps_source": "given" if hp.eps is not None else
        f"sqrt(q{hp.eps_quantile:g}(runner-up / best primitive error)) - 1",
        "n_offline_transitions": len(learnt.data),
        "train_steps": {"eq1": best.points.eq1_steps, **best.primitives.train_steps},
        "n_active_episodes": len(active),
        "n_active_transitions": sum(len(ep) for ep in active),
        "n_synthesis_transitions": synthesis.n_transitions,
        "eq1": None if eq1 is None else
        {"initial_mse": eq1.initial_mse, "final_mse": eq1.final_mse, "prior_mse": eq1.prior_mse},
        "kmeans_sizes": np.bincount(kmeans, minlength=k).tolist(),
        "mode_sizes": np.bincount(pruned, minlength=k).tolist(),
        "kmeans_agreement_with_final": float(np.mean(kmeans == pruned)),
        "primitive_errors": [None if np.isnan(v) else float(v) for v in np.diag(emat)],
        "error_matrix": [[None if np.isnan(v) else float(v) for v in row] for row in emat],
        "synthesis_mode_sizes": np.bincount(np.concatenate(synthesis.labels), minlength=k).tolist(),
        "state_variances": learnt.state_variances.tolist(),
        "switch_rate": learnt.switch_rate,
    }


def stage_labels(learnt: Learnt) -> dict[str, dict[str, np.ndarray]]:
    """Each stage's labels of the training transitions (``ModeMethod.stage_labels``)."""
    best, labels = learnt.best, learnt.synthesis.labels
    out = {"offline": {"kmeans": best.partition.labels, "refined": best.primitives.labels,
                       "pruned": learnt.pruned.labels}, "active": {}}
    n_offline = len(learnt.synthesis_episodes) - len(learnt.dataset.active)  # the offline episodes come first
    if n_offline:
        out["offline"]["synthesis"] = np.concatenate(labels[:n_offline])
    if labels[n_offline:]:
        out["active"]["synthesis"] = np.concatenate(labels[n_offline:])
    return out
