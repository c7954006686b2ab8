"""Probe (issue 20): the fixed-lag smoother's pose and velocity covariances from one joint marginal.

Pre-registered: this protocol was committed before its runs. Why (2026-12-22, development runs
on the tuning seed 1000, 1,200 s, one BLAS thread): the fixed-lag smoother reads each epoch's
pose and velocity covariances with two ``marginalCovariance`` calls, 0.59 s (sgps) and 0.84 s
(cpgps) of a run of about 6.5 s, where GTSAM's ``jointMarginalCovariance`` of the two keys
took 0.18 s and 0.25 s on the same epochs, equal to 9e-11 relative (the largest entry
difference over the product of the sigmas). In iSAM2 online the two cost the same (0.19 against
0.17 s), so iSAM2's reads stay as they are. The change: ``_Tracker.process`` reads the fixed-lag
smoother's pose and velocity covariance blocks from one ``jointMarginalCovariance`` of its
ISAM2. The covariances change by round-off; the means do not change (the covariance enters
only the next epoch's gross-error screen, through the 3-D position sigma).

Protocol:

- code: ``BASE_COMMIT`` (the session's commit before this change) and the working tree, each in
  its own fresh process, alternated, REPEAT (3) repetitions per receiver; missions:
  ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s (iSAM2 online and the batch
  run in the same processes, unjudged: their code is unchanged);
- figures: the fixed-lag smoother's total, its median and the median of the per-repetition
  ratio (new over base), its median and p99 epoch; the answers' largest differences;
- decision rule: the change stays if the fixed-lag ratio is below 0.96 on both receivers, every
  position and target difference is below 1e-9 m and the position sigmas within 1e-8 relative;
  otherwise it is reverted. Reported either way.

Outcome (2026-12-22, 256 s on 2 cores; ``benchmarks/results/probe-lag-joint-reads.json``): the
rule failed on sgps and the change was reverted (it is commit efbc952; reverted by d168266). Fixed-lag sgps 5.14 -> 5.22 s (median of the per-repetition ratios 0.986;
median epoch 2.70 -> 2.70 ms), cpgps 7.02 -> 6.19 s (0.882; median epoch 3.88 -> 3.42 ms, p99
35.0 -> 31.6 ms); positions and targets equal to the bit, sigmas within 6.4e-11 relative. The
development measurement that motivated it was biased: it timed the joint marginal after the two
marginals of the same epoch, which leave work cached in the tree. Timed the other way round
(joint first; sgps, seed 6000, after the probe), the joint took 0.44 s and the two marginals
after it 0.39 s: on sgps the joint read saves nothing, as the probe found; on cpgps it did.
Followed up by ``probe_lag_joint_reads_cpgps`` (its own protocol, fresh seed 6200): kept there.

``python -m benchmarks.probe_lag_joint_reads`` writes
``benchmarks/results/probe-lag-joint-reads.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "4598840"
LIMITS = {"fixed-lag": 0.96}  # the seed, mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-lag-joint-reads", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-8, quick=quick,
                  receivers=("sgps", "cpgps"), position_limit_m=1e-9)


if __name__ == "__main__":
    print(run().read_text())
