"""EKF baseline: time per run, vectorized throughput, and the full Monte Carlo
consistency check and paper tables (issue 4) on the 1,200 s analysed window."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from analysis.metrics import consistency_ratio, nees, nees_band, run_errors
from analysis.paper_tables import (
    PAPER_AIRCRAFT,
    PAPER_TARGET_IMPROVEMENT_PCT,
    aircraft_table,
    targeting_table,
)
from benchmarks.harness import measure, write
from fgsar.estimators import ekf
from fgsar.scenario import load_scenario
from fgsar.simulation.simulate import simulate

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
SEED0 = 5000  # Monte Carlo seeds 5000.. (tests use 1..48, tuning used 1000-1011)


def run(quick=False):
    scen = load_scenario(SCENARIO).truncated(1200.0)
    runs = 16 if quick else 100
    cases = []
    for receiver in ("sgps", "dgps", "cpgps"):
        sims = [simulate(scen, receiver, SEED0 + k) for k in range(runs)]
        missions = [m for m, _, _ in sims]
        one, _ = measure(lambda m=missions[0]: ekf.run(m), repeat=1 if quick else 3, memory=False)
        t0 = time.perf_counter()
        ests = ekf.run(missions)
        batch_s = time.perf_counter() - t0
        errs = [run_errors(e, t) for e, (_, t, _) in zip(ests, sims)]
        pos = np.stack([r.position_n_m for r in errs])
        ratios = {
            "position": consistency_ratio(pos, np.stack([r.position_sigma_m for r in errs])).tolist(),
            "velocity": consistency_ratio(
                np.stack([r.velocity_n_mps for r in errs]), np.stack([r.velocity_sigma_mps for r in errs])
            ).tolist(),
            "attitude": consistency_ratio(
                np.stack([r.attitude_n_rad for r in errs]), np.stack([r.attitude_sigma_rad for r in errs])
            ).tolist(),
        }
        te = np.stack([r.target_n_m[-1, 0] for r in errs])[:, None]
        tc = np.stack([r.target_cov_n_m2[-1, 0] for r in errs])[:, None]
        ratios["target"] = consistency_ratio(te, np.sqrt(np.diagonal(tc, axis1=-2, axis2=-1))).tolist()
        lo, hi = nees_band(runs, 3)
        # Aircraft position NEES at 20 epochs spread over the window (as the study's table), per epoch
        # averaged over the runs, then over the epochs.
        w = np.linspace(0, pos.shape[1] - 1, 20).round().astype(int)
        pos_nees = nees(pos[:, w], np.stack([r.position_cov_n_m2 for r in errs])[:, w]).mean(axis=0)
        looks = [lk.time_s + lk.dwell_s for lk in scen.sar.looks]  # after each collection's last sample
        air = aircraft_table(errs, scen.analysis_window_s)
        tgt = targeting_table(errs, looks[0], looks[1])
        p = PAPER_AIRCRAFT[receiver]
        cases.append(
            {
                "case": f"{receiver}, {runs} runs",
                "median_s": one["median_s"],
                "min_s": one["min_s"],
                "max_s": one["max_s"],
                "single_run_s": one["median_s"],
                "batch_of_runs_s": batch_s,
                "runs_per_second_vectorized": runs / batch_s,
                "state_count": ests[0].state_count,
                "consistency_ratio_rms_error_over_sigma": ratios,
                "target_mean_nees": float(nees(te, tc).mean()),
                "target_nees_band_95": [lo, hi],
                "position_mean_nees": float(pos_nees.mean()),
                "position_mean_nees_per_epoch_min_max": [float(pos_nees.min()), float(pos_nees.max())],
                "ours": {k: np.asarray(v).tolist() for k, v in {**air, **tgt}.items()},
                "paper": {
                    "position_ft": p[0],
                    "rms_position_ft": p[1],
                    "velocity_fps": p[2],
                    "attitude_rad": p[3],
                    "improvement_pct": PAPER_TARGET_IMPROVEMENT_PCT[receiver],
                },
            }
        )
    return write("ekf", cases, "EKF on the 1,200 s U-2 window; Monte Carlo seeds from 5000.")
