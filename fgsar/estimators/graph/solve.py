"""Solving the whole graph (Gauss-Newton and Levenberg-Marquardt with QR), iSAM2 settings, errors."""

from __future__ import annotations

import gtsam
import numpy as np

from factors import keys as K
from fgsar.data.mission import Mission
from fgsar.errors import FgsarError

# ------------------------------------------------------------------ solving
NO_INFORMATION_SIGMA_M = 1e7  # a prior looser than the Earth carries no information


def check_determined(mission: Mission):
    """Raise, naming the variable, when the graph would have a variable nothing determines.

    Everything the builder adds is tied to a prior or a process model except the targets,
    whose only ties are their prior and their SAR looks; a target with no look and a prior
    looser than ``NO_INFORMATION_SIGMA_M`` would give a meaningless estimate.
    """
    seen = set(int(t) for t in mission.sar.target_id)
    for j, tid in enumerate(mission.targets.target_id):
        sig = np.sqrt(np.max(np.linalg.eigvalsh(mission.targets.covariance_e_m2[j])))
        if int(tid) not in seen and not sig < NO_INFORMATION_SIGMA_M:
            raise FgsarError(
                f"graph: the system is not determined near variable t{int(tid)}: a target needs a SAR look "
                f"(or a prior tighter than {NO_INFORMATION_SIGMA_M:.0e} m) to be estimated"
            )


def symbol_named(err):
    """The variable GTSAM's indeterminate-system error names (``"x12"``), or ``""``."""
    name = ""
    for line in str(err).splitlines():
        if "Symbol:" in line:
            name = line.split("Symbol:")[1].strip(" ).")
    return name


def _unconstrained_message(err):
    """Translate GTSAM's indeterminate-system error into one naming the variable."""
    name = symbol_named(err)
    hints = {
        "t": "a target needs a SAR look (or a tighter prior) to be estimated",
        "n": "an ambiguity needs its satellite's double differences on at least one epoch",
        "r": "a range-error variable needs its pseudorange",
        "c": "the clock needs pseudoranges at its epoch",
        "x": "a pose needs IMU factors to its neighbours and GNSS or a prior",
        "v": "a velocity needs IMU factors to its neighbours",
    }
    hint = hints.get(name[:1], "add a measurement or prior that involves it")
    return f"graph: the system is not determined near variable {name or '?'}: {hint}"

#: Relative rise of the graph error that a Gauss-Newton step may show at convergence (rounding).
#: A CHOICE from a measurement (2026-12-16, cpgps 300 s, the iSAM2 smoothed solve): the converged
#: step rose the error by 2.8e-8 relative (the 0.1 mm tie factors), which at the earlier 1e-8
#: sent the solve to Levenberg-Marquardt for 1.2 s; 1e-6 of an error of 1,000 is 1e-3 in cost.
ROUNDING_REL = 1e-6


def _gauss_newton(graph, values, max_iterations, ordering=None, small_step=None):
    """Gauss-Newton on the whole graph with multifrontal QR.

    Returns ``(values, tree, iterations)``: the solution and the elimination made at the last
    linearization point, one converged step from ``values`` (its covariances are the
    solution's to the step's size); ``tree`` is None when a step would raise the error
    (the caller falls back to Levenberg-Marquardt from ``values``). Converged: the relative
    error decrease below 1e-8, Levenberg-Marquardt's tolerance here (measured at 1,200 s: both
    take 3 iterations from the EKF's trajectory and agree to 4 um; the time is the QR
    elimination, so undamped steps cost the same, and the last elimination serves the
    covariances). A step that raises the error by less than ``ROUNDING_REL`` counts as converged
    to rounding, not as a failed step. ``small_step(delta)``, if given, also ends the iteration
    after a step it deems small (:func:`_small_step`).
    """
    if ordering is None:
        ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    err = graph.error(values)
    tree = None
    for it in range(1, max_iterations + 1):
        tree = None  # the last elimination goes before the next is made (two would coexist)
        tree = graph.linearize(values).eliminateMultifrontal(ordering, gtsam.EliminateQR)
        delta = tree.optimize()
        new = values.retract(delta)
        new_err = graph.error(new)
        if not np.isfinite(new_err) or new_err > err * (1.0 + ROUNDING_REL):
            return values, None, it
        if new_err >= err:  # converged to rounding: ``tree`` is linearized at ``values`` itself
            return values, tree, it
        done = err - new_err <= 1e-8 * err or (small_step is not None and small_step(delta))
        values, err = new, new_err
        if done:
            break
    return values, tree, it


def _solve_whole(graph, values, options, ordering=None, n_epochs=None):
    """Gauss-Newton on the whole graph, Levenberg-Marquardt (QR) from where a Gauss-Newton step
    would raise the error; returns ``(values, tree or None, iterations)`` (see :func:`_gauss_newton`;
    ``iterations`` counts the linearizations of both). With ``n_epochs`` (the graph's keyframes),
    a small step (:func:`_small_step`) also ends the Gauss-Newton iteration."""
    small = None if n_epochs is None else (lambda delta: _small_step(delta, n_epochs, options))
    try:
        values, tree, iterations = _gauss_newton(graph, values, options.max_iterations, ordering, small)
        if tree is None:
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(options.max_iterations)
            params.setRelativeErrorTol(1e-8)
            params.setAbsoluteErrorTol(1e-8)
            params.setLinearSolverType("MULTIFRONTAL_QR")  # see the module docstring (stiff inertial chain)
            lm = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
            values = lm.optimize()
            iterations += lm.iterations()
    except RuntimeError as err:
        raise FgsarError(_unconstrained_message(err)) from None
    return values, tree, iterations

def _isam2_params(options):
    p = gtsam.ISAM2Params()
    p.setFactorization("QR")  # Cholesky reports an indeterminate system (see the module docstring)
    tm = gtsam.ISAM2ThresholdMap()
    o = options
    tm.insert(("x", np.array([o.relin_rotation_rad] * 3 + [o.relin_translation_m] * 3)))
    tm.insert(("v", np.full(3, o.relin_velocity_threshold_mps)))
    tm.insert(("b", np.array([1e-3] * 3 + [1e-5] * 3)))  # 4 times the accel bias sigma; 2 deg/h
    tm.insert(("t", np.full(3, o.relin_target_m)))
    for c in "cdhwrnzimg":  # linear variables: never relinearized
        tm.insert((c, np.full(1, 1e12)))
    tm.insert(("s", np.full(4, 1e12)))  # SAR collection biases: in pre-linearized factors only
    p.setRelinearizeThreshold(tm)
    p.setOptimizationParams(gtsam.ISAM2GaussNewtonParams(o.wildfire))
    return p


def _small_step(delta, n_epochs, options):
    """Whether the Gauss-Newton step ``delta`` turns every attitude by less than
    ``converge_rotation_rad`` and moves every pose by less than ``converge_translation_m``: the
    graph is nonlinear in the attitude only (the IMU factors), so the step after such a one is of
    the order of its rotation squared (measured, U-2 missions of 1,200 s, seed 1000: after a step
    of 3.7e-6 rad and 4.7 cm the next moved no pose by more than 5.5e-6 m)."""
    rot = trans = 0.0
    for k in range(n_epochs):
        d = delta.at(K.X(k))
        rot = max(rot, float(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))
        trans = max(trans, float(d[3] * d[3] + d[4] * d[4] + d[5] * d[5]))
    return rot < options.converge_rotation_rad**2 and trans < options.converge_translation_m**2
