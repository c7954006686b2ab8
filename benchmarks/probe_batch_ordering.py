"""Probe (issue 20): the batch's elimination ordering with the targets and SAR biases last.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why: since the Cholesky first step
(``probe_batch_cholesky``, ``probe_batch_cholesky_carrier``) the batch's one QR elimination (the
converged step, whose tree gives the covariances) is its largest GTSAM call, and it grows faster
than the mission (sgps, tuning seed 1002: 0.22 s at 1,200 s, 0.65 s at 3,700 s, 4.1 s at
14,800 s). Development look (one QR elimination of the first linearization, best of 2): COLAMD
with the targets and the SAR collections' bias variables constrained last
(``Ordering.ColamdConstrainedLastNonlinearFactorGraph``) against plain COLAMD: sgps 1,200 s 183
against 223 ms, 3,700 s 633 against 653 ms, 14,800 s 2.47 against 4.12 s; cpgps 1,200 s 202 against
225 ms (the bias segments constrained last too were slower: 207 / 878 / 3,924 ms; METIS's
elimination 177 / 536 / 2,096 ms but its ordering 61 / 227 / 1,000 ms). The covariance sweep
reads the same tree, so its cost moves with it (not measured in the look). Prototype (tuning seed
1002, alternated in one process): sgps 1,200 s 1.60 / 1.51 s against 1.57 / 1.53 s and cpgps
2.12 / 2.19 against 2.18 / 2.12 s (no difference beyond the noise), sgps 14,800 s 18.81 -> 17.02 s
(one repetition); answers within 5.5e-7 m (target), 2.5e-7 m (position), 2.8e-9 m/s, sigmas
7.2e-11 relative: rounding, QR eliminating in another order.

The change: the batch's ordering (``batch._ordering``) puts the targets and SAR biases last;
plain COLAMD where the mission has none.

- code: ``BASE_COMMIT`` (the protocol's parent) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per case; missions: ``benchmarks.bench_graph``'s
  U-2 scenario, seed 6900 (not used before): sgps at 1,200, 3,700 and 14,800 s, cpgps at 1,200 s;
  the estimator: the batch smoother from the EKF run in the same process;
- figures: its time per repetition (``compute_time_s``), the median of the per-repetition ratio
  (new over base), the process's peak memory (``ru_maxrss``: simulation, EKF, batch), and the
  answers' largest differences (aircraft position and velocity at every epoch, the targets, the
  position sigmas' relative change);
- decision rule: the ordering stays if the median ratio is below 0.97 on sgps 14,800 s and at most
  1.02 on every other case, the 14,800 s process's median peak memory is at most 1.05 times the
  base's, and every answer is within 1e-5 m in position and target, 1e-6 m/s in velocity and 1e-5
  relative in the position sigmas; otherwise it is reverted. Reported either way.

Outcome (2026-12-24, 6.7 min, calibration 22.2 / 12.6 / 5.6 ms;
``benchmarks/results/probe-batch-ordering.json``): **the rule failed and the change was reverted.**
Median per-repetition ratios: sgps 14,800 s 1.007 (16.20 -> 16.29 s) against the rule's 0.97, sgps
1,200 s 1.034 (against at most 1.02), sgps 3,700 s 0.985, cpgps 1,200 s 0.983; peak memory equal
(1,608 MiB at 14,800 s); answers within 4.7e-7 m. The development look's 4.1 -> 2.5 s elimination
at 14,800 s (tuning seed 1002, the first linearization) and its one-repetition 18.8 -> 17.0 s batch
did not carry to the evaluation seed, where the batch took 16.3 s either way.

``python -m benchmarks.probe_batch_ordering`` writes ``benchmarks/results/probe-batch-ordering.json``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import timed_case

BASE_COMMIT = "36baead"
SEED, REPEAT = 6900, 3
#: Case label -> (receiver, mission seconds).
CASES = {"sgps": ("sgps", 1200.0), "cpgps": ("cpgps", 1200.0), "sgps-3700": ("sgps", 3700.0),
         "sgps-14800": ("sgps", 14800.0)}
LIMITS = {"sgps": 1.02, "cpgps": 1.02, "sgps-3700": 1.02, "sgps-14800": 0.97}


def _one(label, out_path):
    """In a fresh process on the code on ``sys.path``: the batch smoother (from the EKF) on the
    case's mission; its time, answer and the process's peak memory."""
    import resource

    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    receiver, duration_s = CASES[label]
    m, _, _ = simulate(_scenario(duration_s), receiver, SEED)
    (e,) = estimate(m, "ekf")
    (est,) = estimate(m, "batch", GraphOptions(), init=e)
    out = {"batch/time_s": np.array(est.compute_time_s),
           "batch/peak_rss_mib": np.array(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}
    for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m"):
        out[f"batch/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def run(quick=False):
    import time

    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"SEED": SEED, "CASES": CASES}, tuple(CASES), 1 if quick else REPEAT, BASE_COMMIT)
    for label, res in runs.items():
        receiver, duration_s = CASES[label]
        case = timed_case(receiver, "batch", res, LIMITS[label])
        case["case"] = f"{receiver} {duration_s:,.0f} s batch"
        ratio = case["ratio_new_over_base"]
        if (ratio >= LIMITS[label]) if LIMITS[label] < 1.0 else (ratio > LIMITS[label]):
            keep = False
        peak = {side: float(np.median([float(d["batch/peak_rss_mib"]) for d in res[side]])) for side in ("base", "new")}
        case["peak_rss_mib_median"] = peak
        if label == "sgps-14800" and peak["new"] > 1.05 * peak["base"]:
            keep = False
        d = case["max_difference"]
        if (d["position_max_m"] >= 1e-5 or d["target_max_m"] >= 1e-5 or d["velocity_max_mps"] >= 1e-6
                or d["position_sigma_rel_max"] >= 1e-5):
            keep = False
        cases.append(case)
    return write_decision("probe-batch-ordering", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
