"""Probe (issue 20): the fixed-lag smoother's 60 s marginalization blocks, confirmed on a fresh
seed and on all three receivers.

Pre-registered: this protocol was committed before its runs. Why: ``probe_lag_block_length``
(seed 7441, sgps and cpgps) passed 60 s blocks (the smoother 0.858 / 0.814 of the 10 s blocks'
time, the pair 0.830 / 0.813, p99 epoch 26.4 / 28.4 ms) and made them the default (96e9895). It
ran no dgps mission, where ``probe_lag_blocks_fresh`` had found 30 s blocks no faster (1.052),
and the slow hour's ``graph.json`` on 96e9895 (seed 6000) put the 60 s smoother's p99 epoch at
31 / 37 ms (sgps / cpgps), above the rule's 30 ms, which that file does not judge. This run
tests the kept default where it was not tested, by the same rule: if it fails, the default goes
back to 10 s.

- code: the working tree (the protocol's commit; ``probe_lag_block_length``'s runner), one fresh
  process per repetition and receiver, REPEAT (4) repetitions; the mission: the U-2 scenario,
  seed 7451 (not used before), 1,200 s, sgps, dgps and cpgps; in each process, for 10 s and 60 s
  blocks (the order alternated): the fixed-lag smoother alone and the study's iSAM2 + fixed-lag
  pair;
- figures: as ``probe_lag_block_length``'s;
- decision rule: 60 s blocks stay the default if, on every receiver, the fixed-lag smoother's
  median ratio to 10 s is below 0.95, the pair's below 0.98, the median p99 epoch at most 30 ms,
  and every answer within 1e-5 m (position, target), 1e-6 m/s and 1e-5 relative (sigmas);
  otherwise the default goes back to 10 s. Reported either way.

Outcome (2026-12-24, 300 s on 2 cores, calibration 23.8 / 13.9 / 6.6 ms;
``benchmarks/results/probe-lag-block-length-fresh.json``): **the rule failed on dgps's latency and
the default went back to 10 s.** 60 s blocks against 10 s: the fixed-lag smoother sgps 0.777,
dgps 0.918, cpgps 0.674; the pair 0.951, 0.902, 0.851; the answers within 1.7e-7 m (position) and
5.6e-7 m (target), sigmas 8e-11 relative; the median p99 epoch sgps 28.4 ms (10 s: 19.5), **dgps
39.0 ms** (22.8), cpgps 28.8 ms (29.7). Faster everywhere, but a block's marginalization over a
window of up to 120 s is the smoother's longest epoch, and on dgps it passed the 30 ms the rule
allows. ``lag_marginalize_every_s`` 60 is an option for a user who wants the time, not the latency.

``python -m benchmarks.probe_lag_block_length_fresh`` writes ``benchmarks/results/probe-lag-block-length-fresh.json``.
"""

from __future__ import annotations

from benchmarks import probe_lag_block_length as base

SEED = 7451
RECEIVERS = ("sgps", "dgps", "cpgps")
LENGTHS_S = (10.0, 60.0)


def run(quick=False):
    return base.run(quick, SEED, RECEIVERS, LENGTHS_S, "probe-lag-block-length-fresh", __doc__)


if __name__ == "__main__":
    print(run().read_text())
