"""Probe (issue 20): the outer relinearization's IMU rebuild as a change of each factor's
gravity and Earth rate, instead of compensating and preintegrating every sample again.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why: the batch smoother rebuilds all its IMU factors
once a mission (the solution moves metres from the EKF's trajectory: the outer relinearization,
``GraphOptions.relin_position_m``), compensating 120,000 samples again at the new trajectory and
handing them to GTSAM's ``integrateMeasurement`` one by one (cProfile, sgps 1,200 s, 2026-12-24:
``imu_factors_at`` 0.62 s of a 4.7 s profiled batch); iSAM2's smoothed answer does the same at its
converged trajectory. What the new trajectory changes in an interval's compensation is, to first
order, constant over the interval in the Earth frame: gravity at the new midpoint, the Coriolis
acceleration at the new velocity, and the Earth rate and Coriolis acceleration resolved by the new
attitude instead of the old (a rotation ``D`` between the two). GTSAM applies gravity and a
navigation-frame rate (``n_gravity``, ``omegaCoriolis``) when it evaluates a factor, so the
change can be set in each factor's preintegration parameters and its samples kept. Development
prototype on the tuning seed (1001, sgps, 1,200 s, one run each): with gravity and the
velocity's Coriolis change alone the answer moved 53 mm from the full rebuild's (the attitude's
Earth-rate term is the largest part: keeping the old attitude moved it 56 mm); with the rotation
too, 0.06 mm in position, 0.02 mm in the target; the batch 2.9-3.9 -> 2.6 s (a noisy machine).

- code: ``BASE_COMMIT`` (this session's start) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s
  U-2 scenario, 1,200 s, seed 6400 (not used before), sgps, dgps and cpgps; estimators: the batch
  smoother (from the EKF run in the same process) and iSAM2 with its smoothed answer;
- figures: each estimator's time per repetition (the batch's ``compute_time_s``; iSAM2's whole
  call, online and smoothed), the median of the per-repetition ratio (new over base), and the
  answers' largest differences (batch and iSAM2 smoothed: aircraft position and velocity at every
  epoch, the targets, the position sigmas' relative change);
- decision rule: the new rebuild stays if the batch's median ratio is below 0.95 on every
  receiver, iSAM2's (with its smoothed answer) below 1.03 on every receiver, and every answer
  within 1e-3 m in position and target, 1e-4 m/s in velocity and 1e-4 relative in the position
  sigmas (issue 20's "within 1 mm"); otherwise the full rebuild comes back. Reported either way.

Outcome (2026-12-24, 4.6 min, this 2-core VM at its noisiest: single repetitions of the same code
ran 1.9-4.6 s; ``benchmarks/results/probe-imu-fold.json``): the rule was met and the fold stays.
The batch's median per-repetition ratio 0.940 (sgps; 2.51 -> 2.40 s), 0.789 (dgps; 4.06 -> 2.63 s),
0.830 (cpgps; 3.22 -> 3.08 s); iSAM2 with its smoothed answer 0.916, 1.019, 0.970; the answers
within 2.3e-5 m in position, 7.0e-5 m in the target, 3.1e-7 m/s in velocity and 8.8e-8 relative
in the position sigmas (batch and iSAM2 smoothed alike).

``python -m benchmarks.probe_imu_fold`` writes ``benchmarks/results/probe-imu-fold.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import timed_case

BASE_COMMIT = "d30127d"
SEED, DURATION_S, REPEAT = 6400, 1200.0, 3
RECEIVERS = ("sgps", "dgps", "cpgps")
LIMITS = {"batch": 0.95, "isam2-smoothed": 1.03}


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the batch smoother (from the EKF) and iSAM2
    with its smoothed answer on the mission; their times and answers."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    (e,) = estimate(m, "ekf")
    out = {}
    (b,) = estimate(m, "batch", GraphOptions(), init=e)
    out["batch/time_s"] = np.array(b.compute_time_s)
    t0 = time.perf_counter()
    _online, s = estimate(m, "isam2", GraphOptions(), smoothed=True)
    out["isam2-smoothed/time_s"] = np.array(time.perf_counter() - t0)
    for name, est in (("batch", b), ("isam2-smoothed", s)):
        for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m"):
            out[f"{name}/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def run(quick=False):
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": SEED}, RECEIVERS, 1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        for name, limit in LIMITS.items():
            case = timed_case(rx, name, res, limit)
            d = case["max_difference"]
            if (case["ratio_new_over_base"] >= limit or d["position_max_m"] >= 1e-3 or d["target_max_m"] >= 1e-3
                    or d["velocity_max_mps"] >= 1e-4 or d["position_sigma_rel_max"] >= 1e-4):
                keep = False
            cases.append(case)
    return write_decision("probe-imu-fold", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
