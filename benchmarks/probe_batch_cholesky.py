"""Probe (issue 20): the batch's first Gauss-Newton step by GTSAM's sequential Cholesky.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why: the batch makes two QR eliminations of the whole
graph (the first step from the EKF's trajectory, after which the outer relinearization folds the
IMU factors, and the converged step, whose Bayes tree gives the covariances); only the second's
tree is read. ``dev-cholesky.json`` (2026-12-22) found GTSAM's sequential Cholesky passing the
sgps and dgps graphs (not cpgps: refused at an ambiguity variable) in 0.44 of the QR
elimination's time, and left it "not pursued" as about 0.16 s of a 3 s run; on today's code the
batch is 1.3-1.7 s and its goal 1.5 s, so the same saving is a larger share. Prototype on the
tuning seed 1001 (4 alternated repetitions in one process): batch sgps 0.918, dgps 0.920 of the
time, cpgps 1.002 (the path is not taken for carrier receivers); answers within 5.7e-7 m (position),
9.3e-7 m (target), position sigmas 1.6e-6 relative. The sequential Cholesky passed every sgps and
dgps mission tried (tuning seeds 1002-1003: U-2 300 and 1,200 s, sgps 3,700 s, the fighter
scenarios); where GTSAM refuses it, the step is QR's as before.

- code: ``BASE_COMMIT`` (the protocol's parent) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per case; missions: ``benchmarks.bench_graph``'s
  U-2 scenario, seed 6700 (not used before), sgps, dgps and cpgps at 1,200 s and sgps at 3,700 s
  (the goal's two cases); the estimator: the batch smoother from the EKF run in the same process;
- figures: its time per repetition (``compute_time_s``), the median of the per-repetition ratio
  (new over base), and the answers' largest differences (aircraft position and velocity at every
  epoch, the targets, the position sigmas' relative change);
- decision rule: the Cholesky first step stays if the median ratio is below 0.96 on sgps and
  dgps at 1,200 s and on sgps at 3,700 s, at most 1.02 on cpgps (the path's control: it does not
  take it), and every answer is within 1e-4 m in position and target (the issue's 1 mm with a
  margin), 1e-5 m/s in velocity and 1e-4 relative in the position sigmas; otherwise it is
  reverted. Reported either way.

Outcome (2026-12-24, 2.5 min, calibration 20.8 / 12.0 / 5.4 ms, a fast VM hour;
``benchmarks/results/probe-batch-cholesky.json``): **the rule was met and the change kept.** Median
per-repetition ratios sgps 0.937 (1.348 -> 1.289 s), dgps 0.919 (1.670 -> 1.480 s), sgps at 3,700 s
0.922 (3.953 -> 3.644 s), cpgps 0.989 (the control: 1.999 -> 1.972 s); answers within 7.3e-7 m in
position, 1.7e-6 m in the targets, 7.1e-9 m/s, position sigmas 1.4e-10 relative.

``python -m benchmarks.probe_batch_cholesky`` writes ``benchmarks/results/probe-batch-cholesky.json``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import timed_case

BASE_COMMIT = "9aee0b8"
SEED, REPEAT = 6700, 3
#: Case label -> (receiver, mission seconds).
CASES = {"sgps": ("sgps", 1200.0), "dgps": ("dgps", 1200.0), "cpgps": ("cpgps", 1200.0),
         "sgps-3700": ("sgps", 3700.0)}
LIMITS = {"sgps": 0.96, "dgps": 0.96, "cpgps": 1.02, "sgps-3700": 0.96}
NAME = "batch"


def _one(label, out_path):
    """In a fresh process on the code on ``sys.path``: the batch smoother (from the EKF) on the
    case's mission; its time and answer."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    receiver, duration_s = CASES[label]
    m, _, _ = simulate(_scenario(duration_s), receiver, SEED)
    (e,) = estimate(m, "ekf")
    (est,) = estimate(m, "batch", GraphOptions(), init=e)
    out = {"batch/time_s": np.array(est.compute_time_s)}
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
        case = timed_case(receiver, NAME, res, LIMITS[label])
        case["case"] = f"{receiver} {duration_s:,.0f} s {NAME}"
        d = case["max_difference"]
        if (case["ratio_new_over_base"] >= LIMITS[label] if LIMITS[label] < 1.0 else
                case["ratio_new_over_base"] > LIMITS[label]):
            keep = False
        if (d["position_max_m"] >= 1e-4 or d["target_max_m"] >= 1e-4 or d["velocity_max_mps"] >= 1e-5
                or d["position_sigma_rel_max"] >= 1e-4):
            keep = False
        cases.append(case)
    return write_decision("probe-batch-cholesky", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
