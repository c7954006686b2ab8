"""Tuning (issue 18): the default EKF's white-noise stand-in for the IMU biases, retuned.

Pre-registered: this protocol was committed before its runs. Why: after the IMU-model correction
(``probe_imu_maneuver_model``) the default ``ekf`` is the one estimator whose dgps target NEES is
still below its band (2.46), and its velocity is conservative (e^2 / sigma^2 about 0.5 per axis
on tuning seeds 1-30): it carries the biases as white noise of PSD ``sigma_bias^2 x
bias_noise_time_s``, a horizon of 40 s chosen before the filter knew the scale-factor and
misalignment errors. The manoeuvre noise horizon (``maneuver_noise_time_s``, 40 s, as the graph)
is not tuned here.

- tuning: seeds 1000-1029 (30 runs per receiver, disjoint from every evaluation seed), the
  default U-2 scenario cut at 700 s, all three receivers, the default ``ekf`` with
  ``bias_noise_time_s`` in GRID; the figure: the velocity ratio, mean e^2 / sigma^2 per NED axis
  over runs and the estimates after 100 s; the choice: the grid value that minimises the worst
  ``|ln ratio|`` over the nine receiver-axes;
- evaluation: seeds 90001-90100 (100 runs per receiver), the chosen value and 40 s on the same
  runs: RMS 3-D target after set 1 and set 2, target NEES after set 2 with its band, aircraft RMS
  and position NEES, velocity ratios, and the paired 95 % interval of the target RMS ratio after
  set 2 (chosen over 40 s);
- decision rule: the chosen value becomes the default if on the evaluation runs no receiver's
  target NEES after set 2 that lies inside its band at 40 s leaves it, and no receiver's RMS
  target after set 2 grows by more than 5 %; otherwise 40 s stays. Either way it is reported.

``python -m benchmarks.tune_ekf_bias_noise_time`` writes
``benchmarks/results/tune-ekf-bias-noise-time.json``.
"""

from __future__ import annotations

import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 700.0
GRID = (5.0, 10.0, 20.0, 40.0)
CURRENT = 40.0
TUNING_SEEDS = tuple(range(1000, 1030))
EVAL_SEEDS = tuple(range(90001, 90101))
RECEIVERS = ("sgps", "dgps", "cpgps")
BLOCK = 5
AFTER_S = 100.0


def _block(args):
    receiver, seeds, horizons = args
    from analysis.metrics import run_errors
    from benchmarks.probe_imu_maneuver_model import collection_ends_s, figures_of
    from fgsar.estimators import ekf
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    sc = load_scenario(SCENARIO).truncated(DURATION_S)
    sims = [simulate(sc, receiver, s)[:2] for s in seeds]
    ends = collection_ends_s(sims[0][0])
    out = []
    for T in horizons:
        for s, (_m, tr), e in zip(seeds, sims, ekf.run([m for m, _ in sims], ekf.white_bias_options(bias_noise_time_s=T))):
            r = run_errors(e, tr)
            sel = r.time_s > AFTER_S
            row = {"receiver": receiver, "seed": s, "T": T,
                   "vel_ratio": (r.velocity_n_mps[sel] ** 2 / r.velocity_sigma_mps[sel] ** 2).mean(0).tolist()}
            row.update(figures_of(r, ends))
            out.append(row)
    return out


def _runs(seeds, horizons):
    tasks = [(rx, seeds[i:i + BLOCK], horizons) for rx in RECEIVERS for i in range(0, len(seeds), BLOCK)]
    with get_context("spawn").Pool(2) as pool:
        return [row for part in pool.map(_block, tasks) for row in part]


def run():
    from analysis.metrics import nees_band, paired_rms_ratio
    from fgsar.units import FT_M

    t0 = time.perf_counter()
    rows = _runs(TUNING_SEEDS, GRID)
    cases, worst = [], {}
    for T in GRID:
        ratios = {rx: np.mean([r["vel_ratio"] for r in rows if r["T"] == T and r["receiver"] == rx], 0) for rx in RECEIVERS}
        worst[T] = float(max(np.max(np.abs(np.log(v))) for v in ratios.values()))
        cases.append({"case": f"tuning T={T:g} s", "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                      "runs_per_receiver": len(TUNING_SEEDS), "velocity_ratio_ned": {rx: np.round(v, 3).tolist() for rx, v in ratios.items()},
                      "worst_abs_log_ratio": round(worst[T], 3),
                      "target_set2_nees": {rx: round(float(np.mean([r["set2_nees"] for r in rows if r["T"] == T and r["receiver"] == rx])), 3)
                                           for rx in RECEIVERS}})
    chosen = min(GRID, key=lambda T: worst[T])
    ev = _runs(EVAL_SEEDS, tuple(sorted({chosen, CURRENT})))
    band = tuple(float(b) for b in nees_band(len(EVAL_SEEDS), 3))
    misses, keep = [], True
    for rx in RECEIVERS:
        fig = {}
        for T in sorted({chosen, CURRENT}):
            mine = sorted((r for r in ev if r["T"] == T and r["receiver"] == rx), key=lambda r: r["seed"])
            fig[T] = {"set1_rms_3d_ft": round(float(np.sqrt(np.mean([r["set1_sq_m2"] for r in mine])) / FT_M), 3),
                      "set2_rms_3d_ft": round(float(np.sqrt(np.mean([r["set2_sq_m2"] for r in mine])) / FT_M), 3),
                      "set2_nees": round(float(np.mean([r["set2_nees"] for r in mine])), 3),
                      "aircraft_rms_3d_ft": round(float(np.sqrt(np.mean([r["aircraft_sq_m2"] for r in mine])) / FT_M), 3),
                      "position_nees": round(float(np.mean([r["position_nees"] for r in mine])), 3),
                      "velocity_ratio_ned": np.round(np.mean([r["vel_ratio"] for r in mine], 0), 3).tolist(),
                      "_sq": [r["set2_sq_m2"] for r in mine]}
        ratio = paired_rms_ratio(fig[chosen]["_sq"], fig[CURRENT]["_sq"])
        for f in fig.values():
            f.pop("_sq")
        inside = {T: band[0] <= f["set2_nees"] <= band[1] for T, f in fig.items()}
        if inside[CURRENT] and not inside[chosen]:
            keep = False
            misses.append(f"{rx}: target NEES after set 2 leaves its band at {chosen:g} s")
        if fig[chosen]["set2_rms_3d_ft"] > 1.05 * fig[CURRENT]["set2_rms_3d_ft"]:
            keep = False
            misses.append(f"{rx}: RMS target after set 2 grows by more than 5 % at {chosen:g} s")
        for T, ok in inside.items():
            if not ok:
                misses.append(f"{rx}: target NEES after set 2 {fig[T]['set2_nees']} outside {band} at {T:g} s")
        cases.append({"case": f"evaluation {rx}", "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                      "runs": len(EVAL_SEEDS), "nees_band": [round(b, 3) for b in band],
                      "figures": {f"T={T:g} s": f for T, f in fig.items()},
                      "target_set2_rms_ratio_chosen_over_current": [round(x, 4) for x in ratio]})
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds, "chosen_s": chosen,
                  "adopt": bool(keep and chosen != CURRENT), "misses": misses})
    return write("tune-ekf-bias-noise-time", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
