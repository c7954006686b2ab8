"""Estimators: the EKF baseline (:mod:`.ekf`) and the factor-graph estimators (:mod:`.graph`).

:func:`estimate` is the one dispatch (the CLI, the study and the benchmarks call it): an
estimator's name and its options in, a tuple of :class:`~fgsar.data.estimate.Estimate` out, the
estimator's answer first; ``isam2`` adds its final smoothed solution second.
"""

from __future__ import annotations

from fgsar.errors import FgsarError

#: The estimators :func:`estimate` runs, with the options type each takes.
ESTIMATORS = ("ekf", "ekf-white-bias", "ekf-paper", "batch", "isam2", "fixed-lag")
_EKF = ("ekf", "ekf-white-bias", "ekf-paper")
_GRAPH = ("batch", "isam2", "fixed-lag")


def options_type(name):
    """The options class of estimator ``name`` (``EkfOptions`` or ``GraphOptions``)."""
    _check_name(name)
    if name in _GRAPH:
        from fgsar.estimators.graph import GraphOptions

        return GraphOptions
    from fgsar.estimators.ekf import EkfOptions

    return EkfOptions


def default_options(name, receiver):
    """The default options of estimator ``name`` for a Mission of ``receiver`` (``ekf``: the
    full-order EKF; ``ekf-paper``: the paper's reduced-order filter for that receiver;
    ``ekf-white-bias``: the EKF without IMU-bias states)."""
    _check_name(name)
    if name in _GRAPH:
        from fgsar.estimators import graph

        return graph.GraphOptions()
    from fgsar.estimators import ekf

    return {"ekf-paper": lambda: ekf.paper_options(receiver), "ekf-white-bias": ekf.white_bias_options,
            "ekf": ekf.EkfOptions}[name]()


def _check_name(name):
    if name not in ESTIMATORS:
        raise FgsarError(f"estimator {name!r}: expected one of {', '.join(ESTIMATORS)}")


def estimate(mission, name, options=None, *, init=None, progress=None, smoothed=True):
    """Run estimator ``name`` on ``mission``; returns a tuple of Estimates.

    ``options``: the estimator's options (:func:`options_type`), None for its defaults (for
    ``ekf-paper``, the paper's reduced-order filter for the Mission's receiver,
    :func:`fgsar.estimators.ekf.paper_options`; for ``ekf-white-bias``, the EKF without IMU-bias
    states, :func:`fgsar.estimators.ekf.white_bias_options`). ``init``: batch only, the Estimate the smoother
    starts from (None: the EKF's). ``progress(done, total)``: online estimators, per epoch.
    ``smoothed``: iSAM2 only; False leaves out its final smoothed solution (one answer returned).
    """
    _check_name(name)
    kind = options_type(name)
    if options is not None and not isinstance(options, kind):
        raise FgsarError(f"estimator {name}: options must be {kind.__name__}, got {type(options).__name__}")
    if init is not None and name != "batch":
        raise FgsarError(f"estimator {name}: only batch starts from an initial estimate")
    if name in _EKF:
        from fgsar.estimators import ekf

        return (ekf.run(mission, default_options(name, mission.receiver) if options is None else options),)
    from fgsar.estimators import graph

    options = default_options(name, mission.receiver) if options is None else options
    if name == "batch":
        return (graph.batch(mission, options, init=init),)
    if name == "isam2":
        online, smooth = graph.isam2(mission, options, progress=progress, smoothed=smoothed)
        return (online, smooth) if smoothed else (online,)
    return (graph.fixed_lag(mission, options, progress=progress),)
