"""Tuning (issue 18): the two EKF stand-ins still outside their target NEES bands, retuned.

Pre-registered: this protocol was committed before its runs. Why: after the IMU-model correction
(``probe_imu_maneuver_model``, seeds 90001-90100) three target NEES after set 2 stay outside their
95 % band (2.54-3.50): the default ``ekf`` on dgps 2.46 (conservative), ``ekf-paper`` on sgps 4.13
(over-confident) and on cpgps 2.36 (conservative). The last retune of the default's bias stand-in
(``tune_ekf_bias_noise_time``) chose its value on the velocity ratio at the shipped collection
rate only; its choice (5 s) passed its own evaluation and failed the suite's pre-existing check,
which runs the collections at a fifth of the rate (sgps vertical target ratio 1.42 > 1.4). This
protocol tunes on the figure the acceptance names, the target NEES, at both rates.

- tuning seeds: 2000-2059 (60 runs per receiver; disjoint from the evaluation seeds 90001-90100,
  from the suite's 1-24 and from every earlier tuning seed), ``scenarios/u2_racetrack.toml`` cut
  at 700 s;
- default ``ekf``: ``bias_noise_time_s`` in T_GRID, on two configurations of the same seeds: the
  scenario as shipped and with the SAR collections thinned by 5 (the suite's,
  ``tests/conftest.SUITE_SAR_THINNING``); the figure: the mean target NEES after set 2 per
  receiver and configuration; the choice: the grid value that minimises the worst
  ``|ln(NEES / 3)|`` over the six;
- ``ekf-paper``: per receiver the white-noise scale of its correlated range errors
  (``PAPER_WHITE_RANGE_ERROR_SCALE``) in SCALE_GRID[receiver], the scenario as shipped; the
  figures: the aircraft position NEES over the window (the quantity the present values were tuned
  on) and the target NEES after set 2; the choice: the value that minimises the larger of
  ``|ln(position NEES / 3)|`` and ``|ln(target NEES / 3)|``;
- evaluation: seeds 90001-90100 (100 runs per receiver), the shipped scenario, the chosen values
  and the present ones on the same runs: RMS 3-D target after set 1 and set 2, target NEES after
  set 2 with its band, aircraft RMS and position NEES, and the paired 95 % interval of the target
  RMS ratio after set 2 (chosen over present);
- decision rule, default ``ekf``: the chosen horizon becomes the default if on the evaluation runs
  no receiver's target NEES after set 2 that is inside its band at 40 s leaves it, no receiver's
  RMS target after set 2 grows by more than 5 %, and the suite's pre-existing statistical checks of
  the EKF (``tests/test_ekf.py``, seeds 1-24) pass with it; otherwise 40 s stays;
- decision rule, ``ekf-paper``, per receiver: the chosen scale replaces the present one if on the
  evaluation runs its criterion (the larger ``|ln(NEES / 3)|`` of the two) is smaller than the
  present scale's and its RMS target after set 2 grows by no more than 5 % (a baseline made worse
  would flatter the graph); otherwise the present scale stays.
  Every figure is reported either way, and every NEES that stays outside its band is a miss.

``python -m benchmarks.tune_ekf_target_nees`` writes ``benchmarks/results/tune-ekf-target-nees.json``.
"""

from __future__ import annotations

import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 700.0
T_GRID = (5.0, 10.0, 15.0, 20.0, 40.0)
T_CURRENT = 40.0
SCALE_GRID = {"sgps": (100.0, 200.0, 400.0), "dgps": (5.0, 10.0, 20.0), "cpgps": (3.0, 5.0, 10.0)}
THINNING = 5  # tests/conftest.SUITE_SAR_THINNING
TUNING_SEEDS = tuple(range(2000, 2060))
EVAL_SEEDS = tuple(range(90001, 90101))
RECEIVERS = ("sgps", "dgps", "cpgps")
BLOCK = 5


def _block(args):
    """Figures of one block of seeds: ``jobs`` is a list of (config, estimator, value)."""
    receiver, seeds, jobs = args
    from analysis.metrics import run_errors
    from benchmarks.probe_imu_maneuver_model import collection_ends_s, figures_of
    from fgsar.estimators import ekf
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    shipped = load_scenario(SCENARIO).truncated(DURATION_S)
    scenarios = {"shipped": shipped, "thinned": shipped.sar_thinned(THINNING)}
    sims = {c: [simulate(scenarios[c], receiver, s)[:2] for s in seeds] for c in {c for c, _, _ in jobs}}
    out = []
    for config, name, value in jobs:
        ends = collection_ends_s(sims[config][0][0])
        # "ekf" here is the EKF without IMU-bias states (the default until 2026-12-17), whose
        # bias stand-in this tunes.
        opts = (ekf.white_bias_options(bias_noise_time_s=value) if name == "ekf"
                else ekf.paper_options(receiver, white_range_error_scale=value))
        for s, (_m, tr), e in zip(seeds, sims[config], ekf.run([m for m, _ in sims[config]], opts)):
            out.append({"receiver": receiver, "seed": s, "config": config, "estimator": name, "value": value}
                       | figures_of(run_errors(e, tr), ends))
    return out


def _runs(seeds, jobs_of, receivers=RECEIVERS):
    """``_block`` over ``seeds`` in blocks of ``BLOCK`` per receiver, ``jobs_of(receiver)`` each, on 2
    spawned workers: the rows of every run."""
    tasks = [(rx, seeds[i:i + BLOCK], jobs_of(rx)) for rx in receivers for i in range(0, len(seeds), BLOCK)]
    with get_context("spawn").Pool(2) as pool:
        return [row for part in pool.map(_block, tasks) for row in part]


def _sel(rows, **kw):
    return sorted((r for r in rows if all(r[k] == v for k, v in kw.items())), key=lambda r: r["seed"])


def _crit(nees):
    return float(max(abs(np.log(x / 3.0)) for x in nees))


def _summary(rows):
    from fgsar.units import FT_M

    def rms(key):
        return round(float(np.sqrt(np.mean([r[key] for r in rows])) / FT_M), 3)

    return {"set1_rms_3d_ft": rms("set1_sq_m2"), "set2_rms_3d_ft": rms("set2_sq_m2"),
            "set2_nees": round(float(np.mean([r["set2_nees"] for r in rows])), 3),
            "aircraft_rms_3d_ft": rms("aircraft_sq_m2"),
            "position_nees": round(float(np.mean([r["position_nees"] for r in rows])), 3)}


def run():
    from analysis.metrics import nees_band, paired_rms_ratio
    from fgsar.estimators.ekf import PAPER_WHITE_RANGE_ERROR_SCALE

    t0 = time.perf_counter()
    tune = _runs(TUNING_SEEDS, lambda rx: [(c, "ekf", T) for c in ("shipped", "thinned") for T in T_GRID]
                 + [("shipped", "ekf-paper", k) for k in SCALE_GRID[rx]])
    cases = []
    worst = {}
    for T in T_GRID:
        fig = {f"{rx}/{c}": _summary(_sel(tune, receiver=rx, config=c, estimator="ekf", value=T))
               for rx in RECEIVERS for c in ("shipped", "thinned")}
        worst[T] = _crit(f["set2_nees"] for f in fig.values())
        cases.append({"case": f"tuning ekf T={T:g} s", "median_s": float("nan"), "min_s": float("nan"),
                      "max_s": float("nan"), "runs_per_receiver": len(TUNING_SEEDS), "figures": fig,
                      "worst_abs_log_nees_over_3": round(worst[T], 3)})
    chosen_T = min(T_GRID, key=lambda T: worst[T])
    chosen_k = {}
    for rx in RECEIVERS:
        crit = {}
        for k in SCALE_GRID[rx]:
            f = _summary(_sel(tune, receiver=rx, estimator="ekf-paper", value=k))
            crit[k] = _crit((f["position_nees"], f["set2_nees"]))
            cases.append({"case": f"tuning ekf-paper {rx} scale={k:g}", "median_s": float("nan"), "min_s": float("nan"),
                          "max_s": float("nan"), "runs": len(TUNING_SEEDS), "figures": f, "criterion": round(crit[k], 3)})
        chosen_k[rx] = min(SCALE_GRID[rx], key=lambda k: crit[k])

    present_k = PAPER_WHITE_RANGE_ERROR_SCALE
    ev = _runs(EVAL_SEEDS, lambda rx: [("shipped", "ekf", T) for T in sorted({chosen_T, T_CURRENT})]
               + [("shipped", "ekf-paper", k) for k in sorted({chosen_k[rx], present_k[rx]})])
    band = tuple(float(b) for b in nees_band(len(EVAL_SEEDS), 3))
    misses, adopt_T, adopt_k = [], True, {}
    for rx in RECEIVERS:
        # default ekf
        mine = {T: _sel(ev, receiver=rx, estimator="ekf", value=T) for T in sorted({chosen_T, T_CURRENT})}
        fig = {T: _summary(r) for T, r in mine.items()}
        inside = {T: band[0] <= f["set2_nees"] <= band[1] for T, f in fig.items()}
        if inside[T_CURRENT] and not inside[chosen_T]:
            adopt_T = False
            misses.append(f"ekf {rx}: target NEES after set 2 leaves its band at {chosen_T:g} s")
        if fig[chosen_T]["set2_rms_3d_ft"] > 1.05 * fig[T_CURRENT]["set2_rms_3d_ft"]:
            adopt_T = False
            misses.append(f"ekf {rx}: RMS target after set 2 grows by more than 5 % at {chosen_T:g} s")
        for T, ok in inside.items():
            if not ok:
                misses.append(f"ekf {rx}: target NEES after set 2 {fig[T]['set2_nees']} outside {band} at {T:g} s")
        ratio = paired_rms_ratio([r["set2_sq_m2"] for r in mine[chosen_T]], [r["set2_sq_m2"] for r in mine[T_CURRENT]])
        cases.append({"case": f"evaluation ekf {rx}", "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                      "runs": len(EVAL_SEEDS), "nees_band": [round(b, 3) for b in band],
                      "figures": {f"T={T:g} s": f for T, f in fig.items()},
                      "target_set2_rms_ratio_chosen_over_current": [round(x, 4) for x in ratio]})
        # ekf-paper
        ks = sorted({chosen_k[rx], present_k[rx]})
        mine = {k: _sel(ev, receiver=rx, estimator="ekf-paper", value=k) for k in ks}
        fig = {k: _summary(r) for k, r in mine.items()}
        crit = {k: _crit((f["position_nees"], f["set2_nees"])) for k, f in fig.items()}
        adopt_k[rx] = bool(chosen_k[rx] != present_k[rx] and crit[chosen_k[rx]] < crit[present_k[rx]]
                           and fig[chosen_k[rx]]["set2_rms_3d_ft"] <= 1.05 * fig[present_k[rx]]["set2_rms_3d_ft"])
        for k, f in fig.items():
            if not band[0] <= f["set2_nees"] <= band[1]:
                misses.append(f"ekf-paper {rx}: target NEES after set 2 {f['set2_nees']} outside {band} at scale {k:g}")
        ratio = paired_rms_ratio([r["set2_sq_m2"] for r in mine[chosen_k[rx]]], [r["set2_sq_m2"] for r in mine[present_k[rx]]])
        cases.append({"case": f"evaluation ekf-paper {rx}", "median_s": float("nan"), "min_s": float("nan"),
                      "max_s": float("nan"), "runs": len(EVAL_SEEDS), "nees_band": [round(b, 3) for b in band],
                      "figures": {f"scale={k:g}": f for k, f in fig.items()},
                      "criterion": {f"scale={k:g}": round(c, 3) for k, c in crit.items()},
                      "target_set2_rms_ratio_chosen_over_present": [round(x, 4) for x in ratio]})
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "ekf_chosen_T_s": chosen_T,
                  "ekf_adopt_before_suite_check": bool(adopt_T and chosen_T != T_CURRENT),
                  "ekf_paper_chosen_scale": chosen_k, "ekf_paper_adopt": adopt_k, "misses": misses})
    return write("tune-ekf-target-nees", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
