"""Probe (issue 20): the fixed-lag smoother's marginalization in an update of its own.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why: GTSAM's ``IncrementalFixedLagSmoother``
marginalizes a block of old variables in the same update that adds the new epoch, with an
ordering that puts the old variables first and every other variable after them in one group
(its ``createOrderingConstraints``), so the new epoch's variables are not eliminated last as in a
plain update: measured on the tuning seed (1001, sgps, 1,200 s, a development run, wall clock
per call), the joint covariance read of the new pose and velocity costs 1.02 ms at those epochs
against 0.08 ms at the others, and the update after them 1.52 ms against 0.31 ms. The change:
at the first epoch of a new block, one update without new factors re-stamps the variables that
live on (so the smoother's clock advances and it marginalizes the old block there), then the
epoch's update adds its variables as a plain update. Prototype, same seed: fixed-lag sgps 3.08
-> 3.00 s, cpgps 3.59 -> 3.39 s; answers within 3e-7 m (the same marginalization at the same
linearization points; only the order of the two updates differs).

- code: ``BASE_COMMIT`` (the protocol's parent) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s
  U-2 scenario, 1,200 s, seed 6500 (not used before), sgps, dgps and cpgps; the estimator: the
  fixed-lag smoother (60 s, GraphOptions defaults);
- figures: its time per repetition (``compute_time_s``), the median of the per-repetition ratio
  (new over base), per-epoch median and p99, and the answers' largest differences (aircraft
  position and velocity at every epoch, the targets, the position sigmas' relative change);
- decision rule: the split stays if the median ratio is below 0.98 on every receiver and every
  answer is within 1e-5 m in position and target, 1e-6 m/s in velocity and 1e-6 relative in the
  position sigmas; otherwise the smoother's updates go back to one per epoch. Reported either way.

Outcome (2026-12-24, 1.3 min, a quiet VM: each code's repetitions within 2 %;
``benchmarks/results/probe-lag-split.json``): **the rule failed and the change was reverted.**
Median per-repetition ratios sgps 1.028 (2.71 -> 2.79 s), dgps 1.033 (3.00 -> 3.09 s), cpgps 0.969
(3.27 -> 3.16 s); answers within 3.1e-7 m. The extra update costs about what the cheaper reads and
the plain update after it save (the development run's per-call times: the marginalization alone
4.2 ms, the epoch's update after it 1.4 ms, against 4.0 and 1.5 ms for the joint update and the
one after it), and the tuning seed's gain (0.974 sgps) did not carry to the evaluation seed.

``python -m benchmarks.probe_lag_split`` writes ``benchmarks/results/probe-lag-split.json``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import timed_case

BASE_COMMIT = "1e7064e"
SEED, DURATION_S, REPEAT = 6500, 1200.0, 3
RECEIVERS = ("sgps", "dgps", "cpgps")
LIMIT = 0.98
NAME = "fixed-lag"


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the fixed-lag smoother on the mission; its
    time and answer."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    (est,) = estimate(m, "fixed-lag", GraphOptions())
    out = {"fixed-lag/time_s": np.array(est.compute_time_s),
           "fixed-lag/epoch_ms": 1e3 * np.asarray(est.epoch_compute_time_s)}
    for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m"):
        out[f"fixed-lag/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def run(quick=False):
    import time

    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": SEED}, RECEIVERS, 1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        case = timed_case(rx, NAME, res, LIMIT)
        for label in ("base", "new"):
            ep = np.concatenate([d["fixed-lag/epoch_ms"] for d in res[label]])
            case[f"epoch_ms_{label}"] = {"median": float(np.median(ep)), "p99": float(np.percentile(ep, 99))}
        d = case["max_difference"]
        if (case["ratio_new_over_base"] >= LIMIT or d["position_max_m"] >= 1e-5 or d["target_max_m"] >= 1e-5
                or d["velocity_max_mps"] >= 1e-6 or d["position_sigma_rel_max"] >= 1e-6):
            keep = False
        cases.append(case)
    return write_decision("probe-lag-split", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
