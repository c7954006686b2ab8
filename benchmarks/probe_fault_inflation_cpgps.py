"""Probe (trust; beside issue 20's ledger): the cpgps EKF's widening added, and no widening where
even the largest cannot explain the update ("added-coast").

Pre-registered: this protocol was committed before its runs, and before the form it measures was
committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why:
``probe_fault_inflation_differential.py`` (2026-12-25) made "added" dgps's default and missed on
cpgps, where "scaled" leaves the EKF far over-confident after a sub-floor IMU burst (NEES excess
5.6-12.6 over clean; the position sigma collapses through the kept correlations with the float
ambiguities) but "added" diverged on one pitch burst (seed 7637). Examined after that outcome:
a bifurcation (that mission alone 3.58 m, in its batch 124.8 m, "scaled" 0.845 m), seven of its
21 widenings at the bisection's cap (factor 1e6): the innovations not explained by widening the
navigation and clock states at all, yet applied with sigmas times 1,000 on attitude too, and the
velocity error grew to 13.5 m/s. The change ("added-coast"): "added", but a run whose update
still fails its NIS at the cap is not widened and its GNSS update is skipped for that epoch
(every row left out, counted as rejections): a prediction fault does not explain it, so neither
the widening nor the rows are trusted. Development look (7637 pitch alone: 0.73 m; tuning seeds
1001-1010, the five bursts below, pooled RMS / NEES excess, scaled / added / added-coast: ekf
1.017 / 0.942 / 0.891 m, 14.3 / 1.55 / 1.05; ekf-white-bias 1.040 / 0.919 / 0.920 m, 14.6 / 1.16 /
1.13; "scaled" never reached the cap there).

- code: the working tree; ``EkfOptions.prediction_inflation`` "scaled" (cpgps's form today)
  against "added-coast", by the option, in one process; flavours ``ekf``, ``ekf-white-bias``,
  ``ekf-paper``, each judged on its own; each case's missions run as one batch;
- receiver: cpgps; seeds 7646-7655 (not used before), none of the tuning seeds;
- A, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, every flavour:
  widenings, estimates equal to the bit where none fired;
- B, the five sub-floor bursts of the last probe (gyro x / y / z ten increments +0.008 rad,
  accelerometer-x twenty +0.25 m/s, accelerometer-x ten +0.2 m/s) from epoch 300 of the
  gross-error mission (U-2 600 s, SAR thinned by 5): per cell pooled position RMS, target RMS,
  NEES excess over the clean missions' mean position NEES from 310 s, and each run's RMS; B'
  the same faulty missions run one at a time under "added-coast" (a bifurcation check: each
  run's RMS alone and in the batch);
- E, the README's 100 cpgps missions (U-2 700 s, seeds 90001-90100): widenings and equality
  to the bit (reported; a difference means a targeting rerun);
- decision rule, per flavour: "added-coast" becomes that flavour's cpgps form if all hold: A as
  the last probe's (equal to the bit where none fired, else each run's RMS at most 1.05 times
  plus 0.05 m); B pooled RMS at most 1.05 times "scaled"'s, pooled target RMS at most 1.10
  times, NEES excess (``ekf``) at most the larger of half "scaled"'s and 1.5, (the others) at
  most 1.1 times; and no faulty run's RMS, batched or alone (B'), above 1.25 times its
  "scaled" RMS plus 0.1 m. Otherwise "scaled" stays for it. Reported either way.

Outcome (2026-12-25, 8.6 min on 2 cores, commit 3c5931c; ``benchmarks/results/probe-fault-inflation-cpgps.json``):
**every rule held for every flavour; "added-coast" is cpgps's form** (``PREDICTION_INFLATION_BY_RECEIVER``).
A: no widening on any of the 60 clean runs, estimates equal to the bit. B, pooled over the 50 faulty
runs, scaled / added-coast: ekf RMS 0.959 / 0.893 m, target 4.97 / 4.73 m, NEES excess 11.1 / 1.04
(widenings 98 / 133); ekf-white-bias 1.077 / 0.912 m, 5.49 / 5.33 m, 21.7 / 1.14; ekf-paper 2.981 /
2.852 m, 6.78 / 6.58 m, 3.87 / 2.64. No faulty run, batched or alone, past 1.25 times its "scaled"
RMS plus 0.1 m (largest ratios 1.29, 1.41, 1.15, on runs under 1 m). E: no widening on the README's
100 cpgps missions, answers equal to the bit (no targeting rerun). The seeds of the last probe (7637's
pitch burst) were the development look's, so this is its first evaluation.

``python -m benchmarks.probe_fault_inflation_cpgps`` writes ``benchmarks/results/probe-fault-inflation-cpgps.json``.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_ekf_fault_inflation import (
    _Counter,
    _equal,
    _figures,
    _runs,
    _sims,
    clean_missions,
    clean_pair,
)
from benchmarks.probe_fault_inflation_differential import _faults, _pooled

BASE_COMMIT = "9392bfa"
SEEDS = tuple(range(7646, 7656))
E_SEEDS = tuple(range(90001, 90101))
FLAVOURS = ("ekf", "ekf-white-bias", "ekf-paper")
OPTIONS = ("scaled", "added-coast")
ROOT = Path(__file__).resolve().parents[1]


def run(quick=False):
    from fgsar.estimators import default_options, ekf
    from fgsar.scenario import load_scenario

    t_start = time.perf_counter()
    counter = _Counter()
    seeds = SEEDS[:2] if quick else SEEDS
    cases, ok = [], {fl: True for fl in FLAVOURS}
    for name, _rx, missions, truths in clean_missions(("cpgps",), seeds):
        for fl in FLAVOURS:
            ns, na, equal, fine = clean_pair(missions, truths, fl, counter, OPTIONS)
            ok[fl] &= fine
            cases.append({"case": f"A {name} cpgps {fl}", "widenings": {"scaled": ns, "added-coast": na},
                          "equal_to_the_bit": equal, "pass": fine})
            print(cases[-1]["case"], ns, na, equal, flush=True)
    gross = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    missions, truths = _sims(gross, "cpgps", seeds)
    faulty = _faults(missions)
    for fl in FLAVOURS:
        clean = [_figures(e, t) for e, t in zip(_runs(missions, fl, "scaled", counter)[0], truths)]
        clean_nees = float(np.mean([x["nees_window"] for x in clean]))
        cell, rows, single_ok = {"case": f"B cpgps {fl}", "clean_nees_window": clean_nees}, {o: [] for o in OPTIONS}, True
        for o in OPTIONS:
            cell[o] = {"per_fault": {}, "widenings": 0}
        for label, ms in faulty.items():
            per = {}
            for o in OPTIONS:
                est, n = _runs(ms, fl, o, counter)
                per[o] = [_figures(e, t) for e, t in zip(est, truths)]
                rows[o] += per[o]
                cell[o]["widenings"] += n
                cell[o]["per_fault"][label] = {"per_run_rms_m": [round(x["pos_sq_m2"] ** 0.5, 3) for x in per[o]]}
            opt = replace(default_options(fl, "cpgps"), prediction_inflation="added-coast")
            alone = [_figures(ekf.run(m, opt), t)["pos_sq_m2"] ** 0.5 for m, t in zip(ms, truths)]
            cell["added-coast"]["per_fault"][label]["alone_rms_m"] = [round(a, 3) for a in alone]
            for s, a, b in zip(per["scaled"], per["added-coast"], alone):
                bound = 1.25 * s["pos_sq_m2"] ** 0.5 + 0.1
                single_ok &= a["pos_sq_m2"] ** 0.5 <= bound and b <= bound
        for o in OPTIONS:
            cell[o].update(rms_m=_pooled(rows[o], "pos_sq_m2"), target_rms_m=_pooled(rows[o], "target_sq_m2"),
                           nees_excess=float(np.mean([x["nees_window"] for x in rows[o]]) / clean_nees))
        s, a = cell["scaled"], cell["added-coast"]
        nees_ok = (a["nees_excess"] <= max(0.5 * s["nees_excess"], 1.5) if fl == "ekf"
                   else a["nees_excess"] <= 1.1 * s["nees_excess"])
        cell["no_run_past_its_bound"] = bool(single_ok)
        cell["pass"] = bool(a["rms_m"] <= 1.05 * s["rms_m"] and a["target_rms_m"] <= 1.10 * s["target_rms_m"]
                            and nees_ok and single_ok)
        ok[fl] &= cell["pass"]
        cases.append(cell)
        print(cell["case"], {o: (round(cell[o]["rms_m"], 3), round(cell[o]["target_rms_m"], 3),
                                 round(cell[o]["nees_excess"], 2)) for o in OPTIONS}, single_ok, cell["pass"], flush=True)
    u2 = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(700.0)
    missions, _ = _sims(u2, "cpgps", E_SEEDS[:2] if quick else E_SEEDS)
    for fl in FLAVOURS:
        (s, ns), (a, na) = (_runs(missions, fl, o, counter) for o in OPTIONS)
        cases.append({"case": f"E README missions cpgps {fl}", "widenings": {"scaled": ns, "added-coast": na},
                      "equal_to_the_bit": bool(_equal(s, a))})
        print(cases[-1], flush=True)
    cases.append({"case": "decision", "added_coast_becomes_cpgps_form": ok, "minutes": (time.perf_counter() - t_start) / 60.0})
    return cases


if __name__ == "__main__":
    write("probe-fault-inflation-cpgps", run(), notes=__doc__.split("\n\n")[0])
