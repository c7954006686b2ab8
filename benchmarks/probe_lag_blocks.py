"""Probe (issue 20): the fixed-lag smoother marginalizing in blocks of 30 s instead of 10 s.

Pre-registered: this protocol was committed before its runs. Why (2026-12-17, thirteenth session,
sgps 1,200 s, seed 1000, wall clock of each ``update``): the fixed-lag smoother's update costs
0.65 ms at most epochs, 7.7 ms at each update that marginalizes a 10 s block (GTSAM's
IncrementalFixedLagSmoother then re-orders and re-eliminates the whole window) and 3.1 ms at the
update after it: 120 blocks, about 1.3 s of its 2.1 s of updates. With blocks of 30 s the window
holds 60-90 s instead of 60-70 s and there are a third as many marginalizations, each over a
longer window. Measured on the tuning seed (two repetitions each, one BLAS thread): sgps 5.83-6.21
s at 10 s, 5.26-6.75 at 30 s; cpgps 7.52-8.55 and 7.17-7.71; the answers within 2e-8 m
(aircraft) and 3e-7 m (target) of the 10 s blocks'. The online answer at an epoch does not depend
on the window beyond relinearization, since marginalization keeps the information.

- code: ``BASE_COMMIT`` (10 s blocks) and the working tree (``lag_marginalize_every_s`` 30 s),
  each in its own fresh process, alternated, REPEAT (3) repetitions per receiver; missions:
  ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s (iSAM2 and the batch run in the
  same processes, unjudged: their code is the same);
- figures: the fixed-lag smoother's total time per repetition, the median of the per-repetition
  ratio (new over base), its median and p99 epoch, and the answers' largest differences;
- decision rule: 30 s becomes the default if the fixed-lag ratio is below 0.95 on both receivers,
  every position and target difference is below 1e-5 m and the position sigmas within 1e-5
  relative; otherwise 10 s stays. The p99 epoch is reported, not judged (a block's
  marginalization is the smoother's longest update; its p99 was 25 ms (sgps) and 37 ms (cpgps)
  at 10 s in ``graph.json``). Reported either way.

Outcome (2026-12-17, thirteenth session, 4.7 min; ``benchmarks/results/probe-lag-blocks.json``): the
rule failed on cpgps and 10 s stays the default. Fixed-lag sgps 6.07 -> 5.18 s (ratio 0.847;
median epoch 3.14 -> 2.88 ms, p99 25 -> 31 ms), cpgps 7.51 -> 7.18 s (0.956 against the rule's
0.95; median epoch 4.18 -> 4.44 ms, p99 38 -> 37 ms); the answers within 4.1e-7 m, the sigmas
within 2e-10 relative. ``lag_marginalize_every_s`` 30 remains an option.

``python -m benchmarks.probe_lag_blocks`` writes ``benchmarks/results/probe-lag-blocks.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "69aea0e"
LIMITS = {"fixed-lag": 0.95}  # the seed, mission and repetitions: probe_ambiguity_spans's


def run(quick=False):
    return decide("probe-lag-blocks", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-5, quick=quick,
                  receivers=("sgps", "cpgps"), position_limit_m=1e-5)


if __name__ == "__main__":
    print(run().read_text())
