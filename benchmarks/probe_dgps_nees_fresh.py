"""Pre-registered probe (issue 18, 2026-12-22): is the dgps target NEES below 3 beyond sampling?

On the evaluation seeds (90001-90100) every dgps estimator's mean target NEES after set 2 is
2.49-2.65 and ``ekf-paper``'s interval (2.16-2.89) excludes 3; on seeds 92001-92100 ``ekf-paper``
gave 2.60, on the tuning seeds 3.54, and the development look ``dev_dgps_target_split`` found
no error source whose removal moves the full EKF's ratio beyond sampling. This probe measures
the mean on three times the runs, on seeds never used before. Protocol, fixed before its runs:
seeds 94001-94300 (300 runs per receiver), ``scenarios/u2_racetrack.toml`` cut at 700 s (the
targeting benchmarks' mission), receivers dgps and cpgps (cpgps the control: in band on the
evaluation seeds), estimators ``ekf`` and ``ekf-paper`` as shipped, the same Mission for both.
Per run, the target NEES after set 2 (at the first epoch at or after the last SAR sample) and
its per-NED-axis squared error and variance. Per cell: the mean NEES with a BCa 95 % interval
(``analysis.metrics.mean_interval``), the chi-square band for 300 runs (``nees_band``) and the
per-axis mean squared error over mean variance. Decision rule: a cell whose interval lies wholly
below 3 has a target covariance over-stated beyond sampling on fresh seeds (a model effect, to
be traced, not retuned on these seeds); a cell whose interval holds 3 is consistent, and the
evaluation seeds' dgps figures are then read as sampling at their precision.

Outcome (2026-12-22 on 2c040d8, 1,963 s on 2 cores; ``probe-dgps-nees-fresh.json``; band for 300
runs 2.73-3.28): dgps ekf 2.85 (2.61-3.12), dgps ekf-paper 2.91 (2.65-3.20), cpgps ekf 3.05
(2.79-3.35): consistent; cpgps ekf-paper 2.72 (2.48-2.98): over-stated beyond sampling, at its
scale then (2); traced and retuned to 1 by ``tune_paper_cpgps_below_grid`` (``docs/sar.md``), so
this file's cpgps ekf-paper row is of the filter before that retune.

``python -m benchmarks.probe_dgps_nees_fresh`` writes ``benchmarks/results/probe-dgps-nees-fresh.json``.
"""

from __future__ import annotations

import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 700.0
SEEDS = tuple(range(94001, 94301))
RECEIVERS = ("dgps", "cpgps")
ESTIMATORS = ("ekf", "ekf-paper")


def _one(args):
    """One run: (receiver, seed, {estimator: (NEES, squared error NED (3,), variance NED (3,))})."""
    receiver, seed = args
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    from analysis.metrics import run_errors
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    sc = load_scenario(SCENARIO).truncated(DURATION_S)
    m, tr, _ = simulate(sc, receiver, seed)
    last = sc.sar.looks[-1]
    out = {}
    for name in ESTIMATORS:
        (e,) = estimate(m, name)
        r = run_errors(e, tr)
        k = int(np.searchsorted(r.time_s, last.time_s + (last.count - 1) * last.interval_s))
        err, cov = r.target_n_m[k, 0], r.target_cov_n_m2[k, 0]
        out[name] = (float(err @ np.linalg.solve(cov, err)), err**2, np.diag(cov).copy())
    return receiver, seed, out


def run():
    from analysis.metrics import mean_interval, nees_band

    t0 = time.perf_counter()
    tasks = [(rx, s) for rx in RECEIVERS for s in SEEDS]
    with get_context("spawn").Pool(2) as pool:
        res = pool.map(_one, tasks, chunksize=5)
    cases = []
    for rx in RECEIVERS:
        for name in ESTIMATORS:
            rows = [o[name] for x, _, o in res if x == rx]
            nees = np.array([n for n, _, _ in rows])
            sq = np.stack([q for _, q, _ in rows])
            var = np.stack([v for _, _, v in rows])
            mean, lo, hi = mean_interval(nees)
            band = nees_band(nees.size, 3)
            cases.append({"case": f"{rx} {name}", "median_s": float("nan"), "min_s": float("nan"),
                          "max_s": float("nan"), "runs": int(nees.size),
                          "target_nees_after_set_2": round(mean, 3), "interval_95": [round(lo, 3), round(hi, 3)],
                          "nees_band_95": [round(float(band[0]), 3), round(float(band[1]), 3)],
                          "run_variance": round(float(np.var(nees, ddof=1)), 3),
                          "below_3_beyond_sampling": bool(hi < 3.0),
                          "target_sq_over_var_ned": np.round(sq.mean(0) / var.mean(0), 3).tolist(),
                          "target_rms_ned_m": np.round(np.sqrt(sq.mean(0)), 3).tolist()})
    seconds = time.perf_counter() - t0
    cases.append({"case": "all", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("probe-dgps-nees-fresh", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(run().read_text())
