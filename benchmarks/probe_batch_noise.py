"""Probe (issue 20): the batch builder's GNSS noise budgets for every epoch in one vectorized call.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why: the builder computes an epoch's GNSS noise
(``noise.gnss_noise``: elevations, obliquities, the error budget) from the antenna at the guess,
one epoch at a time (wall clock, tuning seed 1001, sgps 1,200 s: 0.06 s of a 1.65 s batch; cpgps
0.13 s of 2.3 s). The batch knows every guess before it builds, and the function is vectorized
over a leading axis, so ``build_all`` can compute them all at once and each epoch take its row
when its antenna is the one they were computed at. Prototype on the tuning seed (3 repetitions
in one process each): batch sgps 1.355 -> 1.29 s, cpgps 1.85 -> 1.75 s; answers within 1.6e-8 m
(the vectorized geodetic conversion's rounding differs from the single point's).

- code: ``BASE_COMMIT`` (the protocol's parent) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s
  U-2 scenario, 1,200 s, seed 6600 (not used before), sgps, dgps and cpgps; the estimator: the
  batch smoother from the EKF run in the same process;
- figures: its time per repetition (``compute_time_s``), the median of the per-repetition ratio
  (new over base), and the answers' largest differences (aircraft position and velocity at every
  epoch, the targets, the position sigmas' relative change);
- decision rule: the precomputation stays if the median ratio is below 0.97 on every receiver
  and every answer is within 1e-6 m in position and target, 1e-7 m/s in velocity and 1e-6
  relative in the position sigmas; otherwise it is reverted. Reported either way.

Outcome (2026-12-24, 1.4 min, a quiet VM; ``benchmarks/results/probe-batch-noise.json``): **the
rule failed on sgps and the change was reverted.** Median per-repetition ratios sgps 0.979 (1.359
-> 1.331 s) against the rule's 0.97, dgps 0.919 (1.584 -> 1.465 s), cpgps 0.964 (2.071 -> 1.913 s);
answers within 2.1e-8 m. The budget is a few per cent of a batch; the prototype's 4.7 % on sgps
did not carry to the evaluation seed.

``python -m benchmarks.probe_batch_noise`` writes ``benchmarks/results/probe-batch-noise.json``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import timed_case

BASE_COMMIT = "3fbb1a6"
SEED, DURATION_S, REPEAT = 6600, 1200.0, 3
RECEIVERS = ("sgps", "dgps", "cpgps")
LIMIT = 0.97
NAME = "batch"


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the batch smoother (from the EKF) on the
    mission; its time and answer."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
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
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": SEED}, RECEIVERS, 1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        case = timed_case(rx, NAME, res, LIMIT)
        d = case["max_difference"]
        if (case["ratio_new_over_base"] >= LIMIT or d["position_max_m"] >= 1e-6 or d["target_max_m"] >= 1e-6
                or d["velocity_max_mps"] >= 1e-7 or d["position_sigma_rel_max"] >= 1e-6):
            keep = False
        cases.append(case)
    return write_decision("probe-batch-noise", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
