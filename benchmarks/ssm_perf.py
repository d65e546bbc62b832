"""rslds performance: ssm's recurrent-transition M-step (autograd gradient) against the analytic one
(``methods/_ssm_recurrent.py``), alone and inside a Laplace-EM fit.

Usage:
    .venv/bin/python benchmarks/ssm_perf.py                       # T 20000, K 4, D 18, M 6; cheetah fit
    .venv/bin/python benchmarks/ssm_perf.py --steps 10000 --fit-env salamander --fit-steps 3000
    .venv/bin/python benchmarks/ssm_perf.py --record              # + records/perf/ssm_perf.jsonl
    .venv/bin/python benchmarks/ssm_perf.py --smoke               # seconds

The M-step timing runs both M-steps from the same random start on the same random expected
counts (``--steps`` time steps in 10 sequences, ``--modes`` K, ``--latent`` D, ``--inputs`` M) and
reports the median of ``--repeats``, with the largest parameter difference between the two
results. The fit timing (skipped with ``--fit-steps 0``) fits ``RSLDSModes`` with one restart and
``--fit-iters`` Laplace-EM iterations on ``--fit-steps`` training transitions of ``--fit-env``'s
quick data (dev seed 1000) both ways, one thread, and reports fit time and final ELBO. The two
fits start alike and drift apart through EM (each M-step stops at ssm's 100 L-BFGS-B iterations,
and tiny differences there change the next E-step), so their ELBOs differ slightly.
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

SMOKE = {"steps": 400, "repeats": 2, "fit_env": "toy-switching", "fit_steps": 300, "fit_iters": 1,
         "fit_profile": "smoke"}


def _problem(steps: int, k: int, d: int, m: int, seed: int = 0):
    import ssm

    rng = np.random.default_rng(seed)
    lengths = [steps // 10] * 10
    trans = ssm.transitions.RecurrentTransitions(k, d, M=m)
    trans.log_Ps, trans.Ws, trans.Rs = rng.normal(size=(k, k)), rng.normal(size=(k, m)), 0.3 * rng.normal(size=(k, d))
    datas = [rng.normal(size=(n, d)) for n in lengths]
    inputs = [rng.normal(size=(n, m)) for n in lengths]
    expectations = []
    for n in lengths:
        joint = rng.random(size=(n - 1, k, k))
        expectations.append((None, joint / joint.sum((1, 2), keepdims=True), None))
    return trans, expectations, datas, inputs


def time_m_steps(steps: int, k: int, d: int, m: int, repeats: int) -> dict[str, float]:
    """Median seconds of one M-step each way, and the largest parameter difference of the results."""
    from methods import _ssm_recurrent

    trans, expectations, datas, inputs = _problem(steps, k, d, m)
    nones = [None] * len(datas)
    times: dict[str, list[float]] = {"autograd": [], "analytic": []}
    results = {}
    for _ in range(repeats):
        for name in times:
            t = copy.deepcopy(trans)
            if name == "analytic":
                t.__class__ = _ssm_recurrent._fast_class()
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # ssm warns whenever L-BFGS-B stops at its iteration cap
                t.m_step(expectations, datas, inputs, nones, nones)
            times[name].append(time.perf_counter() - start)
            results[name] = t.params
    diff = max(float(np.abs(a - b).max()) for a, b in zip(results["autograd"], results["analytic"], strict=True))
    auto, fast = statistics.median(times["autograd"]), statistics.median(times["analytic"])
    return {"m_step_autograd_s": auto, "m_step_analytic_s": fast, "m_step_speedup": auto / fast,
            "m_step_param_maxdiff": diff}


def time_fits(env_id: str, steps: int, iters: int, profile: str) -> dict[str, float]:
    """Fit seconds and final ELBO of one rslds restart each way on ``env_id``'s data."""
    import methods.ssm_models as ssm_models
    from bench import protocol

    dataset, _ = protocol.build(env_id, protocol.protocol_params(env_id, profile, 1000))
    out: dict[str, float] = {}
    analytic = ssm_models.fast_recurrent
    for name in ("autograd", "analytic"):
        ssm_models.fast_recurrent = analytic if name == "analytic" else (lambda model: model)
        try:
            method = ssm_models.RSLDSModes(n_restarts=1, num_iters=iters, init_em_iters=5, max_train_steps=steps,
                                           seed=0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                method.fit(dataset)
        finally:
            ssm_models.fast_recurrent = analytic
        out[f"fit_{name}_s"] = method.fit_time_s_
        out[f"fit_{name}_elbo"] = method.objective_
    out["fit_speedup"] = out["fit_autograd_s"] / out["fit_analytic_s"]
    return out


def main(argv: list[str] | None = None) -> None:
    from bench import perf

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000, help="time steps of the M-step problem")
    parser.add_argument("--modes", type=int, default=4)
    parser.add_argument("--latent", type=int, default=18)
    parser.add_argument("--inputs", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fit-env", default="cheetah-terrain")
    parser.add_argument("--fit-steps", type=int, default=5000, help="training transitions of the fit (0: no fit)")
    parser.add_argument("--fit-iters", type=int, default=3)
    parser.add_argument("--fit-profile", default="quick")
    parser.add_argument("--smoke", action="store_true", help="a tiny run of every part (seconds)")
    perf.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.smoke:
        for key, value in SMOKE.items():
            setattr(args, key, value)
    from threadpoolctl import threadpool_limits

    from methods._ssm import SSMNotInstalledError, import_ssm

    try:
        import_ssm()
    except SSMNotInstalledError as exc:
        raise SystemExit(f"error: {exc}") from None
    figures: dict[str, Any] = {}
    with threadpool_limits(limits=1):
        figures.update(time_m_steps(args.steps, args.modes, args.latent, args.inputs, args.repeats))
        if args.fit_steps:
            figures.update(time_fits(args.fit_env, args.fit_steps, args.fit_iters, args.fit_profile))
    print(json.dumps(figures, indent=1))
    if args.record:
        print(f"recorded in {perf.append('ssm_perf', figures, args, args.history)}")


if __name__ == "__main__":
    main()
