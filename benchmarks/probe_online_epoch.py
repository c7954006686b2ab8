"""Probe (issue 20): the online estimators' per-epoch Python, the IMU compensation's
guess-independent part computed once per block of intervals and one marginal per variable read.

Pre-registered: this protocol was committed before its runs. Why (2026-12-17, thirteenth session,
seed 1000, 1,200 s, one BLAS thread, wall-clock sections of one run each): iSAM2 online spends
4.4 ms an epoch on sgps (5.2 on cpgps), of which the builder's step 1.9 (2.5), and within it the
IMU compensation of the interval's 100 samples 0.59 ms; reading the answer takes a marginal of
the pose and of the velocity for their deltas and GTSAM's ``marginalCovariance`` computes each of
the two marginals again for the covariances. The changes, both the same arithmetic (answers
equal to round-off: measured 1.6e-8 m on positions, 3.6e-7 m on targets, 9e-7 relative on the
smallest covariance entries at 600 s):

- ``ImuRows._sample_part``: the samples' relative rotations within their interval, the
  specific-force velocity in the interval's start frame and the sample times (what does not
  depend on the guess) are computed for ``SAMPLE_PART_INTERVALS`` (50) intervals at once when
  the online estimators ask for one; the Earth rate and the Coriolis acceleration are resolved
  in the interval's start body frame and turned with the relative rotations (measured: 0.44 ->
  0.28 ms a call, 300 s mission). It serves iSAM2 and the fixed-lag smoother, and the batch's
  vectorized pass takes the same path.
- iSAM2 online reads the pose's, the velocity's and the targets' delta and covariance from one
  ``marginalFactor`` each (``_Tracker._delta_cov``: GTSAM's ``marginalCovariance`` is the inverse
  of the marginal's information). The fixed-lag smoother's reads are unchanged (their one-marginal
  version failed its own rule, ``probe_online_reads``; not retried here).

Protocol:

- code: ``BASE_COMMIT`` (the session's start) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s,
  seed 6000, sgps and cpgps, 1,200 s (not the seed the changes were measured on);
- figures: iSAM2's online time (``smoothed=False``) with its median and p99 epoch, the fixed-lag
  smoother's total, the batch smoother's total; medians and the median of the per-repetition
  ratio (new over base); the answers' largest differences;
- decision rule: the changes stay if iSAM2's ratio is below 0.95 on both receivers, the fixed-lag
  ratio below 0.98 and the batch's below 1.03 on both, and every position and target difference
  is below 1e-5 m and the position sigmas within 1e-5 relative (the same arithmetic, with room
  for a relinearization threshold crossed one update apart); otherwise
  both are reverted. Reported either way.

Outcome (2026-12-17, thirteenth session, 4.9 min; ``benchmarks/results/probe-online-epoch.json``):
the rule failed on two counts and both changes were reverted. iSAM2 online: sgps 1.004 (the
repetitions 0.91, 1.00, 1.03; median epoch 3.71 -> 3.66 ms), cpgps 0.891 (4.83 -> 4.29 ms);
fixed-lag 0.973 and 0.961; batch 0.964 and 1.013. The online answers agreed to 1.5e-8 m
(targets 2.7e-7 m), but the sgps batch's moved by 8.2e-6 m (target 1.2e-5 m, over the 1e-5 m
limit): round-off in the compensation changed where its Gauss-Newton iteration stopped. Not
retried this session.

``python -m benchmarks.probe_online_epoch`` writes ``benchmarks/results/probe-online-epoch.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "1474288"
LIMITS = {"isam2": 0.95, "fixed-lag": 0.98, "batch": 1.03}  # the seed, mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-online-epoch", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-5, quick=quick,
                  receivers=("sgps", "cpgps"), position_limit_m=1e-5)


if __name__ == "__main__":
    print(run().read_text())
