"""Probe (issue 20): what the study offers instead of the four estimators in 15 minutes.

Protocol (a measurement, committed before its runs). Why: the four-estimator 300-run study's goal
(15 minutes on 2 cores) is out of reach of fgsar's Python: the time inside GTSAM's own calls alone
is 7.8-9.7 s of each 1,200 s run (``probe_cpp_floor``), above the 6 s a run the goal allows. The
issue asks, then, what the study offers instead. A study chooses its estimators
(``fgsar study --estimators``); this measures the 300-run study's time for three choices:

- ``ekf,batch``: the filter and the whole-mission smoother (the offline answer);
- ``ekf,batch,isam2``: with the online graph estimator;
- ``ekf,batch,isam2,fixed-lag``: the four of the goal, measured the same way for comparison.

Runs: the default U-2 scenario, 1,200 s, the three receivers, 8 seeds per receiver (24 runs;
seeds from 3000, 100 apart per repetition), the EKFs in blocks of 4 as a study of 16 or more runs a
receiver computes them (``montecarlo.EKF_BLOCK_RUNS``), 2 workers; REPEAT (2) repetitions, the
three choices in turn within each. Figures: runs a minute (median over the repetitions) and the
300-run study projected from it, in minutes; reading (fixed before the runs): a choice meets the
15-minute goal when its projection is at or below 15.

Outcome (2026-12-22, 914 s on 2 cores; ``benchmarks/results/probe-study-subsets.json``): the 300-run
study projected at 14.9 min with ``ekf,batch`` (20.2 runs a minute; the two repetitions 14.0 and
15.9 min: at the goal, within the machine's noise), 30.4 min with iSAM2 added and 49.8 min with
the four estimators (6.03 runs a minute, both repetitions alike). By the reading fixed before the
runs, ``ekf,batch`` meets the 15-minute goal (just) and the others do not. The four-estimator
figure is well above the 33.6 min that ``study.json`` of 2026-12-20 projected from a 1-worker
blocked rate times a 2-worker efficiency of 1.03. Part of the gap is the machine: ``study.json``
rerun on 2026-12-22 (the same estimator code, after this probe) measured the 1-worker run-by-run
rate at 2.58 runs a minute against 3.12 on 2026-12-20 (EKF 4.1 s a run against 2.6), and its
blocked runs on 2 workers projected 49.0 min; scaled by the machine alone the old projection would
be 40.6 min. The rest is the method: the blocks gained 1.21 over the run-by-run rate on 2 workers
that day, against 1.39 on 1 worker on 2026-12-20. ``bench_study`` now projects from the blocked
rate on 2 workers.

``python -m benchmarks.probe_study_subsets`` writes ``benchmarks/results/probe-study-subsets.json``.
"""

from __future__ import annotations

import statistics
import time

from benchmarks.bench_study import blocked_study
from benchmarks.harness import write

REPEAT, SEEDS_PER_RECEIVER, DURATION_S, WORKERS = 2, 8, 1200.0, 2
CHOICES = (("ekf", "batch"), ("ekf", "batch", "isam2"), ("ekf", "batch", "isam2", "fixed-lag"))
GOAL_MINUTES = 15.0


def _one(estimators, seed0):
    """One timed study of ``estimators`` (``bench_study.blocked_study``: EKF blocks of 4)."""
    return blocked_study(range(seed0, seed0 + SEEDS_PER_RECEIVER), DURATION_S, WORKERS, estimators)


def run(quick=False):
    t0 = time.perf_counter()
    got = {c: [] for c in CHOICES}
    for rep in range(1 if quick else REPEAT):
        for c in CHOICES:
            got[c].append(_one(c, 3000 + 100 * rep))
    cases = []
    for c, reps in got.items():
        rates = [n / w * 60.0 for n, w in reps]
        rate = statistics.median(rates)
        walls = [w for _, w in reps]
        minutes = 300.0 / rate
        cases.append({"case": f"{','.join(c)}: {reps[0][0]} runs (1,200 s, 3 receivers), {WORKERS} workers, EKF blocks",
                      "median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls),
                      "repeat": len(reps), "runs_per_minute": rate, "runs_per_minute_each": rates,
                      "projected_300_run_minutes": minutes, "goal_minutes": GOAL_MINUTES,
                      "meets_goal": bool(minutes <= GOAL_MINUTES)})
    seconds = time.perf_counter() - t0
    cases.append({"case": "wall time of the probe", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("probe-study-subsets", cases, __doc__.split("Protocol ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
