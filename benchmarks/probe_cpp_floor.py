"""Probe (issue 20): each estimator's floor, the time inside GTSAM's C++, against the speed goals.

Protocol (a measurement, not an A/B; committed before its runs). Why: every lever measured in
Python has been 10 % or less of an estimator (README, ``docs/design-notes.md``), and a numba
kernel for the largest single function of the online builder failed its rule
(``probe_compiled_compensation``). Whether the goals can be met by making fgsar's Python cheaper
at all depends on how much of each estimator is GTSAM's own work, which no change in fgsar's
Python removes. fgsar's graphs have no Python ``CustomFactor``, so GTSAM never calls back into
Python and cProfile's own time of GTSAM's built-in calls is that work
(``benchmarks.goals.compiled_time``; the profiler adds well under a microsecond to each call: the
120,000 ``integrateMeasurement`` calls of a 1,200 s mission carry at most about 0.05 s of it).

- missions: ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s; the four estimators
  of the study as ``benchmarks.goals.where_time_goes`` runs them (the EKF; the batch from it;
  iSAM2 online; the fixed-lag smoother), each once unprofiled and once profiled;
- REPEAT (3) repetitions, each in a fresh process, the receivers alternated;
- figures per receiver and estimator, medians over the repetitions: the unprofiled time, the
  GTSAM C++ time (the floor) and its share of the unprofiled time; the four-estimator sums;
- reading (fixed before the runs): a goal is out of reach of any change to fgsar's Python when its
  floor's median is above its limit: the four-estimator run's floor (the sum) against 6 s, and
  the fixed-lag smoother's floor against the batch smoother's unprofiled total (the goal "fixed-lag
  <= batch"). Otherwise the goal is open to Python work, by at most the floor's margin.

Outcome (2026-12-22, 315 s on 2 cores; ``benchmarks/results/probe-cpp-floor.json``), medians of 3:

| 1,200 s | EKF | batch | iSAM2 online | fixed-lag | four estimators |
|---|---|---|---|---|---|
| sgps, unprofiled (s) | 4.07 | 3.25 | 4.99 | 5.43 | 17.7 |
| sgps, in GTSAM (s) | 0 | 1.52 | 2.91 | 3.54 | 7.81 |
| cpgps, unprofiled (s) | 4.49 | 4.93 | 5.74 | 7.15 | 22.3 |
| cpgps, in GTSAM (s) | 0 | 1.81 | 3.27 | 4.08 | 9.74 |

By the reading fixed before the runs: the four-estimator run's goal (6 s) is out of reach of any
change to fgsar's Python on both receivers (its GTSAM time alone is 7.8 / 9.7 s), and so is the
fixed-lag goal on sgps (the fixed-lag smoother's GTSAM time, 3.54 s, is above the batch's whole
3.25 s); on cpgps it is open by at most 0.85 s (4.08 against 4.93). The EKF is numpy alone (no
GTSAM; 0.9-1.0 s in the built-ins cProfile sees). Where GTSAM's time goes (the development profile
of the same missions, sgps): iSAM2 ``update`` 1.6 s, ``marginalFactor`` (the answer's deltas) 0.46,
``integrateMeasurement`` 0.21, ``marginalCovariance`` 0.20; fixed-lag ``update`` 1.9 s,
``marginalCovariance`` 0.70, ``calculateEstimatePose3`` 0.33, ``integrateMeasurement`` 0.22; batch
``eliminateMultifrontal`` 0.50, ``integrateMeasurement`` 0.42 (240,000 calls: the build and the
rebuild), ``Values.insert`` 0.15. The many small calls (``integrateMeasurement`` about 1.7 us each,
pybind11's conversion of its arguments included, not separated here) would cost less as fewer
calls; the updates and marginals are GTSAM's own work. The goals need either fewer GTSAM operations per mission (a study that runs fewer
estimators, or online answers read less often) or a cheaper GTSAM (Cholesky instead of QR, which
the stiff inertial chain does not allow, ``docs/design-notes.md``).

``python -m benchmarks.probe_cpp_floor`` writes ``benchmarks/results/probe-cpp-floor.json``.
"""

from __future__ import annotations

import multiprocessing as mp
import time

import numpy as np

from benchmarks.harness import write

SEED, DURATION_S, REPEAT = 6000, 1200.0, 3
RECEIVERS = ("sgps", "cpgps")
ESTIMATORS = ("ekf", "batch", "isam2", "fixed-lag")
RUN_GOAL_S = 6.0  # issue 20: the four-estimator 1,200 s run on one core


def _profile(receiver):
    from benchmarks.goals import where_time_goes

    out = where_time_goes(receiver, DURATION_S, SEED)
    return {name: {k: out[name][k] for k in ("unprofiled_s", "profiled_s", "gtsam_cpp_s", "other_builtin_s")}
            for name in ESTIMATORS}


def run(quick=False):
    t0 = time.perf_counter()
    ctx = mp.get_context("spawn")
    reps = {rx: [] for rx in RECEIVERS}
    for _ in range(1 if quick else REPEAT):
        for rx in RECEIVERS:
            with ctx.Pool(1) as pool:
                reps[rx].append(pool.apply(_profile, (rx,)))
    cases = []
    for rx, runs in reps.items():
        med = {name: {k: float(np.median([r[name][k] for r in runs])) for k in runs[0][name]} for name in ESTIMATORS}
        for name in ESTIMATORS:
            m = med[name]
            cases.append({"case": f"{rx} 1,200 s {name}", "median_s": m["unprofiled_s"],
                          "min_s": min(r[name]["unprofiled_s"] for r in runs),
                          "max_s": max(r[name]["unprofiled_s"] for r in runs),
                          "gtsam_cpp_s": m["gtsam_cpp_s"], "gtsam_share": m["gtsam_cpp_s"] / m["unprofiled_s"],
                          "other_builtin_s": m["other_builtin_s"], "profiled_s": m["profiled_s"],
                          "repetitions": [r[name] for r in runs]})
        run_s = sum(med[n]["unprofiled_s"] for n in ESTIMATORS)
        floor = [sum(r[n]["gtsam_cpp_s"] for n in ESTIMATORS) for r in runs]
        lag_floor = float(np.median([r["fixed-lag"]["gtsam_cpp_s"] for r in runs]))
        batch_s = med["batch"]["unprofiled_s"]
        cases.append({"case": f"{rx} 1,200 s: the four estimators against issue 20's goals",
                      "median_s": run_s, "min_s": float("nan"), "max_s": float("nan"),
                      "four_estimator_floor_s": float(np.median(floor)), "run_goal_s": RUN_GOAL_S,
                      "run_goal_out_of_python_reach": bool(np.median(floor) > RUN_GOAL_S),
                      "fixed_lag_floor_s": lag_floor, "batch_s": batch_s,
                      "fixed_lag_goal_out_of_python_reach": bool(lag_floor > batch_s)})
    seconds = time.perf_counter() - t0
    cases.append({"case": "wall time of the probe", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("probe-cpp-floor", cases, __doc__.split("Protocol ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
