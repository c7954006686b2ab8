"""Whole-mission smoothing (the batch estimator)."""

from __future__ import annotations

import time

import gtsam
import numpy as np

from fgsar.data.estimate import Estimate
from fgsar.data.mission import Mission, validate_mission
from fgsar.estimators import ekf
from fgsar.estimators.graph.builder import build
from fgsar.estimators.graph.covariance import _smoothed_estimate
from fgsar.estimators.graph.fixing import _ambiguity_table, resolve_ambiguities
from fgsar.estimators.graph.options import GraphOptions
from fgsar.estimators.graph.solve import _solve_whole, check_determined


def batch(mission: Mission, options: GraphOptions = GraphOptions(), init: Estimate | None = None) -> Estimate:
    """Whole-mission smoothing: Gauss-Newton (QR), Levenberg-Marquardt where a Gauss-Newton step
    would raise the error, with marginal covariances."""
    validate_mission(mission)
    check_determined(mission)
    if init is None:
        init = ekf.run(mission)
    t0 = time.perf_counter()
    mg = build(mission, init, options)
    b = mg.builder
    solve = lambda values, ordering=None: _solve_whole(mg.graph, values, options, ordering)  # noqa: E731
    ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(mg.graph)  # the structure stays while relinearizing
    values, iterations = mg.initial, 0
    for outer in range(options.max_outer + 1):
        values, tree, its = solve(values, ordering)
        iterations += its
        dp, dv = b.guess_offset(values)
        dt = b.sar_offset(values)
        if outer == options.max_outer or (dp <= options.relin_position_m and dv <= options.relin_velocity_mps
                                          and dt <= options.relin_sar_target_m):
            break
        for k, f in b.imu_factors_at(values):
            mg.graph.replace(int(b.imu_index[k]), f)
        for i, f in b.sar_factors_at(values):
            mg.graph.replace(int(b.sar_index[i]), f)
    flags = None
    if options.fix_ambiguities and b.rx.carrier:
        fixes, flags, _ = resolve_ambiguities(mg.graph, values, b, options)
        if fixes.size():
            mg.graph.push_back(fixes)
            values, tree, its = solve(values)
            iterations += its
    est = _smoothed_estimate(mission, "batch", mg.graph, values, mg.n_epochs, options, time.perf_counter() - t0,
                             np.zeros(mg.n_epochs), tree)
    est.solver_iterations = iterations
    if flags is not None:
        est.ambiguity_fixed, est.ambiguity_dd_cycles = flags, _ambiguity_table(b, flags, values.atDouble)
    return est
