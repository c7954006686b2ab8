"""Probe (issue 18, diagnostic): why is the dgps target NEES after set 2 below its band for every
estimator (graph study, 100 runs: EKF 2.48, batch 2.45, iSAM2 2.45; band 2.54-3.50)?

Each variant changes one term of the GPS error budget in the scenario, so the simulator and the
estimators' noise model change together (an estimator reads its model from the Mission); if the
conservatism is that term's, its variant brings the target NEES up to 3. Tuning seeds 1-30 (not
the graph study's 90001-90100), the default U-2 scenario at 700 s, dgps, the EKF (the three
estimators share the finding); the target NEES is taken at the end of set 2 (630 s). Variants:

- ``base``: the scenario as it is;
- ``white_code``: the rover's code noise white (correlation time 1 ms, not 0.5 s), so the
  estimators' white-equivalent code sigma is the truth's;
- ``no_station_tropo``: no troposphere (station zenith delay, and the rover's);
- ``no_iono_gradient``: no rover-to-station ionosphere gradient;
- ``no_base_code``: a noiseless station code.

With 30 runs the mean of a 3-dof NEES has a sampling sigma of sqrt(6 / 30) = 0.45, so only a
variant that moves it by about 1 tells; that is what this probe can rule in or out, and why it
prints the per-axis figures and the aircraft position NEES beside it.

Run 2026-12-17 (``benchmarks/results/probe-dgps-target-nees.json``), target NEES after set 2 /
aircraft position NEES: base 2.38 / 2.83, white_code 2.35 / 2.83, no_station_tropo 2.65 / 2.57,
no_iono_gradient 2.48 / 2.85, no_base_code 2.50 / 2.79. No variant moves the target NEES by more
than 0.3 (the sampling sigma is 0.45): the conservatism is not one of these GPS terms alone.

``python -m benchmarks.probe_dgps_target_nees [VARIANTS]`` (comma-separated; default all) writes
``benchmarks/results/probe-dgps-target-nees.json``.
"""

from __future__ import annotations

import dataclasses
import sys
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
SEEDS = tuple(range(1, 31))  # tuning seeds
DURATION_S = 700.0
AFTER_SET_2_S = 630.0  # the second collection's end (570 s + 60 s dwell)
VARIANTS = {
    "base": {},
    "white_code": {"code_loop_tau_s": 1e-3},
    "no_station_tropo": {"tropo_zenith_sigma_m": 1e-6},
    "no_iono_gradient": {"iono_gradient_sigma": 1e-12},
    "no_base_code": {"base_code_sigma_m": 1e-6},
}


def _one(args):
    name, seed = args
    from analysis.metrics import run_errors
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(SCENARIO)
    errors = dataclasses.replace(scen.gps.errors, **VARIANTS[name])
    scen = dataclasses.replace(scen, gps=dataclasses.replace(scen.gps, errors=errors)).truncated(DURATION_S)
    mission, truth, _ = simulate(scen, "dgps", seed)
    (est,) = estimate(mission, "ekf")
    r = run_errors(est, truth)
    k = int(np.searchsorted(r.time_s, AFTER_SET_2_S - 1e-6))
    te, tP = r.target_n_m[k, 0], r.target_cov_n_m2[k, 0]
    pe, pP = r.position_n_m, r.position_cov_n_m2
    return {"variant": name, "seed": seed, "target_nees": float(te @ np.linalg.solve(tP, te)),
            "target_axis_nees": (te**2 / np.diag(tP)).tolist(), "target_err_m": float(np.linalg.norm(te)),
            "position_nees": float(np.einsum("ni,nij,nj->n", pe, np.linalg.inv(pP), pe).mean())}


def run(variants=tuple(VARIANTS)):
    with get_context("spawn").Pool(2) as pool:
        rows = pool.map(_one, [(v, s) for v in variants for s in SEEDS])
    results = []
    for v in variants:
        mine = [r for r in rows if r["variant"] == v]
        nees = np.array([r["target_nees"] for r in mine])
        results.append({
            "case": f"dgps EKF, {v}, {len(mine)} runs", "median_s": float("nan"), "min_s": float("nan"),
            "max_s": float("nan"), "target_nees_after_set_2": float(nees.mean()),
            "target_nees_sampling_sigma": float(np.sqrt(6.0 / nees.size)),
            "target_axis_nees_ned": np.mean([r["target_axis_nees"] for r in mine], axis=0).tolist(),
            "target_rms_ft": float(np.sqrt(np.mean([r["target_err_m"] ** 2 for r in mine])) / 0.3048),
            "aircraft_position_nees": float(np.mean([r["position_nees"] for r in mine])),
        })
    return write("probe-dgps-target-nees", results,
                 f"Diagnostic (issue 18): tuning seeds {SEEDS[0]}-{SEEDS[-1]}, {DURATION_S:.0f} s, dgps EKF; each "
                 "variant changes one GPS error term in the scenario (truth and model together).")


if __name__ == "__main__":
    path = run(tuple(sys.argv[1].split(",")) if len(sys.argv) > 1 else tuple(VARIANTS))
    print(path.read_text())
