"""Probe (issue 20): the batch smoother's covariance sweep over the cliques it needs only.

Pre-registered: this protocol was committed before its runs. Why (2026-12-22, sgps 1,200 s,
seed 6000, one BLAS thread): the batch's marginal covariances come from one top-down
square-root sweep of the QR Bayes tree (``covariance.marginals``), 0.51 s of a ~3.5 s run
(cProfile: its largest Python function, 13 % of the profiled time). The tree has 8,128 cliques,
and the sweep visits each (about 63 us a clique in Python and small LAPACK calls), but the
covariances asked for are the poses', velocities' and targets': only 1,473 cliques hold one of
them or lie on a path from one to the root. The other 6,655 are subtrees of the per-epoch
scalar variables (range errors 3,134, baro and pseudorange-link states 1,200 + 1,122 + 1,051,
clocks 147; counted on this mission), whose square roots no asked covariance depends on: a
clique's square root is made from its parent's alone. The change: the sweep starts from the
cliques of the asked keys, walks up to the root, and visits those cliques only, in the same
top-down order and with the same arithmetic, so the covariances are the same numbers.

Protocol:

- code: ``BASE_COMMIT`` (this session's start, 83e9b75) and the working tree, each in its own
  fresh process, alternated, REPEAT (3) repetitions per receiver; missions:
  ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s (iSAM2 online and the
  fixed-lag smoother run in the same processes, unjudged: they do not use the sweep);
- figures: the batch smoother's total (from the EKF), its median and the median of the
  per-repetition ratio (new over base); the answers' largest differences;
- decision rule: the change stays if the batch's ratio is below 0.95 on both receivers, every
  position and target difference is below 1e-9 m and the position sigmas within 1e-12 relative
  (the same arithmetic on the same cliques: the numbers should be equal); otherwise it is
  reverted. Reported either way.

Outcome (2026-12-22, 306 s on 2 cores; ``benchmarks/results/probe-marginal-subtree.json``): the
rule was met and the change stays. Batch sgps 3.40 -> 3.01 s (median of the per-repetition
ratios 0.869), cpgps 4.78 -> 4.31 s (0.901); positions, targets and sigmas equal to the bit
(differences 0). The sweep itself, timed alone on the sgps mission: 0.51 -> 0.17 s.

``python -m benchmarks.probe_marginal_subtree`` writes
``benchmarks/results/probe-marginal-subtree.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "83e9b75"
LIMITS = {"batch": 0.95}  # the seed, mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-marginal-subtree", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-12, quick=quick,
                  receivers=("sgps", "cpgps"), position_limit_m=1e-9)


if __name__ == "__main__":
    print(run().read_text())
