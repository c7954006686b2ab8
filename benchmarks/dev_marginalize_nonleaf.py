"""Dev check (docs/upstream.md): ``ISAM2.marginalizeLeaves`` on a key that is not a leaf.

A chain 0 - 1 - ... - 5 of ``Vector3`` variables (a prior on 0, a between factor from each to the
next) in one iSAM2 update: the Bayes tree is the path 5 -> 4 -> ... -> 0, variable 0 its leaf.
Marginalizing variable 1 alone asks for a non-leaf (0 lies below it). GTSAM's docstring says that
it throws ``MarginalizeNonleafException``; the check prints what happens: whether it threw, the
tree after it, and the variables whose estimate iSAM2 still gives.

``python -m benchmarks.dev_marginalize_nonleaf`` prints the outcome (no file written).
"""

from __future__ import annotations

import gtsam
import numpy as np


def chain(n=6):
    isam = gtsam.ISAM2()
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.5)
    graph.add(gtsam.PriorFactorVector(0, np.zeros(3), noise))
    values.insert(0, np.zeros(3))
    for i in range(1, n):
        graph.add(gtsam.BetweenFactorVector(i - 1, i, np.ones(3), noise))
        values.insert(i, np.zeros(3))
    isam.update(graph, values)
    return isam


def main():
    isam = chain()
    print("before:", isam.dot().replace("\n", " "))
    keys = gtsam.KeyList()
    keys.push_back(1)
    try:
        isam.marginalizeLeaves(keys)
    except Exception as err:  # noqa: BLE001 - what GTSAM raises is the question
        print(f"threw {type(err).__name__}: {err}")
        return
    print("did not throw; after:", isam.dot().replace("\n", " "))
    print("estimate keys:", list(isam.calculateEstimate().keys()))


if __name__ == "__main__":
    main()
