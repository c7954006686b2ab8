"""Development look (issue 18, 2026-12-22, evening; not a decision, not pre-registered): which error
source sets the paper's reduced-order filter's cpgps aircraft error (7.7 ft against the paper's
3.26 ft and our full-order EKF's 2.86 ft; ``dev_paper_cpgps_arcs``: not the satellite changes).

The truth is simulated without one error source at a time (its sigmas scaled by
``dev_dgps_target_split.OFF_SCALE``, 0.1; the same variants: ``slow-off`` ionosphere, its gradient
and the troposphere; ``code-off`` rover and station code noise; ``imu-off`` IMU biases, scale
factors and misalignments) and both filters run as shipped (the Mission's ``spec``, what a filter
assumes, is the shipped scenario's), so the drop of a filter's mean squared aircraft error from
``default`` is that source's share of it. Seeds 1-20 (the same draws of every other error in each
variant: paired), ``scenarios/u2_racetrack.toml`` cut at 700 s, cpgps; figure: the RMS 3-D
aircraft position error (ft) over 10-700 s, per filter and variant. The paper's CPGPS filter has
no atmosphere states and no code rows; if ``slow-off`` brings it near the paper's 3.26 ft, its
excess is our truth's atmosphere (sizes the paper does not give, ``parameters.md``) meeting a
filter that cannot estimate it.

Outcome (2026-12-22, 299 s on 2 cores): aircraft RMS 3-D, ``ekf-paper`` / ``ekf`` (ft), and the
source's share of the default's mean squared error: default 7.51 / 2.60; ``code-off`` 4.72 / 2.53
(shares 0.61 / 0.06); ``slow-off`` 6.32 / 1.24 (0.29 / 0.77); ``imu-off`` 7.41 / 2.61 (0.03 / 0.00).
So the paper's filter's excess is mostly the code noise of its ambiguities' starts (one epoch of
code each: with carrier rows only nothing averages it later), then the atmosphere it has no states
for; the full EKF's error is the atmosphere's. The paper's 3.26 ft with an initial ambiguity
variance of 13 ft^2 (1.1 m, near our 1.04 m) is still not explained: its geometry, code noise and
how its ambiguities were started are not given.

``python -m benchmarks.dev_paper_cpgps_split`` writes ``benchmarks/results/dev-paper-cpgps-split.json``.
"""

from __future__ import annotations

import dataclasses
import time
from multiprocessing import get_context

import numpy as np

from benchmarks.dev_dgps_target_split import SCENARIO, _truth_scenario
from benchmarks.harness import write

DURATION_S = 700.0
SEEDS = tuple(range(1, 21))
VARIANTS = ("default", "slow-off", "code-off", "imu-off")
ESTIMATORS = ("ekf", "ekf-paper")
_SPEC = {}


def _one(args):
    """One run: (variant, seed, {estimator: mean squared 3-D aircraft error over 10-700 s, ft^2})."""
    variant, seed = args
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    from analysis.metrics import run_errors
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate
    from fgsar.units import FT_M

    sc = load_scenario(SCENARIO).truncated(DURATION_S)
    m, tr, _ = simulate(_truth_scenario(sc, variant), "cpgps", seed)
    if variant != "default":
        if "spec" not in _SPEC:
            _SPEC["spec"] = simulate(sc, "cpgps", seed)[0].spec
        m = dataclasses.replace(m, spec=_SPEC["spec"])
    out = {}
    for name in ESTIMATORS:
        (e,) = estimate(m, name)
        r = run_errors(e, tr)
        w = r.time_s >= 10.0
        out[name] = float(np.mean(np.sum((r.position_n_m[w] / FT_M) ** 2, axis=-1)))
    return variant, seed, out


def run():
    t0 = time.perf_counter()
    tasks = [(v, s) for v in VARIANTS for s in SEEDS]
    with get_context("spawn").Pool(2) as pool:
        res = pool.map(_one, tasks, chunksize=4)
    cases = []
    base = {name: np.mean([o[name] for v, _, o in res if v == "default"]) for name in ESTIMATORS}
    for v in VARIANTS:
        for name in ESTIMATORS:
            ms = np.mean([o[name] for vv, _, o in res if vv == v])
            cases.append({"case": f"cpgps {name} {v}", "median_s": float("nan"), "min_s": float("nan"),
                          "max_s": float("nan"), "runs": len(SEEDS), "aircraft_rms_3d_ft": round(float(np.sqrt(ms)), 3),
                          "share_of_default_ms": None if v == "default" else round(float(1.0 - ms / base[name]), 3)})
    seconds = time.perf_counter() - t0
    cases.append({"case": "all", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("dev-paper-cpgps-split", cases, __doc__.split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
