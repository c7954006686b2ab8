"""Probe (issue 18, post hoc): is the graph's targeting gain over the default EKF the graph's, or
the IMU-bias states that the default EKF does not carry?

Why: on one dgps run of the default scenario (650 s, seed 1) the default EKF's final target was
21.6 ft off with a 16.5 ft sigma, the smoother's 6.6 ft with 11.0 ft; with the IMU scale-factor
and misalignment errors removed the gap stayed, and the EKF with ``imu_bias_states=True`` gave
8.1 ft with 11.2 ft (its aircraft sigma 0.94 m against iSAM2's 0.93 m, the default EKF's 1.02 m).
For a static target a full-order filter's final estimate holds the smoother's information; the
default EKF is not full order in the IMU (the biases are white noise of a 40 s horizon,
``EkfOptions.bias_noise_time_s``). This probe was written after that one run, so it is labelled
post hoc: it measures on the first seeds of the pre-registered graph study
(``bench_targeting_graph``, 90001-90030, default scenario at 700 s) the EKF with IMU-bias states
against the default EKF and the study's batch smoother on the same runs (paired RMS ratios of the
3-D target after set 2, the aircraft over the window, the target NEES after set 2).

``python -m benchmarks.probe_ekf_bias_states STUDY_DIR [RUNS [RECEIVERS]]`` (RECEIVERS comma-separated;
a subset writes its own results file).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SEED0 = 90001


def run(study_dir, runs=30, receivers=("sgps", "dgps", "cpgps")):
    from analysis.metrics import nees, paired_rms_ratio, run_errors
    from benchmarks.bench_targeting_graph import DURATION_S, SCENARIO
    from fgsar.estimators import ekf
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate
    from fgsar.study.montecarlo import read_run, run_path
    from fgsar.units import FT_M

    sc = load_scenario(SCENARIO).truncated(DURATION_S)
    window = sc.analysis_window_s
    cases = []
    for rcv in receivers:
        sq = {"ekf": [], "ekf-imu-bias": [], "batch": []}
        air = {k: [] for k in sq}
        tn = {k: [] for k in sq}
        secs = []
        for seed in range(SEED0, SEED0 + runs):
            res, meta = read_run(run_path(study_dir, rcv, seed))
            t_end = meta["look_times_s"][1]
            m, tr = simulate(sc, rcv, seed)[:2]
            t0 = time.perf_counter()
            e = ekf.run(m, ekf.EkfOptions(imu_bias_states=True))
            secs.append(time.perf_counter() - t0)
            r = run_errors(e, tr)
            new = {"time_s": r.time_s, "target_n_m": r.target_n_m, "target_cov_n_m2": r.target_cov_n_m2,
                   "position_n_m": r.position_n_m}
            for name, a in (("ekf", res["ekf"]), ("ekf-imu-bias", new), ("batch", res["batch"])):
                k = int(np.searchsorted(a["time_s"], t_end))
                sq[name].append(float(np.sum(a["target_n_m"][k, 0] ** 2)))
                tn[name].append(float(nees(a["target_n_m"][k, :1], a["target_cov_n_m2"][k, :1])[0]))
                w = (a["time_s"] >= window[0]) & (a["time_s"] <= window[1])
                air[name].append(float(np.mean(np.sum(a["position_n_m"][w] ** 2, axis=-1))))
        rms = {k: round(float(np.sqrt(np.mean(v)) / FT_M), 3) for k, v in sq.items()}
        case = {"case": f"{rcv}", "median_s": float(np.median(secs)), "min_s": float(np.min(secs)),
                "max_s": float(np.max(secs)), "runs": runs, "target_set2_rms_3d_ft": rms,
                "target_set2_nees": {k: round(float(np.mean(v)), 3) for k, v in tn.items()},
                "aircraft_rms_3d_ft": {k: round(float(np.sqrt(np.mean(v)) / FT_M), 3) for k, v in air.items()}}
        for a, b in (("batch", "ekf"), ("batch", "ekf-imu-bias"), ("ekf-imu-bias", "ekf")):
            case[f"target_set2_{a}_over_{b}"] = [round(float(x), 4) for x in paired_rms_ratio(sq[a], sq[b])]
            case[f"aircraft_{a}_over_{b}"] = [round(float(x), 4) for x in paired_rms_ratio(air[a], air[b])]
        print(case, flush=True)
        cases.append(case)
    name = "probe-ekf-bias-states" + ("" if runs == 30 and len(receivers) == 3 else f"-{runs}-{'-'.join(receivers)}")
    return write(name, cases, notes=__doc__)


if __name__ == "__main__":
    run(Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 30,
        tuple(sys.argv[3].split(",")) if len(sys.argv) > 3 else ("sgps", "dgps", "cpgps"))
