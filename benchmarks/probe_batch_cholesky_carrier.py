"""Probe (issue 20): the batch's Cholesky first step for carrier-phase receivers too.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why: since ``probe_batch_cholesky`` (kept) the batch's
first Gauss-Newton step is GTSAM's sequential Cholesky for receivers without carrier phase; the
cpgps graph was refused at an ambiguity variable. The refusal is the factor that equates an
arc's ambiguity variable of one span with the next (``AMBIGUITY_LINK_SIGMA_CYCLES``, 1e-6 cycles,
0.2 um: information 1e12 beside the double differences' 4e3 a cycle squared). Development looks
(tuning seeds 1001-1002): with the link at 1e-5 cycles the sequential Cholesky passes cpgps at
1,200 s and is refused at 3,700 s; at 1e-4 cycles (19 um a link; a 6-hour arc's 360 links let its
first and last variables differ by 1.9e-3 cycles, 0.36 mm, one sigma, against the 3 mm carrier
noise) it passes at 300, 1,200, 3,700 and 14,800 s, the fighter scenario and the RTK racetrack.
The link's own effect on the answers (tuning seed 1001, cpgps 1,200 s, QR throughout): batch
within 2.0e-7 m position and 5.4e-7 m target, iSAM2 online and the fixed-lag smoother within
3.7e-7 m and 5.3e-6 m, sigmas 4.2e-8 relative. Prototype timing (tuning seed 1001, 4 alternated
repetitions in one process): batch cpgps 0.930 at 1,200 s and 0.918 at 3,700 s. (At 14,800 s the
first elimination's saving is larger: sequential Cholesky 1.25 / 1.04 s against QR's 4.49 /
3.08 s on sgps / cpgps, development look.)

The change: ``AMBIGUITY_LINK_SIGMA_CYCLES`` 1e-4 and the Cholesky first step for every receiver.

- code: ``BASE_COMMIT`` (the protocol's parent) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per case; missions: ``benchmarks.bench_graph``'s
  U-2 scenario, seed 6800 (not used before): cpgps at 1,200 s and 3,700 s, and sgps at 1,200 s as
  the control (no ambiguities, the first step already Cholesky's); the estimator timed: the batch
  smoother from the EKF run in the same process; on cpgps 1,200 s also iSAM2 (online) and the
  fixed-lag smoother, for their answers (the link is theirs too);
- figures: the batch's time per repetition (``compute_time_s``), the median of the per-repetition
  ratio (new over base), and the answers' largest differences (aircraft position and velocity at
  every epoch, the targets, the position sigmas' relative change) of each estimator run;
- decision rule: the change stays if the batch's median ratio is below 0.97 on cpgps at 1,200 s
  and at 3,700 s and at most 1.03 on the sgps control, and every answer of every estimator run is
  within 1e-4 m in position and target, 1e-5 m/s in velocity and 1e-4 relative in the position
  sigmas; otherwise it is reverted. Reported either way.

Outcome (2026-12-24, 3.0 min, calibration 21.0 / 12.0 / 5.0 ms;
``benchmarks/results/probe-batch-cholesky-carrier.json``): **the rule was met and the change
kept.** Median per-repetition ratios of the batch: cpgps 1,200 s 0.900 (2.196 -> 1.976 s; the new
code's repetitions 2.26 / 1.98 / 1.80 s, a noisy VM), cpgps 3,700 s 0.956 (5.828 -> 5.490 s), sgps
control 1.018 (1.326 -> 1.310 s, its answers bit-identical); answers within 6.5e-7 m in position and
4.5e-7 m in the targets (batch), iSAM2 online and the fixed-lag smoother within 3.2e-7 m and
2.0e-6 m, sigmas 3.5e-7 relative.

``python -m benchmarks.probe_batch_cholesky_carrier`` writes
``benchmarks/results/probe-batch-cholesky-carrier.json``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import _differences, timed_case

BASE_COMMIT = "39997a5"
SEED, REPEAT = 6800, 3
#: Case label -> (receiver, mission seconds).
CASES = {"cpgps": ("cpgps", 1200.0), "cpgps-3700": ("cpgps", 3700.0), "sgps": ("sgps", 1200.0)}
LIMITS = {"cpgps": 0.97, "cpgps-3700": 0.97, "sgps": 1.03}
ONLINE = ("isam2", "fixed-lag")  # answers only, on the cpgps 1,200 s case


def _one(label, out_path):
    """In a fresh process on the code on ``sys.path``: the batch smoother (from the EKF) on the
    case's mission, its time and answer; on the cpgps 1,200 s case also iSAM2 online and the
    fixed-lag smoother's answers."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    receiver, duration_s = CASES[label]
    m, _, _ = simulate(_scenario(duration_s), receiver, SEED)
    (e,) = estimate(m, "ekf")
    ests = {}
    (ests["batch"],) = estimate(m, "batch", GraphOptions(), init=e)
    out = {"batch/time_s": np.array(ests["batch"].compute_time_s)}
    if label == "cpgps":
        ests["isam2"] = estimate(m, "isam2", GraphOptions(), smoothed=False)[0]
        (ests["fixed-lag"],) = estimate(m, "fixed-lag", GraphOptions())
    for name, est in ests.items():
        for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m"):
            out[f"{name}/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def _within(d):
    return (d["position_max_m"] < 1e-4 and d["target_max_m"] < 1e-4 and d.get("velocity_max_mps", 0.0) < 1e-5
            and d["position_sigma_rel_max"] < 1e-4)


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
        keep = keep and _within(case["max_difference"])
        if label == "cpgps":
            case["online_max_difference"] = {name: _differences(res["new"][-1], res["base"][-1], name)
                                             for name in ONLINE}
            keep = keep and all(_within(d) for d in case["online_max_difference"].values())
        cases.append(case)
    return write_decision("probe-batch-cholesky-carrier", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
