"""Development look (issue 18, 2026-12-22, evening; not a decision, not pre-registered): why the
paper's reduced-order filter's cpgps aircraft error is 2.4 times the paper's.

``targeting-graph.json`` (100 runs of 700 s): ``ekf-paper`` cpgps aircraft RMS 3-D 7.71 ft, where
the paper's filter had 3.26 ft and our full-order EKF has 2.86. The paper's CPGPS filter, as ours,
has carrier-phase double differences only (no code rows), one float ambiguity per satellite
started with a small variance (13 ft^2; ours: one epoch's single-difference code sigma, 1.04 m),
and no atmosphere states. On the default scenario the four satellites the receiver tracks change
three times (epochs 1, 331 and 350 of the U-2 mission: the best-GDOP choice as the aircraft
turns), and a carrier-only filter restarts each new arc's ambiguity from one epoch of code. The
paper does not say whether its four satellites changed. This look splits each filter's aircraft
error at the changes: seeds 1-20 (not the evaluation seeds 90001-90100, not the tuning seeds
2000-2059), ``scenarios/u2_racetrack.toml`` cut at 700 s, cpgps, ``ekf`` and ``ekf-paper`` as
shipped; RMS 3-D position error (ft) over 10-330 s (one set of arcs) and 360-700 s (after the
changes), ensemble over the runs.

Outcome (2026-12-22, 153 s on 2 cores; changes at epochs 2, 332 and 351 on every seed): the
changes are not the cause. ``ekf-paper`` 7.72 ft over 10-330 s and 7.33 ft over 360-700 s; the
full-order EKF 3.17 and 1.94 ft. The paper's filter's error is as large before any change as after,
so it is set from the first epoch: with carrier rows only, its position is held by the ambiguities'
starts (one epoch of code each, 1.04 m single-difference sigma) through the double-difference
geometry, where the full EKF has the double-difference code of every epoch. How the paper's filter
got 3.26 ft with the same structure (initial ambiguity variance 13 ft^2, 1.1 m) is not found here:
its geometry, its truth's error sizes and how its ambiguities were started are not given.

``python -m benchmarks.dev_paper_cpgps_arcs`` writes ``benchmarks/results/dev-paper-cpgps-arcs.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 700.0
SEEDS = tuple(range(1, 21))
SPANS_S = {"10-330 s (one set of arcs)": (10.0, 330.0), "360-700 s (after the changes)": (360.0, 700.0)}


def run():
    from analysis.metrics import run_errors
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate
    from fgsar.units import FT_M

    t0 = time.perf_counter()
    scen = load_scenario(SCENARIO).truncated(DURATION_S)
    sq = {}  # (estimator, span) -> per-run mean squared 3-D error (ft^2)
    changes = None
    for seed in SEEDS:
        m, truth, _ = simulate(scen, "cpgps", seed)
        ids = m.gnss.sv_id
        changes = [int(k) + 1 for k in np.flatnonzero(np.any(ids[1:] != ids[:-1], axis=1))]
        for name in ("ekf", "ekf-paper"):
            (e,) = estimate(m, name)
            err = run_errors(e, truth)
            for span, (a, b) in SPANS_S.items():
                w = (err.time_s >= a) & (err.time_s <= b)
                sq.setdefault((name, span), []).append(float(np.mean(np.sum((err.position_n_m[w] / FT_M) ** 2, axis=-1))))
    cases = []
    for (name, span), v in sq.items():
        cases.append({"case": f"cpgps {name}, {span}", "median_s": float("nan"), "min_s": float("nan"),
                      "max_s": float("nan"), "runs": len(v), "rms_3d_ft": float(np.sqrt(np.mean(v)))})
    seconds = time.perf_counter() - t0
    cases.append({"case": "all", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "selection_changes_at_epochs": changes})
    return write("dev-paper-cpgps-arcs", cases, __doc__.split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
