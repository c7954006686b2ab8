"""Probe (issue 20): cpgps double differences as one linear factor per epoch, without the per-channel
carrier and code bias variables.

Pre-registered: this protocol was committed before its runs. Why: a cpgps epoch adds, per tracked
channel, three scalar variables (the single-difference ionosphere ``I``, a carrier bias ``M`` and a
code bias ``G``) besides the pose, velocity and station troposphere ``W``, because GTSAM's built-in
double-difference factors have no slot for the atmosphere: ``M`` and ``G`` carry it into them,
tied to their parts by factors of 0.1 mm (``GnssRows._double_differences``). That is 16 or so
variables and some 20 factors an epoch where the model needs 8 variables, and the cpgps online
estimators are the slowest of the study run (2026-12-17, twelfth session, the acceptance command:
cpgps iSAM2 13.9-16.6 s and fixed-lag 13.8-17.0 s of a 41-51 s run, against sgps 7.5-10.2 s).
The change: the epoch's double-difference carrier and code rows are linearized at the guess
(the range is linear to 3e-8 m over a 1 m move at 20,000 km; the lever arm's rotation to 1e-6 m
at a milliradian) on the pose, the arcs' ambiguities, the ionosphere variables and ``W``
directly, whitened jointly with the shared reference channel's noise (covariance ``sigma^2 (I +
1 1^T)`` per kind, as the EKF's ``D D^T``), and compressed (QR) into one ``LinearContainerFactor``
(``factors.sar.collection_factor``'s path), evaluated in C++. ``M`` and ``G`` go. With the Huber
option or without the atmosphere variables the graph keeps the built-in factors.

- code: ``BASE_COMMIT`` and the working tree, each in its own fresh process, alternated, REPEAT
  repetitions; mission: ``benchmarks.bench_graph``'s, seed 6000, cpgps, 1,200 s (sgps and dgps
  build no double differences: their graphs are unchanged);
- figures: iSAM2's online time (``smoothed=False``), its median and p99 epoch; the fixed-lag
  smoother's total; the batch smoother's total; medians and the median of the per-repetition
  ratio (new over base); the largest differences of the answers (aircraft position at every
  epoch, target at every epoch, position sigmas) of the three;
- decision rule: the rows stay the default if iSAM2's ratio and the fixed-lag ratio are both
  below 0.90, the batch's below 1.05, every position and target difference below 1 mm and the
  position sigmas within 5e-3 relative (a CHOICE made before the run: the 0.1 mm ties of the
  built-in path add 2e-8 m^2 to each double difference's variance, a few parts per thousand of
  the carrier's); otherwise the built-in factors stay the default. Reported either way.

Outcome (2026-12-17, twelfth session, ``benchmarks/results/probe-dd-rows.json``): the rule was met
and the rows stay the default. iSAM2 online 10.5 -> 9.07 s (ratio 0.833; median epoch 7.1 -> 6.2
ms, p99 32 -> 21 ms), fixed-lag 13.3 -> 9.28 s (0.674), batch 6.30 -> 6.78 s (median of the
per-repetition ratios 0.901; the medians of the totals cross because one base repetition was slow);
the answers within 6.5e-5 m (aircraft and target), the position sigmas within 2e-5 relative.

``python -m benchmarks.probe_dd_rows`` writes ``benchmarks/results/probe-dd-rows.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "32c6ca6"
LIMITS = {"isam2": 0.90, "fixed-lag": 0.90, "batch": 1.05}  # the mission, seed and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-dd-rows", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=5e-3, quick=quick)

if __name__ == "__main__":
    print(run().read_text())
