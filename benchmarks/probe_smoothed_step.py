"""Probe (issue 20): iSAM2's smoothed solve stopped after a small step, as the batch smoother's.

Pre-registered: this protocol was committed before its runs. Why: iSAM2's smoothed answer (the
demo's ``isam2-smoothed``, and a study's when listed) rebuilds its factors at the converged iSAM2
trajectory and solves the whole graph by Gauss-Newton (``solve._solve_whole``), which takes two
eliminations: one step of millimetres, and one that only confirms convergence. The batch
smoother's small-step test (``probe_batch_step``, kept) is now offered to that solve too
(``_solve_whole(..., n_epochs)``, ``solve._small_step``, the same ``converge_rotation_rad`` and
``converge_translation_m``). Measured on the tuning seed (1000, 1,200 s, two repetitions): one
elimination instead of two; iSAM2 with its smoothed answer sgps 6.74-6.97 -> 6.39-6.41 s, cpgps
8.75 -> 8.02-8.50 s; the smoothed answers within 4.7e-7 m, sigmas within 4e-8 relative.

- code: ``BASE_COMMIT`` and the working tree, each in its own fresh process, alternated, REPEAT
  (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s, seed 6000, sgps and
  cpgps, 1,200 s; the estimator: iSAM2 with its smoothed answer (``smoothed=True``);
- figures: the whole call's time per repetition (online and smoothed, ``compute_time_s`` of the
  smoothed answer), the median of the per-repetition ratio (new over base), and the smoothed
  answers' largest differences (aircraft position at every epoch, target, position sigmas);
- decision rule: the smoothed solve keeps the test if the ratio is below 0.97 on both receivers,
  every position and target difference is below 1e-5 m and the position sigmas within 1e-5
  relative; otherwise ``_online`` goes back to ``_solve_whole`` without ``n_epochs``. Reported
  either way.

Outcome (2026-12-17, thirteenth session, 2.1 min; ``benchmarks/results/probe-smoothed-step.json``):
the rule was met and the test stays. iSAM2 with its smoothed answer sgps 6.95 -> 6.71 s (median
of the per-repetition ratios 0.938), cpgps 8.51 -> 8.40 s (0.967, just under the rule's 0.97; the
repetitions 1.09, 0.97, 0.81: a noisy pass); the smoothed answers within 5.4e-7 m, the sigmas
within 1.2e-7 relative.

``python -m benchmarks.probe_smoothed_step`` writes ``benchmarks/results/probe-smoothed-step.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import timed_case

BASE_COMMIT = "e4a7c82"
SEED, DURATION_S, REPEAT = 6000, 1200.0, 3
RECEIVERS = ("sgps", "cpgps")
LIMIT = 0.97
NAME = "isam2-smoothed"


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: iSAM2 with its smoothed answer on the
    mission; its time and smoothed answer."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    t0 = time.perf_counter()
    _online, est = estimate(m, "isam2", GraphOptions(), smoothed=True)
    out = {"isam2-smoothed/call_s": np.array(time.perf_counter() - t0),
           "isam2-smoothed/time_s": np.array(est.compute_time_s)}
    for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m"):
        out[f"isam2-smoothed/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def run(quick=False):
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": SEED}, RECEIVERS, 1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        case = timed_case(rx, NAME, res, LIMIT)
        diff = case["max_difference"]
        if (case["ratio_new_over_base"] >= LIMIT or diff["position_max_m"] >= 1e-5 or diff["target_max_m"] >= 1e-5
                or diff["position_sigma_rel_max"] >= 1e-5):
            keep = False
        cases.append(case)
    return write_decision("probe-smoothed-step", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
