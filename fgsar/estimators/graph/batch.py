"""Whole-mission smoothing (the batch estimator)."""

from __future__ import annotations

import time

import gtsam
import numpy as np

from fgsar.data.estimate import Estimate
from fgsar.data.mission import Mission, validate_mission
from fgsar.errors import FgsarError
from fgsar.estimators import ekf
from fgsar.estimators.graph.builder import build
from fgsar.estimators.graph.covariance import _smoothed_estimate
from fgsar.estimators.graph.fixing import _ambiguity_table, resolve_ambiguities
from fgsar.estimators.graph.options import GraphOptions
from fgsar.estimators.graph.solve import _small_step, _solve_whole, _unconstrained_message, check_determined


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
    values, tree, iterations = _relinearizing_gauss_newton(mg, options, ordering)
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
    est.rejected_measurements = len(b.rejected)
    if flags is not None:
        est.ambiguity_fixed, est.ambiguity_dd_cycles = flags, _ambiguity_table(b, flags, values.atDouble)
    return est


def _relinearizing_gauss_newton(mg, options, ordering):
    """Gauss-Newton (QR) on the whole graph with the outer relinearization inside it.

    After each step, when the solution has moved farther than ``relin_position_m`` /
    ``relin_velocity_mps`` from the guesses the IMU factors were compensated with (or a target
    farther than ``relin_sar_target_m`` from its SAR factors' point), those factors are rebuilt
    at the new solution (at most ``max_outer`` times) and the iteration goes on with them, instead
    of first converging on the old factors (measured, sgps 600 s: 5 eliminations -> 3; with the
    small-step test below, 2 on the U-2 missions of 1,200 s).
    Converged, with no rebuild due: a step that lowers the error by less than 1e-8 relative (as
    :func:`~fgsar.estimators.graph.solve._gauss_newton`), or one that turns no attitude by more
    than ``converge_rotation_rad`` and moves no pose by more than ``converge_translation_m``
    (:func:`_small_step`); ``tree`` is the elimination at the point one converged step from the
    solution (its covariances). Where a step would raise the error, Levenberg-Marquardt (QR)
    takes over from there. Returns ``(values, tree or None, linearizations)``.
    """
    b, graph = mg.builder, mg.graph
    values = mg.initial
    err = graph.error(values)
    tree, rebuilds, it = None, 0, 0
    try:
        while it < options.max_iterations:
            it += 1
            tree = None  # the last elimination goes before the next is made (two would coexist)
            tree = graph.linearize(values).eliminateMultifrontal(ordering, gtsam.EliminateQR)
            delta = tree.optimize()
            new = values.retract(delta)
            new_err = graph.error(new)
            if not np.isfinite(new_err) or new_err > err * (1.0 + 1e-8):
                tree = None
                values, tree, its = _solve_whole(graph, values, options, ordering)
                return values, tree, it + its
            converged = new_err >= err or err - new_err <= 1e-8 * err or _small_step(delta, mg.n_epochs, options)
            if new_err < err:
                values, err = new, new_err
            imu, dd = b.rebuild_due(values)
            if rebuilds < options.max_outer and (imu or dd):
                if imu:
                    for k, f in b.imu_factors_at(values):
                        graph.replace(int(b.imu_index[k]), f)
                    for i, f in b.sar_factors_at(values):
                        graph.replace(int(b.sar_index[i]), f)
                for k, f in b.dd_factors_at(values):  # cheap, and linearized where the IMU factors are
                    graph.replace(int(b.dd_index[k]), f)
                rebuilds += 1
                err = graph.error(values)
                continue
            if converged:
                break
    except RuntimeError as exc:
        raise FgsarError(_unconstrained_message(exc)) from None
    return values, tree, it

