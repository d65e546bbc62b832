"""An analytic-gradient M-step for ssm 0.0.1's recurrent transitions (rslds).

ssm fits ``RecurrentTransitions`` (p(z_t = j | z_{t-1} = i, x_{t-1}, u_t) = softmax_j(log_Ps[i, j] +
Ws[j] u_t + Rs[j] x_{t-1})) by L-BFGS-B on the expected log joint with an autograd gradient. That
M-step was ~90% of an rslds fit (``methods/NOTES-ssm.md``). :func:`fast_recurrent` swaps a model's
transitions to :class:`FastRecurrentTransitions`, which minimises the same objective (the same
value, prior and normalisation by the number of time steps, the same flattened parameters, start
point and L-BFGS-B options) with its gradient in closed form, the one of a multinomial logistic
regression on the expected transition counts:

    d/d logit[t, i, j] = E[z_{t-1} = i, z_t = j] - E[z_{t-1} = i] * p_ij(t).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.special import gammaln

from methods._ssm import import_ssm


def _log_normalise(a: np.ndarray, axis: int) -> np.ndarray:
    """``a - logsumexp(a, axis)``; scipy's logsumexp costs ~10x more on these small arrays."""
    top = a.max(axis=axis, keepdims=True)
    shifted = a - top
    return shifted - np.log(np.exp(shifted).sum(axis=axis, keepdims=True))


def _stack(expectations, datas, inputs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_{t-1}, u_t, E[z_{t-1}, z_t]) of every sequence, stacked over time: (T', D), (T', M), (T', K, K)."""
    xs = [np.asarray(d)[:-1] for d in datas]
    us = [np.asarray(u)[1:] for u in inputs]
    joints = [np.asarray(e[1]) for e in expectations]
    return np.concatenate(xs), np.concatenate(us), np.concatenate(joints)


def objective_and_gradient(trans: Any, x: np.ndarray, u: np.ndarray, joints: np.ndarray,
                           n_steps: int) -> tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """ssm's M-step objective, -(log prior + sum E[z z'] log P) / n_steps, and its gradient with
    respect to (log_Ps, Ws, Rs) at the transitions' current parameters.

    Args:
        trans: an ssm ``RecurrentTransitions`` (its log_Ps (K, K), Ws (K, M), Rs (K, D), alpha,
            kappa, l2_penalty).
        x: (T', D) previous continuous states; u: (T', M) inputs; joints: (T', K, K) expected
            transition counts; n_steps: the total sequence length ssm divides by.
    """
    log_ps, ws, rs = trans.log_Ps, trans.Ws, trans.Rs
    k = log_ps.shape[0]
    logits = log_ps[None] + (u @ ws.T + x @ rs.T)[:, None, :]
    log_p = _log_normalise(logits, axis=2)
    value = float(np.sum(joints * log_p))
    g = joints - joints.sum(axis=2, keepdims=True) * np.exp(log_p)
    g_cols = g.sum(axis=1)
    d_log_ps, d_ws, d_rs = g.sum(axis=0), g_cols.T @ u, g_cols.T @ x
    # The sticky Dirichlet prior on each row of softmax(log_Ps) and the L2 penalty on Ws.
    alpha = trans.alpha * np.ones((k, k)) + trans.kappa * np.eye(k)
    row_log_p = _log_normalise(log_ps, axis=1)
    value += float(np.sum((alpha - 1) * row_log_p) + np.sum(gammaln(alpha.sum(1))) - np.sum(gammaln(alpha)))
    d_log_ps = d_log_ps + (alpha - 1) - np.exp(row_log_p) * (alpha - 1).sum(1, keepdims=True)
    value += float(np.sum(-0.5 * trans.l2_penalty * ws**2))
    d_ws = d_ws - trans.l2_penalty * ws
    return -value / n_steps, (-d_log_ps / n_steps, -d_ws / n_steps, -d_rs / n_steps)


@functools.cache
def _fast_class() -> type:
    ssm = import_ssm()

    class FastRecurrentTransitions(ssm.transitions.RecurrentTransitions):
        """``RecurrentTransitions`` whose L-BFGS-B M-step uses the closed-form gradient."""

        __qualname__ = "FastRecurrentTransitions"

        def m_step(self, expectations, datas, inputs, masks, tags, optimizer="lbfgs", num_iters=100, **kwargs):
            if optimizer != "lbfgs":
                return super().m_step(expectations, datas, inputs, masks, tags, optimizer=optimizer,
                                      num_iters=num_iters, **kwargs)
            x, u, joints = _stack(expectations, datas, inputs)
            n_steps = sum(np.asarray(d).shape[0] for d in datas)
            shapes = [p.shape for p in self.params]
            sizes = np.cumsum([int(np.prod(s)) for s in shapes])[:-1]

            def unflatten(flat: np.ndarray) -> tuple[np.ndarray, ...]:
                return tuple(p.reshape(s) for p, s in zip(np.split(flat, sizes), shapes, strict=True))

            def fun(flat: np.ndarray) -> tuple[float, np.ndarray]:
                self.params = unflatten(flat)
                value, grads = objective_and_gradient(self, x, u, joints, n_steps)
                return value, np.concatenate([g.ravel() for g in grads])

            start = np.concatenate([np.asarray(p, dtype=float).ravel() for p in self.params])
            result = minimize(fun, start, jac=True, method="L-BFGS-B", options=dict(maxiter=num_iters, disp=False),
                              **kwargs)
            self.params = unflatten(result.x)

    FastRecurrentTransitions.__module__ = __name__  # pickle finds it through the module's __getattr__
    return FastRecurrentTransitions


def __getattr__(name: str) -> Any:
    if name == "FastRecurrentTransitions":  # built on first use: ssm is an optional extra
        return _fast_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def fast_recurrent(model: Any) -> Any:
    """Give an ssm model built with ``transitions="recurrent"`` the analytic M-step; returns it.

    The class is swapped in place rather than a new instance passed to ``ssm.SLDS``, so the
    model draws its random start from numpy's global RNG exactly as before.
    """
    cls = _fast_class()
    if type(model.transitions) is not cls.__bases__[0]:
        raise TypeError(f"expected ssm's RecurrentTransitions, got {type(model.transitions).__name__}")
    model.transitions.__class__ = cls
    return model
