"""Probe (issue 20): iSAM2 online reading each variable's delta and covariance from one marginal.

Pre-registered: this protocol was committed before its runs. Why: iSAM2 online reads the pose's
and the velocity's delta from a ``marginalFactor`` each, and then GTSAM's ``marginalCovariance``
computes each of the two marginals again for the covariances (the inverse of the marginal's
information); at a target refresh the same for each target. Reading both from one marginal is the
same arithmetic (measured at 600 s: positions within 1.6e-8 m, targets 3.6e-7 m). It was measured
twice before, each time bundled with another change: in ``probe_online_reads`` (with the
fixed-lag smoother's reads) iSAM2 online took 0.935 (sgps) and 0.923 (cpgps) of the time, and in
``probe_online_epoch`` (with the block IMU compensation) 1.004 and 0.891; both bundles failed on
their other part. This probe measures it alone.

- code: ``BASE_COMMIT`` and the working tree (``_Tracker._delta_cov``), each in its own fresh
  process, alternated, REPEAT (3) repetitions per receiver; missions: ``benchmarks.bench_graph``'s,
  seed 6000, sgps and cpgps, 1,200 s (the fixed-lag smoother and the batch run in the same
  processes, unjudged: their code is the same);
- figures: iSAM2's online time (``smoothed=False``), the median of the per-repetition ratio (new
  over base), its median and p99 epoch; the answers' largest differences;
- decision rule: the reads stay if iSAM2's ratio is below 0.97 on both receivers, every position
  and target difference is below 1e-6 m and the position sigmas within 1e-6 relative; otherwise
  they are reverted. Reported either way.

Outcome (2026-12-17, thirteenth session, 4.5 min; ``benchmarks/results/probe-isam2-reads.json``): the
rule failed on sgps and the reads were reverted. iSAM2 online sgps 4.70 -> 4.63 s (median of the
per-repetition ratios 1.033; median epoch 3.02 -> 2.99 ms), cpgps 6.70 -> 6.30 s (0.941; 4.55 ->
4.38 ms, p99 16.5 -> 14.8 ms); the answers identical (positions and targets to the bit, sigmas to
1e-15). Measured three times now, the one-marginal reads save 6-8 % on cpgps and nothing
measurable on sgps (not explained).

``python -m benchmarks.probe_isam2_reads`` writes ``benchmarks/results/probe-isam2-reads.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "c78cf45"
LIMITS = {"isam2": 0.97}  # the seed, mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-isam2-reads", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-6, quick=quick,
                  receivers=("sgps", "cpgps"), position_limit_m=1e-6)


if __name__ == "__main__":
    print(run().read_text())
