"""Is the stacked SAC (``sac_trainer=stacked``, seeds trained together, ``methods/sac_block.py``)
the same learner as Stable-Baselines3's (``sac_trainer=sb3``, the reference)? A statistical
check on committed control records, not a timing: bit-equality across the two frameworks is not
achievable (different kernels, initialisation and sampling streams), so the final-return and AUC
distributions over seeds are compared.

Usage:
    .venv/bin/python benchmarks/sac_equivalence.py                       # records/quick, pointmass, sac
    .venv/bin/python benchmarks/sac_equivalence.py --env lidar-racing --method mbrl --results records/quick

For each pair of configurations of ``--method`` on ``--env`` that differ only in ``sac_trainer``
(``hparams.canonical`` params), on the seeds both ran: per metric each side's mean and IQM with a
95% stratified-bootstrap interval, the difference of means with a bootstrap interval (seeds
resampled within each side), P(stacked > sb3) (``stats.probability_of_improvement``) and the
two-sided Mann-Whitney U and Kolmogorov-Smirnov p-values. Equivalent here means no test rejects
at 5% and the difference interval covers 0; with 10 seeds a side, a gap is detected with 80% power
only from about 1.3 between-seed standard deviations.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats as sps

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench import hparams, records, stats, suite  # noqa: E402

METRICS = ("final_eval_return", "auc_eval_return")
REPS = 2000


def pairs(recs: list[records.RunRecord], env: str, method: str) -> list[tuple[dict, dict, dict]]:
    """(shared params, stacked seed -> metrics, sb3 seed -> metrics) per configuration pair."""
    sides: dict[str, dict[str, dict[int, dict]]] = {}
    shared: dict[str, dict] = {}
    added = suite.methods().spec(method).added_params if method in suite.methods() else {}
    for r in recs:
        if (r.status, r.task, r.env, r.method) != ("ok", "control", env, method):
            continue
        # canonical() drops an added hyperparameter at its earlier value (sac_trainer=sb3)
        trainer = {**added, **r.params}.get("sac_trainer")
        params = hparams.canonical(method, r.params)
        if trainer not in ("stacked", "sb3"):
            continue
        rest = {k: v for k, v in params.items() if k != "sac_trainer"}
        key = json.dumps([r.profile, rest], sort_keys=True)
        shared[key] = {"profile": r.profile, **rest}
        sides.setdefault(key, {"stacked": {}, "sb3": {}})[trainer][r.seed] = r.metrics
    return [(shared[k], s["stacked"], s["sb3"]) for k, s in sorted(sides.items()) if s["stacked"] and s["sb3"]]


def mean_difference_ci(x: np.ndarray, y: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """mean(x) - mean(y) with a 95% percentile interval, each side resampled on its own."""
    rng = np.random.default_rng(seed)
    diffs = rng.choice(x, (REPS, len(x))).mean(1) - rng.choice(y, (REPS, len(y))).mean(1)
    low, high = np.quantile(diffs, [0.025, 0.975])
    return float(x.mean() - y.mean()), float(low), float(high)


def compare(stacked: dict[int, dict], sb3: dict[int, dict]) -> dict[str, dict]:
    seeds = sorted(set(stacked) & set(sb3))
    out = {}
    for metric in METRICS:
        both = [s for s in seeds if metric in stacked[s] and metric in sb3[s]]
        x, y = np.array([stacked[s][metric] for s in both]), np.array([sb3[s][metric] for s in both])
        if len(x) < 2:
            continue
        out[metric] = {
            "n": len(x),
            "stacked_mean": float(x.mean()), "sb3_mean": float(y.mean()),
            "stacked_iqm_ci": stats.stratified_bootstrap_ci(x, reps=REPS),
            "sb3_iqm_ci": stats.stratified_bootstrap_ci(y, reps=REPS),
            "mean_difference_ci": mean_difference_ci(x, y),
            "p_stacked_better": stats.probability_of_improvement(x, y),
            "mannwhitney_p": float(sps.mannwhitneyu(x, y, alternative="two-sided").pvalue),
            "ks_p": float(sps.ks_2samp(x, y).pvalue),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", default=str(ROOT / "records" / "quick"))
    parser.add_argument("--env", default="pointmass")
    parser.add_argument("--method", default="sac")
    args = parser.parse_args(argv)
    if not Path(args.results).is_dir():
        print(f"error: no results folder {args.results}", file=sys.stderr)
        return 2
    found = pairs(records.load(args.results), args.env, args.method)
    if not found:
        print(f"error: no {args.method} configurations on {args.env} in {args.results} that differ only in "
              "sac_trainer (run one with --set sac_trainer=sb3)", file=sys.stderr)
        return 2
    for shared, stacked, sb3 in found:
        print(f"{args.method} on {args.env} ({shared['profile']}), stacked vs sb3, seeds "
              f"{sorted(set(stacked) & set(sb3))}")
        for metric, c in compare(stacked, sb3).items():
            (sp, sl, sh), (bp, bl, bh) = c["stacked_iqm_ci"], c["sb3_iqm_ci"]
            d, dl, dh = c["mean_difference_ci"]
            print(f"  {metric}: stacked IQM {sp:.2f} [{sl:.2f}, {sh:.2f}] mean {c['stacked_mean']:.2f} | "
                  f"sb3 IQM {bp:.2f} [{bl:.2f}, {bh:.2f}] mean {c['sb3_mean']:.2f} | "
                  f"mean difference {d:.2f} [{dl:.2f}, {dh:.2f}] | P(stacked > sb3) {c['p_stacked_better']:.2f} | "
                  f"Mann-Whitney p {c['mannwhitney_p']:.3f} | KS p {c['ks_p']:.3f} (n={c['n']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
