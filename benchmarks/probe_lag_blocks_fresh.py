"""Probe (issue 20): the fixed-lag smoother marginalizing in blocks of 30 s instead of 10 s, again,
on a fresh seed, with a rule for each receiver.

Pre-registered: this protocol was committed before the change and before its runs. Why:
``probe_lag_blocks`` (2026-12-17, seed 6000) measured the fixed-lag smoother at 0.847 of its time
on sgps and 0.956 on cpgps with 30 s blocks (its rule, 0.95 on both, failed on cpgps by 0.006),
answers within 4.1e-7 m; the marginalizing update and the one after it are 63 % of the
smoother's update time (design notes, 2026-12-22), and a third as many blocks pay that a third as
often. The thresholds below are set knowing those figures, so the test is a confirmation on a
seed no probe has run (6300), not a search: 30 s blocks are expected to save at least 5 % on the
pseudorange receivers and to cost nothing on cpgps.

- code: ``BASE_COMMIT`` (10 s blocks) and the working tree (``lag_marginalize_every_s`` 30 s, its
  only change), each in its own fresh process, alternated, REPEAT (3) repetitions per receiver;
  missions: ``benchmarks.bench_graph``'s scenario, seed 6300, sgps, dgps and cpgps, 1,200 s (iSAM2
  and the batch run in the same processes, unjudged: their code is the same);
- figures: the fixed-lag smoother's total time per repetition, the median of the per-repetition
  ratio (new over base), its median and p99 epoch, and the answers' largest differences;
- decision rule: 30 s becomes the default if the fixed-lag ratio is below 0.95 on sgps and below
  1.00 on dgps and on cpgps, every position and target difference is below 1e-5 m and the
  position sigmas are within 1e-5 relative; otherwise 10 s stays. The p99 epoch is reported, not
  judged (a longer window makes the marginalizing update longer: 25 -> 31 ms on sgps in
  ``probe_lag_blocks``). Reported either way.

Outcome (2026-12-24, 427 s on 2 cores; ``benchmarks/results/probe-lag-blocks-fresh.json``): the rule
failed on dgps and 10 s stays the default (the change, 1d2c7cf, reverted in 17d52de). Fixed-lag
ratios (median of the per-repetition ratios): sgps 0.921 (6.10 -> 5.30 s; repetitions base 5.70 /
6.65 / 6.10 s, new 5.30 / 6.13 / 4.81 s), dgps 1.052 (6.20 -> 6.22 s; base 5.51 / 6.20 / 6.37, new
6.22 / 6.52 / 5.77), cpgps 0.836 (6.53 -> 5.83 s; one base repetition slow at 7.91 s). Median epoch
sgps 3.30 -> 2.97 ms, dgps 3.19 -> 3.45, cpgps 3.58 -> 3.50; p99 sgps 27 -> 33, dgps 28 -> 35,
cpgps 30 -> 29 ms. The answers within 3.9e-7 m, the sigmas within 2.4e-10 relative. The
repetitions spread by 10-20 % on this machine, as much as the effect looked for: the two probes
together put 30 s blocks at 0.85-0.92 of the time on sgps, 0.84-0.96 on cpgps and 1.05 on dgps,
a few per cent to a sixth where it helps, and not shown to help everywhere.

``python -m benchmarks.probe_lag_blocks_fresh`` writes ``benchmarks/results/probe-lag-blocks-fresh.json``.
"""

from __future__ import annotations

from benchmarks.probe_ambiguity_spans import decide

BASE_COMMIT = "c6707c0"
SEED = 6300  # no probe has run it
LIMITS = {"fixed-lag": {"sgps": 0.95, "dgps": 1.00, "cpgps": 1.00}}


def run(quick=False):
    return decide("probe-lag-blocks-fresh", __doc__, LIMITS, BASE_COMMIT, sigma_rel_limit=1e-5, quick=quick,
                  receivers=("sgps", "dgps", "cpgps"), position_limit_m=1e-5, seed=SEED)


if __name__ == "__main__":
    print(run().read_text())
