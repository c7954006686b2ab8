"""Dev check: one estimator's time on a mission, for an A/B of two checkouts in the same hour.

``PYTHONPATH=CHECKOUT python benchmarks/dev_isam2_same_hour.py RECEIVER SCENARIO LABEL`` runs
iSAM2 (online and smoothed, as ``benchmarks.bench_graph`` does) on the U-2 mission of seed 6000,
1,200 s, with the checkout on ``PYTHONPATH``, and prints its times. Run alternately on two
checkouts, it separates a code change from the VM's speed of the hour.

Run 2026-12-24, 18:58 UTC (after ``graph.json``'s run on 96e9895 gave iSAM2 cpgps 7.84 s against
3.49 s in b4da215's run at 16:09 UTC), cpgps, alternated b4da215 / 96e9895, one BLAS thread:
b4da215 8.37 and 8.16 s (online 6.95 and 6.79 s, median epoch 4.75 and 4.69 ms), 96e9895 8.15
and 9.00 s (online 6.75 and 7.63 s, 4.51 and 5.20 ms): the same time, so the hour's machine, not
the code, made iSAM2 slower than at 16:09.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main(receiver, scenario, label):
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.study.montecarlo import _simulate

    _, _, mission, _truth, _ = _simulate(scenario, receiver, 6000, 1200.0)
    t0 = time.perf_counter()
    online, _smoothed = estimate(mission, "isam2", GraphOptions(lag_s=60.0))
    total = time.perf_counter() - t0
    print(label, receiver, "isam2 total", round(total, 2), "online", round(online.compute_time_s, 2),
          "median epoch ms", round(1e3 * float(np.median(online.epoch_compute_time_s)), 2))


if __name__ == "__main__":
    main(*sys.argv[1:4])
