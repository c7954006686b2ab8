"""Scaling of the mission graph (issue 5): linearization time against mission length, and the
cost of the Python SAR factors inside GTSAM's optimizer against the same graph without them."""

from __future__ import annotations

import time
from pathlib import Path

import gtsam
import numpy as np

from benchmarks.harness import measure, write
from fgsar.estimators import ekf, graph
from fgsar.scenario import load_scenario
from fgsar.simulate import simulate

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"


def _without_custom(g):
    out = gtsam.NonlinearFactorGraph()
    for i in range(g.size()):
        f = g.at(i)
        if not isinstance(f, gtsam.CustomFactor):
            out.add(f)
    return out


def _gn(g, values):
    params = gtsam.GaussNewtonParams()
    params.setLinearSolverType("MULTIFRONTAL_QR")  # as the batch smoother (Cholesky: indeterminate)
    return gtsam.GaussNewtonOptimizer(g, values, params).iterate()


def run(quick=False):
    base = load_scenario(SCENARIO)
    cases = []
    reps = 1 if quick else 3
    for duration in (300.0, 1200.0, 3700.0):
        scen = base if duration >= base.duration_s else base.truncated(duration)
        for receiver in ("sgps", "cpgps"):
            m, _, _ = simulate(scen, receiver, 1)
            init = ekf.run(m)
            t0 = time.perf_counter()
            mg = graph.build(m, init)
            build_s = time.perf_counter() - t0
            builtin = _without_custom(mg.graph)
            # Repetitions: at least ``reps`` and at least 2 s of linearizing, so a 10 ms case
            # is not measured on three samples of a timer (the first full run: 38 us/epoch +- 50 %).
            t0 = time.perf_counter()
            mg.graph.linearize(mg.initial)
            lin_reps = max(reps, int(np.ceil(2.0 / max(time.perf_counter() - t0, 1e-3))))
            lin, _ = measure(lambda mg=mg: mg.graph.linearize(mg.initial), repeat=lin_reps, memory=False)
            lin_b, _ = measure(lambda g=builtin, mg=mg: g.linearize(mg.initial), repeat=lin_reps, memory=False)
            # One Gauss-Newton iteration: GTSAM linearizes inside C++, calling the Python factors.
            gn, _ = measure(lambda mg=mg: _gn(mg.graph, mg.initial), repeat=reps, memory=False)
            gn_b, _ = measure(lambda g=builtin, mg=mg: _gn(g, mg.initial), repeat=reps, memory=False)
            n = mg.n_epochs
            cases.append({
                "case": f"{duration:.0f} s, {receiver}: {n} epochs, {mg.graph.size()} factors, {mg.n_custom_factors} Python",
                "median_s": lin["median_s"], "min_s": lin["min_s"], "max_s": lin["max_s"],
                "epochs": n,
                "build_s": build_s,
                "linearize_s": lin["median_s"],
                "linearize_per_epoch_us": 1e6 * lin["median_s"] / n,
                "linearize_builtin_only_s": lin_b["median_s"],
                "linearize_ratio_full_over_builtin": lin["median_s"] / lin_b["median_s"],
                "gauss_newton_iteration_s": gn["median_s"],
                "gauss_newton_per_epoch_us": 1e6 * gn["median_s"] / n,
                "gauss_newton_ratio_full_over_builtin": gn["median_s"] / gn_b["median_s"],
            })
    return write("factors", cases, "Targets (issue 5): time per epoch within 1.5x across 300/1,200/3,700 epochs; "
                 "full graph at most 2x the built-in-only graph at 1,200 epochs.")
