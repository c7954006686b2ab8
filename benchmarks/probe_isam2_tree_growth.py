"""Probe (issue 20): why an iSAM2 update costs more as the mission grows, on GTSAM alone.

A measurement of the library, not a decision. On the U-2 missions iSAM2's median update grows
along the mission while it re-eliminates the same number of variables each epoch (cpgps 1,200 s,
seed 1000, 2026-12-17: 52 variables re-eliminated at every epoch, median update 1.5 ms over the
first 100 epochs and 6.5 ms over the last 100; sgps 1.0 -> 3.0 ms over the first and last 200;
with relinearization off alike, 1.6 -> 4.8 ms and 0.8 -> 2.4 ms). This probe reproduces it without fgsar: scalar variables and unit-sigma factors only, QR,
relinearization off, fed one epoch per ``ISAM2.update``:

- ``chain``: ``WIDTH`` scalar variables an epoch, each linked to its predecessor and to the
  epoch's first (a stand-in for a keyframe's pose, velocity, clock and range errors);
- ``persistent``: the same, plus ``PERSISTENT`` variables that every epoch's factors touch (a
  stand-in for the ambiguities of arcs tracked since the start, or a target).

Figures: the median update time (ms) per block of ``BLOCK`` epochs, and the last block over the
first. Profile (``perf record -g`` on the chain, 3,000 epochs): 67 % of the process in
``gtsam::BayesTree<ISAM2Clique>::~BayesTree``. In ``ISAM2::recalculateIncremental`` the top of
the tree is re-eliminated into a temporary Bayes tree, to whose new cliques the untouched
subtrees (the orphans) are attached as children; when that temporary tree goes out of scope its
destructor (GTSAM PR 1441: a breadth-first walk instead of recursive destruction, to avoid stack
overflow) visits every clique below its roots, so the whole tree, although none of those cliques
is freed. Every update therefore costs time proportional to the number of cliques. In the cpgps
iSAM2 run (perf, the whole process) the destructor is 8.5 % of the samples, next to 2.6 % in
``ISAM2::relinearizeAffectedFactors``, whose candidate factors are every factor of every
re-eliminated variable (the ambiguities of long arcs hold up to 1,200 factors each: the
``persistent`` case). Neither is reachable from Python with the 4.3.0 wheel: the fix belongs
upstream (the walk could stop at cliques that another owner still holds).

``python -m benchmarks.probe_isam2_tree_growth`` writes ``benchmarks/results/probe-isam2-tree-growth.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.harness import write

EPOCHS, WIDTH, PERSISTENT, BLOCK = 3000, 11, 10, 500


def _updates(persistent, epochs):
    """Per-update times (s) of iSAM2 fed ``epochs`` epochs of the probe's graph."""
    import gtsam

    params = gtsam.ISAM2Params()
    params.setFactorization("QR")
    params.enableRelinearization = False
    isam = gtsam.ISAM2(params)
    unit = gtsam.noiseModel.Isotropic.Sigma(1, 1.0)
    x = lambda k, i: gtsam.symbol("x", k * 64 + i)  # noqa: E731
    n = lambda a: gtsam.symbol("n", a)  # noqa: E731
    times = []
    for k in range(epochs):
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        for i in range(WIDTH):
            values.insert(x(k, i), 0.0)
            if k == 0:
                graph.add(gtsam.PriorFactorDouble(x(0, i), 0.0, unit))
            else:
                graph.add(gtsam.BetweenFactorDouble(x(k - 1, i), x(k, i), 0.0, unit))
            if i:
                graph.add(gtsam.BetweenFactorDouble(x(k, 0), x(k, i), 0.0, unit))
        if persistent:
            for a in range(PERSISTENT):
                if k == 0:
                    values.insert(n(a), 0.0)
                    graph.add(gtsam.PriorFactorDouble(n(a), 0.0, unit))
                graph.add(gtsam.BetweenFactorDouble(x(k, 0), n(a), 0.0, unit))
        t0 = time.perf_counter()
        isam.update(graph, values)
        times.append(time.perf_counter() - t0)
    return np.array(times)


def run(quick=False):
    epochs = 600 if quick else EPOCHS
    block = 100 if quick else BLOCK
    cases = []
    for label, persistent in (("chain", False), ("persistent", True)):
        t0 = time.perf_counter()
        ms = _updates(persistent, epochs) * 1e3
        seconds = time.perf_counter() - t0
        medians = [float(np.median(ms[a:a + block])) for a in range(0, epochs, block)]
        cases.append({"case": f"{label}: {WIDTH} variables an epoch" + (f", {PERSISTENT} persistent" if persistent else "")
                      + f", {epochs} epochs", "median_s": float(np.median(ms)) / 1e3, "min_s": float(ms.min()) / 1e3,
                      "max_s": float(ms.max()) / 1e3, "total_s": seconds,
                      "median_update_ms_per_block": [round(m, 3) for m in medians], "block_epochs": block,
                      "last_over_first_block": round(medians[-1] / medians[0], 2)})
    return write("probe-isam2-tree-growth", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(run().read_text())
