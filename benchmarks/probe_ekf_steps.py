"""Probe (issue 20): the EKF's strapdown steps made cheaper, against the previous code.

Pre-registered: this protocol was committed before its runs. Why: the EKF is a fifth of the
four-estimator study run and two thirds of its time is Python per step (cProfile, sgps 1,200 s,
2026-12-17, busy machine: ``strapdown.integrate`` 6.0 of 16.9 s in 2,280 calls, of which the
quaternion prefix product and its conversions 2.4 s; the feedback 2.0 s in 4,684 calls, 1,080 of
them after SAR-only events, where the propagation has already zeroed the navigation errors). The
change: the attitude prefix product on rotation matrices (no quaternion conversions), and no
feedback after an event without a baro or GNSS update. Both change the answer by round-off only.

- code: ``BASE_COMMIT`` and the working tree, each in its own fresh process, alternated, REPEAT
  repetitions; missions: ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s;
- figures: the EKF's median time, the median of the per-repetition ratio (new over base), and
  the largest difference of the aircraft position, velocity and final target between the two;
- decision rule: the change stays if the median ratio is below 0.97 for both receivers and every
  difference is below 1e-6 m (m/s); otherwise it is reverted. Reported either way.

``python -m benchmarks.probe_ekf_steps`` writes ``benchmarks/results/probe-ekf-steps.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision

ROOT = Path(__file__).resolve().parents[1]
BASE_COMMIT = "6e2431d"
SEED, DURATION_S, REPEAT = 6000, 1200.0, 5
RECEIVERS = ("sgps", "cpgps")


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the EKF on the mission; its time and answer."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    t0 = time.perf_counter()
    (e,) = estimate(m, "ekf")
    np.savez(out_path, time_s=time.perf_counter() - t0, position_e_m=e.position_e_m, velocity_e_mps=e.velocity_e_mps,
             target_position_e_m=e.target_position_e_m)


def run(quick=False):
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": SEED}, RECEIVERS, 1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        tb = np.array([float(d["time_s"]) for d in res["base"]])
        tn = np.array([float(d["time_s"]) for d in res["new"]])
        a, b = res["new"][-1], res["base"][-1]
        diff = {k: float(np.max(np.abs(a[k] - b[k]))) for k in ("position_e_m", "velocity_e_mps", "target_position_e_m")}
        ratio = float(np.median(tn / tb))
        if ratio >= 0.97 or max(diff.values()) >= 1e-6:
            keep = False
        cases.append({"case": f"{rx} 1,200 s ekf", "median_s": float(np.median(tn)), "min_s": float(tn.min()),
                      "max_s": float(tn.max()), "base_median_s": float(np.median(tb)),
                      "times_s": {"base": tb.tolist(), "new": tn.tolist()}, "ratio_new_over_base": ratio,
                      "max_difference": diff})
    return write_decision("probe-ekf-steps", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
