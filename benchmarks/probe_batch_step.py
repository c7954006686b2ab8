"""Probe (issue 20): the batch smoother's Gauss-Newton iteration stopped after a small step.

Pre-registered: this protocol was committed before its runs. Why: the batch smoother eliminates
the whole graph three times on the U-2 missions (1,200 s), and the third elimination is a
convergence check: measured (seed 1000, 2026-12-17), the first step from the EKF's trajectory
moves the poses by 2-6 m and turns them by 2-3e-4 rad; the IMU factors are then rebuilt at the
new trajectory; the second step moves them by at most 4.7 cm (sgps), 1.0 cm (dgps), 1.2 mm
(cpgps) and turns them by at most 3.7e-6 rad; the third by at most 5.5e-6 m and 5e-10 rad, and
only that third step lowers the error by less than 1e-8 relative, the only convergence test.
The graph is nonlinear in the attitude only (the IMU factors; the ranges are linear to 1.6e-9 m
over 0.25 m), so the step after one of a few microradians is of the order of its square. The
change (``GraphOptions.converge_rotation_rad`` 1e-5 rad and ``converge_translation_m`` 0.25 m,
``batch._small_step``): a step that turns no attitude by more than 1e-5 rad and moves no pose by
more than 0.25 m also ends the iteration (when no rebuild is due), and its elimination serves the
covariances, as the third's did. Measured on the tuning seed: 2 eliminations instead of 3, batch
12-14 % faster, answers within 4.4e-6 m (targets 1.2e-5 m), sigmas within 5e-8 relative.

- code: ``BASE_COMMIT`` and the working tree, each in its own fresh process, alternated, REPEAT
  (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s, seed 6000, sgps, dgps and
  cpgps, 1,200 s (the online estimators do not use this iteration; they run in the same processes,
  unjudged);
- figures: the batch smoother's total time per repetition, its median and the median of the
  per-repetition ratio (new over base); the answers' largest differences;
- decision rule: the criterion stays on if the batch's ratio is below 0.95 on every receiver,
  every position and target difference is below 1e-4 m and the position sigmas within 1e-4
  relative; otherwise it is switched off (``converge_rotation_rad`` 0). Reported either way.

Outcome (2026-12-17, thirteenth session, 7.0 min; ``benchmarks/results/probe-batch-step.json``): the
rule was met and the criterion stays on. Batch sgps 3.47 -> 3.13 s (ratio 0.897), dgps 4.13 ->
3.62 s (0.882), cpgps 4.86 -> 4.56 s (0.914); answers within 8.2e-6 m (targets 1.2e-5 m; cpgps
identical, its base's third step had not lowered the error either), position sigmas within
8e-7 relative.

``python -m benchmarks.probe_batch_step`` writes ``benchmarks/results/probe-batch-step.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "0c1fc9e"
LIMITS = {"batch": 0.95}  # the seed, mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-batch-step", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-4, quick=quick,
                  receivers=("sgps", "dgps", "cpgps"), position_limit_m=1e-4)


if __name__ == "__main__":
    print(run().read_text())
