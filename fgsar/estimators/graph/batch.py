"""Whole-mission smoothing (the batch estimator)."""

from __future__ import annotations

import time

import gtsam
import numpy as np

from fgsar.data.estimate import Estimate
from fgsar.data.mission import Mission, validate_mission
from fgsar.errors import FgsarError
from fgsar.estimators import ekf
from fgsar.estimators.ekf.updates import gate_thresholds
from fgsar.estimators.graph.builder import build
from fgsar.estimators.graph.code_levels import MAX_CODE_STEPS, code_level_step
from fgsar.estimators.graph.covariance import _smoothed_estimate
from fgsar.estimators.graph.fixing import _ambiguity_table, resolve_ambiguities
from fgsar.estimators.graph.imu_rows import IMU_FAULT_SCALE
from fgsar.estimators.graph.options import (
    IMU_FAULT_CANDIDATES_BY_RECEIVER,
    IMU_LIKELIHOOD_RATIO_BY_RECEIVER,
    GraphOptions,
    code_level_screen,
)
from fgsar.estimators.graph.solve import _small_step, _solve_whole, _unconstrained_message, check_determined


def batch(mission: Mission, options: GraphOptions = GraphOptions(), init: Estimate | None = None) -> Estimate:
    """Whole-mission smoothing: Gauss-Newton (QR), Levenberg-Marquardt where a Gauss-Newton step
    would raise the error, with marginal covariances."""
    validate_mission(mission)
    check_determined(mission)
    candidates = imu_fault_candidates(options, mission.receiver)
    likelihood_ratio = imu_fault_likelihood_ratio(options, mission.receiver)
    code_screen = code_level_screen(options, mission.receiver)
    if init is None:
        init = ekf.run(mission)
    t0 = time.perf_counter()
    steps, iterations = [], 0
    while True:  # the IMU screens; and again with each code step the level screen finds
        mg, values, tree, its = _screened_solve(mission, init, options, candidates, likelihood_ratio, steps)
        iterations += its
        if not code_screen or len(steps) >= MAX_CODE_STEPS:
            break
        step = code_level_step(mg, values, options.gate_sigma, given=steps)[0]
        if step is None:
            break
        steps.append(step[:3])
        tree = None
    b = mg.builder
    solve = lambda values, ordering=None: _solve_whole(mg.graph, values, options, ordering)  # noqa: E731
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
    est.rejected_by_kind = b.rejected_by_kind()
    if flags is not None:
        est.ambiguity_fixed, est.ambiguity_dd_cycles = flags, _ambiguity_table(b, flags, values.atDouble)
    return est


def _screened_solve(mission, init, options, candidates, likelihood_ratio, code_steps):
    """Build and solve, then the IMU screens: one solve, and one more for each interval left out.
    Returns ``(MissionGraph, values, tree, linearizations)``."""
    faults, iterations = {}, 0
    for _ in range(MAX_IMU_FAULTS + 1):
        mg = build(mission, init, options, faults, code_steps)
        ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(mg.graph)  # the structure stays while relinearizing
        values, tree, its = _relinearizing_gauss_newton(mg, options, ordering)
        iterations += its
        fault = None
        if len(faults) < MAX_IMU_FAULTS:
            fault = _imu_fault(mg, values, options)
            if fault is not None and candidates > 1:
                fault = _explaining_interval(mission, init, options, faults, mg, values, candidates, code_steps)[1:]
            elif fault is None and likelihood_ratio:
                fault = _likelihood_ratio_fault(mission, init, options, faults, mg, values, code_steps)
        if fault is None:
            break
        faults[fault[0]] = fault[1]
        tree = None
    return mg, values, tree, iterations


def imu_fault_candidates(options, receiver):
    """How many candidate intervals the batch's IMU screen tries (``GraphOptions.imu_fault_candidates``;
    "by-receiver": ``IMU_FAULT_CANDIDATES_BY_RECEIVER``'s count for ``receiver``)."""
    n = options.imu_fault_candidates
    if n == "by-receiver":
        return IMU_FAULT_CANDIDATES_BY_RECEIVER[receiver]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise FgsarError(f"batch: imu_fault_candidates must be a whole number >= 1 or 'by-receiver', got {n!r}")
    return n


def imu_fault_likelihood_ratio(options, receiver):
    """Whether the batch's second IMU screen runs (``GraphOptions.imu_fault_likelihood_ratio``;
    "by-receiver": ``IMU_LIKELIHOOD_RATIO_BY_RECEIVER``'s for ``receiver``)."""
    on = options.imu_fault_likelihood_ratio
    if on == "by-receiver":
        return IMU_LIKELIHOOD_RATIO_BY_RECEIVER[receiver]
    if not isinstance(on, bool):
        raise FgsarError(f"batch: imu_fault_likelihood_ratio must be True, False or 'by-receiver', got {on!r}")
    return on


#: At most this many intervals are left out, one a solve (a CHOICE: a mission with more faulty
#: intervals than this needs its IMU record looked at, not screened).
MAX_IMU_FAULTS = 5


def _imu_fault(mg, values, options):
    """The IMU intervals' gross-error screen (``gate_sigma``; None: off), after the solve: the IMU
    factor with the largest chi-square (twice its error at the solution, 9 rows), when beyond the
    EKF's gate for 9 rows (``ekf.updates.gate_thresholds``), is the interval :func:`batch` leaves
    out, building and solving the graph again with it (``build``'s ``imu_faults``: the faulty
    sensor's noise in its factor scaled by ``IMU_FAULT_SCALE``, :func:`_faulty_sensors`, its SAR
    samples left out, whose antenna is predicted through its increments); at most
    ``MAX_IMU_FAULTS``. Built again, not solved on from the solution: from there, with its SAR
    factors linearized at a target the fault had pulled 800 m, the relinearizations ran out and
    the target stopped 19 m off, against 4.2 m built again. One IMU increment +5 m/s (sgps,
    700 s) gave its interval's factor a chi-square of 1,950 at the solution and the next largest
    150 (the fault spread along the trajectory), against at most 0.1 on the clean mission (the
    factors' noise, with bias instability and the manoeuvre terms as white noise, is
    conservative). Returns ``(k, (gyro scale, accelerometer scale))`` or None."""
    if options.gate_sigma is None:
        return None
    b, graph = mg.builder, mg.graph
    chi2 = _imu_chi2(mg, values)  # an interval already left out is not tested again
    if not chi2.size or chi2.max() <= gate_thresholds(options.gate_sigma, 9)[9]:
        return None
    k = int(np.argmax(chi2)) + 1
    return k, _faulty_sensors(graph.at(int(b.imu_index[k])), values, options.gate_sigma)


def _imu_chi2(mg, values):
    """Twice each IMU interval's factor error at ``values`` (epochs 1..n-1; 0 for an interval
    already left out)."""
    b, graph = mg.builder, mg.graph
    return np.array([0.0 if k in b.imu_fault_scale else 2.0 * graph.at(int(b.imu_index[k])).error(values)
                     for k in range(1, mg.n_epochs)])


#: The batch's second IMU screen (``GraphOptions.imu_fault_likelihood_ratio``) looks only where an
#: interval's chi-square at the solution is beyond this (a CHOICE: the IMU factors' noise is
#: conservative, so on clean missions the largest is far below its 9 rows: at most 0.27 on 36
#: clean U-2 missions of 600-700 s, tuning seeds 1001-1006, every receiver, and 0.36 on the
#: targeting study's 300; after a 2 m/s accelerometer burst on sgps 15, under the gate's 46,
#: with the batch 24 m off). Clean missions under it take no extra solve.
IMU_LIKELIHOOD_RATIO_TRIGGER_CHI2 = 1.0
#: How many intervals (the largest chi-squares) the second screen tries (a CHOICE: five, as
#: ``benchmarks/probe_batch_imu_candidates.py`` tried).
IMU_LIKELIHOOD_RATIO_CANDIDATES = 5


def _likelihood_ratio_fault(mission, init, options, faults, mg, values, code_steps=()):
    """The batch's second IMU screen, for a fault its solution has spread under the first's gate.
    The IMU factors' noise is conservative, so a sub-floor fault the solution spreads along the
    trajectory leaves each interval's residual under the gate while the fit as a whole pays for
    it: leaving the faulty interval out then lowers the total error by far more than its 9 rows
    explain. So, where an interval's chi-square passes ``IMU_LIKELIHOOD_RATIO_TRIGGER_CHI2``, the
    ``IMU_LIKELIHOOD_RATIO_CANDIDATES`` largest are each left out and solved again
    (:func:`_explaining_interval`), and the best is kept when twice the fall of the total error
    (the generalized likelihood ratio of a fault in that interval) is beyond the gate for 9 rows
    (``ekf.updates.gate_thresholds``). Returns ``(k, scales)`` as :func:`_imu_fault`, or None."""
    if options.gate_sigma is None:
        return None
    chi2 = _imu_chi2(mg, values)
    if not chi2.size or chi2.max() <= IMU_LIKELIHOOD_RATIO_TRIGGER_CHI2:
        return None
    err, k, scales = _explaining_interval(mission, init, options, faults, mg, values, IMU_LIKELIHOOD_RATIO_CANDIDATES,
                                          code_steps)
    ratio = 2.0 * (mg.graph.error(values) - err)
    return (k, scales) if ratio > gate_thresholds(options.gate_sigma, 9)[9] else None


def _explaining_interval(mission, init, options, faults, mg, values, candidates, code_steps=()):
    """Of the ``candidates`` intervals with the largest chi-squares at the
    solution ``values``, the one that, left out (with :func:`_faulty_sensors`' scales) and the
    graph built and solved again, gives the least total error: the interval that explains the
    fault (the solution spreads a fault, so its largest residual can lie elsewhere). Returns
    ``(total error, k, scales)``."""
    chi2 = _imu_chi2(mg, values)
    best = None
    for k in np.argsort(chi2)[::-1][:candidates] + 1:
        k = int(k)
        trial = {**faults, k: _faulty_sensors(mg.graph.at(int(mg.builder.imu_index[k])), values, options.gate_sigma)}
        mgt = build(mission, init, options, trial, code_steps)
        vt, _, _ = _relinearizing_gauss_newton(mgt, options, gtsam.Ordering.ColamdNonlinearFactorGraph(mgt.graph))
        err = mgt.graph.error(vt)
        if best is None or err < best[0]:
            best = (err, k, trial[k])
    return best


def _faulty_sensors(factor, values, gate_sigma):
    """(gyro, accelerometer) noise scale for an IMU factor the screen leaves out. The rotation
    rows and the position-velocity rows, each against its own covariance block and its gate (3
    and 6 rows): the rotation failing by more, relative to its gate, puts the fault in the gyros
    (their noise scaled, and the accelerometers', whose increments they turn); else it is in the
    accelerometers alone, and the interval's rotation stays linked (left unlinked, the heading of
    the rest of the mission is free to drift, and SAR's range rates feel it). The two differ by
    orders: one accelerometer increment +5 m/s (sgps, 700 s): rotation 34, position-velocity
    2,200; a gyro fault's rotation residual is whitened by the gyro noise over one interval
    (about 4e-7 rad for this IMU)."""
    e = np.asarray(factor.unwhitenedError(values), float)  # rows: rotation, position, velocity
    cov = np.asarray(factor.preintegratedMeasurements().preintMeasCov(), float)
    rot = float(e[:3] @ np.linalg.solve(cov[:3, :3], e[:3])) / gate_thresholds(gate_sigma, 3)[3]
    pv = float(e[3:] @ np.linalg.solve(cov[3:, 3:], e[3:])) / gate_thresholds(gate_sigma, 6)[6]
    return (IMU_FAULT_SCALE, IMU_FAULT_SCALE) if rot > pv else (1.0, IMU_FAULT_SCALE)


def _relinearizing_gauss_newton(mg, options, ordering):
    """Gauss-Newton (QR) on the whole graph with the outer relinearization inside it.

    After each step, when the solution has moved farther than ``relin_position_m`` /
    ``relin_velocity_mps`` from the guesses the IMU factors were compensated with (or a target
    farther than ``relin_sar_target_m`` from its SAR factors' point), those factors are rebuilt
    at the new solution (at most ``max_outer`` times) and the iteration goes on with them, instead
    of first converging on the old factors (measured, sgps 600 s: 5 eliminations -> 3; with the
    small-step test below, 2 on the U-2 missions of 1,200 s). The first step, whose elimination
    no covariance reads, is by sequential Cholesky where GTSAM takes it (:func:`_cholesky_step`).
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
            tree = lin = None  # the last elimination and linear graph go before the next are made
            lin = graph.linearize(values)
            delta = _cholesky_step(lin, ordering) if it == 1 else None
            if delta is None:
                tree = lin.eliminateMultifrontal(ordering, gtsam.EliminateQR)
                delta = tree.optimize()
                lin = None  # kept only after a Cholesky step, for the QR tree a convergence there needs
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
                if tree is None:  # the Cholesky step converged: the covariances need QR's tree there
                    tree = lin.eliminateMultifrontal(ordering, gtsam.EliminateQR)
                break
    except RuntimeError as exc:
        raise FgsarError(_unconstrained_message(exc)) from None
    return values, tree, it


def _cholesky_step(lin, ordering):
    """The Gauss-Newton step of the linearized graph ``lin`` by GTSAM's sequential Cholesky
    (``eliminateSequential``'s default, ``EliminatePreferCholesky``), or None where GTSAM refuses
    the system as indeterminate (the caller takes QR's step then).

    For the first step only: its elimination is not kept (the outer relinearization follows it,
    and the covariances are read from the converged step's QR tree), so it needs no Bayes tree,
    and the sequential Cholesky eliminates the sgps / dgps graphs in about 0.4 of the multifrontal
    QR's time (tuning seed 1001, 1,200 s: 63 / 96 ms against 163 / 196 ms; the step within
    1.1e-4 of QR's in any coordinate, the final answer within 5.7e-7 m, the position sigmas
    1.6e-6 relative, both being one QR step from the end). The multifrontal Cholesky is refused (a
    frontal block's condition; ``dev-cholesky.json``). Kept under ``probe_batch_cholesky``'s
    pre-registered rule (sgps, dgps); the carrier-phase graphs, refused at their ambiguity links
    while those were 1e-6 cycles, take it since ``probe_batch_cholesky_carrier`` (links 1e-4
    cycles: passed at 300 to 14,800 s, the fighter and the RTK scenarios). At 14,800 s the first
    elimination is 1.25 / 1.04 s against QR's 4.49 / 3.08 s (sgps / cpgps, development look)."""
    try:
        return lin.eliminateSequential(ordering).optimize()
    except RuntimeError:
        return None
