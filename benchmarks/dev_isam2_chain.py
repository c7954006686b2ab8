"""Development look (issue 20, 2026-12-24; not a decision): iSAM2's update on the plainest chain, on
whichever GTSAM wheel imports, for the upstream report of the tree walk that
``probe_isam2_tree_growth`` found (GTSAM's ``BayesTree`` destructor visits every clique below the
temporary tree of each update's re-eliminated top, so each update costs time growing with the
mission).

The graph: ``N`` ``Point3`` variables, a prior on the first and a ``BetweenFactorPoint3`` to each
from its predecessor, one variable and one factor an ``ISAM2.update`` (default parameters). An
incremental solver should take the same time for every update of such a chain; the figures are the
median update time per block of ``BLOCK`` updates.

Outcome (2026-12-24, 2 cores, run one after the other; ``dev-isam2-chain-<version>.json``): the
4.3.0 wheel 96, 215, 344, 337, 500 us over the five blocks of 4,000 updates (last over first 5.2);
``gtsam-develop`` 4.3.2.dev202610261758 (its own virtual environment, with numpy and scipy) 90, 194,
284, 350, 445 us (4.9). An earlier development run of the same loop, on a quieter minute: 4.3.0 69,
156, 226, 305, 404 us, the development wheel 74, 160, 228, 316, 422 us. Linear in the chain's length
on both wheels, some 20 ns a clique an update. On fgsar's sgps missions (about 10 cliques an epoch) that is the growth of
iSAM2's median update along the mission (a development run, 3,700 s: 1.0 ms over the first 500
epochs, 5.1 ms over the last 200, 40 variables re-eliminated at every one; ``perf``: the destructor
35 % of the process's samples over the last fifth of the run, 14 % over the second) and of its
median epoch with the mission's length (``graph-long.json``: 12.5 ms at 14,800 s against 4.4 ms at
1,200 s in ``graph.json``). The fixed-lag smoother's tree is bounded by its window (its median
epoch 3.4 ms at 14,800 s).

``python -m benchmarks.dev_isam2_chain`` writes ``benchmarks/results/dev-isam2-chain-<version>.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.harness import write

N, BLOCK = 20000, 4000


def run():
    import importlib.metadata as md

    import gtsam

    version = None
    for dist in ("gtsam", "gtsam-develop"):
        try:
            version = md.version(dist)
            break
        except md.PackageNotFoundError:
            continue
    isam = gtsam.ISAM2(gtsam.ISAM2Params())
    noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
    times = []
    for k in range(N):
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        if k == 0:
            graph.add(gtsam.PriorFactorPoint3(0, gtsam.Point3(0, 0, 0), noise))
        else:
            graph.add(gtsam.BetweenFactorPoint3(k - 1, k, gtsam.Point3(1, 0, 0), noise))
        values.insert(k, gtsam.Point3(k, 0, 0))
        t0 = time.perf_counter()
        isam.update(graph, values)
        times.append(time.perf_counter() - t0)
    us = np.array(times) * 1e6
    blocks = [{"updates": [s, s + BLOCK], "median_us": float(np.median(us[s:s + BLOCK]))} for s in range(0, N, BLOCK)]
    case = {"gtsam": version, "gtsam_file": gtsam.__file__, "blocks": blocks,
            "last_over_first": blocks[-1]["median_us"] / blocks[0]["median_us"]}
    return write(f"dev-isam2-chain-{version}", [case], __doc__.split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run())
