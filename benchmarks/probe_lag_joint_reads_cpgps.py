"""Probe (issue 20): the fixed-lag smoother's pose and velocity covariances from one joint marginal,
confirmed on a fresh seed.

Pre-registered: this protocol was committed before its runs. Why: ``probe_lag_joint_reads``
(seed 6000) measured the change at fixed-lag sgps 0.986 and cpgps 0.882 of the time, answers equal
to the bit and sigmas to 6.4e-11 relative, and its rule (below 0.96 on both) failed on sgps, so it
was reverted. Timed alone, on sgps the joint read costs what the two reads cost (0.44 against
0.39 s) and on cpgps it saves (its separators hold the tracked arcs' ambiguities, which each
marginal walks again). The hypothesis this probe tests, formed from those numbers (which is why
it runs on a seed no probe of this change has used): the joint read makes the fixed-lag smoother
faster on cpgps and no slower on sgps. The change is the reverted commit efbc952, the same code
for every receiver: ``_Tracker.process`` reads the fixed-lag smoother's pose and velocity
covariance blocks from one ``jointMarginalCovariance`` of its ISAM2.

Protocol:

- code: ``BASE_COMMIT`` (9e2e92d, the code as it stands) and the working tree, each in its own
  fresh process, alternated, REPEAT (3) repetitions per receiver; missions:
  ``benchmarks.bench_graph``'s, **seed 6200** (never run by a probe), sgps and cpgps, 1,200 s
  (iSAM2 online and the batch run in the same processes, unjudged: their code is unchanged);
- figures: the fixed-lag smoother's total, its median and the median of the per-repetition
  ratio (new over base), its median and p99 epoch; the answers' largest differences;
- decision rule: the change stays if the fixed-lag ratio is below 0.95 on cpgps and below 1.02
  on sgps (no slower beyond the alternated runs' spread), every position and target difference
  is below 1e-9 m and the position sigmas within 1e-8 relative; otherwise it is reverted.
  Reported either way.

Outcome (2026-12-22, 285 s on 2 cores; ``benchmarks/results/probe-lag-joint-reads-cpgps.json``): the
rule held and the change stays. Fixed-lag sgps 5.62 -> 5.04 s (median of the per-repetition
ratios 0.898; the three 0.891 / 0.898 / 0.944; median epoch 2.91 -> 2.64 ms), cpgps 6.89 -> 6.93 s
by medians but 0.944 by the rule's per-repetition ratio (the three 0.944 / 1.005 / 0.816, one base
repetition slow at 9.06 s; median epoch 3.75 -> 3.82 ms): a pass at the rule's edge, on a noisy
machine. Positions and targets equal to the bit, sigmas within 5.6e-11 relative. With seed 6000's
0.986 / 0.882 the joint read is no slower on either receiver and a few per cent faster; the gain
is small (about 0.3-0.8 s of a 1,200 s run's 5-7 s).

``python -m benchmarks.probe_lag_joint_reads_cpgps`` writes
``benchmarks/results/probe-lag-joint-reads-cpgps.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "9e2e92d"
SEED = 6200
LIMITS = {"fixed-lag": {"sgps": 1.02, "cpgps": 0.95}}  # the mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-lag-joint-reads-cpgps", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-8, quick=quick,
                  receivers=("sgps", "cpgps"), position_limit_m=1e-9, seed=SEED)


if __name__ == "__main__":
    print(run().read_text())
