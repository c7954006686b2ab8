"""Probe (trust; beside issue 20's ledger): the EKF's widening after a failed update, added rather
than scaled, for the differential receivers (dgps, cpgps), on the code with the slip majority rules.

Pre-registered: this protocol was committed before its runs (BASE_COMMIT is its parent); the
option it compares exists (``EkfOptions.prediction_inflation``, "scaled" the default). Why: the
earlier ``probe_ekf_fault_inflation.py`` (seeds 7471-7480, 2026-12-24) missed its rule for every
receiver at once, in two cells: the full EKF on cpgps (an accelerometer burst, NEES excess 34.4 ->
30.1, both far over-confident) and ekf-white-bias on sgps (target RMS 1.16 x). It ran before the
slip test's majority verdicts (``slip_majority_restarts_none``, ``slip_majority_deferred``,
6ad2a34 / a5c928e), when an IMU burst restarted every ambiguity at every epoch. Development look
on the current code (tuning seeds 1001-1005, the gross-error mission, ten accelerometer-x
increments +0.2 m/s from epoch 300; NEES excess = the mean position NEES from 310 s over the
clean missions'): cpgps ekf 19.6 -> 0.99 (RMS 1.30 -> 1.11 m), ekf-white-bias 17.9 -> 0.99,
ekf-paper 3.94 -> 3.41; dgps ekf 4.01 -> 2.05, ekf-white-bias 2.05 -> 1.36 (target 8.14 -> 8.44 m),
ekf-paper 27.3 -> 24.6 (target 6.96 -> 7.23 m); sgps mixed again (ekf RMS 7.76 -> 8.73 m, target
23.1 -> 25.8 m), so sgps is not a candidate here. Mechanism seen on tuning seed 1001 (a roll burst,
cpgps, full EKF): "scaled" keeps the correlation coefficients of position with the float
ambiguities (near 1 after 300 s) while widening position by the factor; the next carrier rows then
pin position and ambiguities together: the position sigma fell from 0.99 m to 0.06 m at the
widened epoch with the error 0.57 m (NEES 100-300 for tens of seconds); "added" kept 0.99 m.

- code: the working tree; ``prediction_inflation`` "scaled" against "added", by the option, in
  one process; EKF flavours ``ekf``, ``ekf-white-bias``, ``ekf-paper`` with their defaults
  otherwise; each case's missions run as one batch (as the study does);
- receivers: dgps and cpgps, each judged on its own; seeds 7631-7645 (not used before), none of
  the tuning seeds;
- A, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, seeds 7631-7640,
  every flavour: widenings (runs x epochs), and the two options' estimates equal to the bit where none fired;
- B, IMU bursts under the spike floors (the slip probes' four: ten gyro increments +0.008 rad on
  x, y or z, twenty accelerometer-x increments +0.25 m/s) and the earlier probe's B2 (ten
  accelerometer-x increments +0.2 m/s), from epoch 300 of the gross-error mission (U-2 600 s, SAR
  thinned by 5), seeds 7631-7640: per run RMS 3-D position, mean position NEES from 310 s, final
  target error; per cell (flavour, receiver) pooled over the 50 faulty runs: position RMS,
  target RMS, NEES excess (over the clean missions' same-window mean);
- E, the README's missions (U-2 700 s, seeds 90001-90100, dgps and cpgps, every flavour): how many
  runs any widening fired in, and whether "added" equals "scaled" to the bit on them (if not, the
  README's figures need the targeting rerun);
- decision rule, per receiver: "added" becomes that receiver's default if all hold: A, every run
  where no widening fired equal to the bit, and where one fired the run's RMS under "added" at
  most 1.05 times plus 0.05 m; B, for every flavour the pooled position RMS at most 1.05 times
  "scaled"'s and the pooled target RMS at most 1.10 times; for ``ekf`` the NEES excess at most
  the larger of half "scaled"'s and 1.5; for ``ekf-white-bias`` and ``ekf-paper`` at most 1.1
  times "scaled"'s. Otherwise "scaled" stays for it. sgps keeps "scaled" (not judged). Reported
  either way.

Outcome (2026-12-25, 10.2 min on 2 cores, commit 3ad91d5;
``benchmarks/results/probe-fault-inflation-differential.json``): **dgps held every rule, so "added"
is its default; cpgps missed, "scaled" stays for it** (``PREDICTION_INFLATION_BY_RECEIVER``, the
default ``prediction_inflation="by-receiver"``). A: no widening on any of the 120 clean runs
(1,200 s U-2 and the fighter, both receivers, every flavour), estimates equal to the bit. B, pooled
over the 50 faulty runs, scaled / added: dgps ekf RMS 1.612 / 1.474 m, target 8.23 / 6.37 m, NEES
excess 4.62 / 2.06; ekf-white-bias 1.635 / 1.643 m, 6.59 / 6.55 m, 3.35 / 2.69; ekf-paper 2.872 /
2.854 m, 6.73 / 6.48 m, 11.7 / 10.7. cpgps ekf 0.577 / **17.65 m** (one pitch burst, seed 7637:
0.845 -> 124.8 m; the other 49 runs 0.39-1.07 m, NEES excess 0.99-1.06 on the other four bursts
against 5.6-12.6), target 5.44 / 12.5 m; ekf-white-bias 0.590 / 0.637 m (1.08 x, over 1.05; NEES
excess 6.69 / 1.05); ekf-paper 2.624 / 2.505 m, excess 4.28 / 2.98. E: no widening on the README's
100 dgps and 100 cpgps missions for any flavour, answers equal to the bit (no targeting rerun
needed). The cpgps over-confidence after a sub-floor burst stays open, with "added"'s divergence
on one pitch burst as the reason not to switch it. Examined after the outcome (design notes): a
bifurcation; that mission alone gives 3.58 m under "added" (0.845 m "scaled"), seven of its 21
widenings at the bisection's 1e6 cap.

``python -m benchmarks.probe_fault_inflation_differential`` writes
``benchmarks/results/probe-fault-inflation-differential.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_ekf_fault_inflation import (
    _burst,
    _Counter,
    _equal,
    _figures,
    _runs,
    _sims,
    clean_missions,
    clean_pair,
)
from benchmarks.probe_imu_watch_gyro import _fault
from benchmarks.probe_slip_majority import FAULTS

BASE_COMMIT = "c07f5af"
SEEDS = tuple(range(7631, 7641))
E_SEEDS = tuple(range(90001, 90101))
RECEIVERS = ("dgps", "cpgps")
FLAVOURS = ("ekf", "ekf-white-bias", "ekf-paper")
OPTIONS = ("scaled", "added")
ROOT = Path(__file__).resolve().parents[1]


def _faults(missions):
    """{label: faulty missions}: the four sub-floor bursts and the earlier probe's B2."""
    out = {f"{s} axis {a}": [_fault(m, s, a) for m in missions] for s, a in FAULTS}
    out["B2 accel +0.2 m/s x10"] = [_burst(m, 0.2) for m in missions]
    return out


def _pooled(rows, key):
    return float(np.sqrt(np.mean([x[key] for x in rows])))


def run(quick=False):
    from fgsar.scenario import load_scenario

    t_start = time.perf_counter()
    counter = _Counter()
    seeds = SEEDS[:2] if quick else SEEDS
    cases, ok = [], {rx: True for rx in RECEIVERS}
    # A: clean missions
    for name, rx, missions, truths in clean_missions(RECEIVERS, seeds):
        for fl in FLAVOURS:
            ns, na, equal, fine = clean_pair(missions, truths, fl, counter)
            ok[rx] &= fine
            cases.append({"case": f"A {name} {rx} {fl}", "widenings": {"scaled": ns, "added": na},
                          "equal_to_the_bit": bool(equal), "pass": bool(fine)})
            print(cases[-1]["case"], ns, na, equal, flush=True)
    # B: bursts
    gross = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    for rx in RECEIVERS:
        missions, truths = _sims(gross, rx, seeds)
        faulty = _faults(missions)
        for fl in FLAVOURS:
            clean = [_figures(e, t) for e, t in zip(_runs(missions, fl, "scaled", counter)[0], truths)]
            clean_nees = float(np.mean([x["nees_window"] for x in clean]))
            cell = {"case": f"B {rx} {fl}", "clean_nees_window": clean_nees}
            for o in OPTIONS:
                rows, per_fault, widened = [], {}, 0
                for label, ms in faulty.items():
                    est, n = _runs(ms, fl, o, counter)
                    f = [_figures(e, t) for e, t in zip(est, truths)]
                    rows += f
                    widened += n
                    per_fault[label] = {"rms_m": _pooled(f, "pos_sq_m2"), "target_rms_m": _pooled(f, "target_sq_m2"),
                                        "nees_excess": float(np.mean([x["nees_window"] for x in f]) / clean_nees),
                                        "per_run_rms_m": [round(x["pos_sq_m2"] ** 0.5, 3) for x in f]}
                cell[o] = {"rms_m": _pooled(rows, "pos_sq_m2"), "target_rms_m": _pooled(rows, "target_sq_m2"),
                           "nees_excess": float(np.mean([x["nees_window"] for x in rows]) / clean_nees),
                           "widenings": widened, "per_fault": per_fault}
            s, a = cell["scaled"], cell["added"]
            nees_ok = (a["nees_excess"] <= max(0.5 * s["nees_excess"], 1.5) if fl == "ekf"
                       else a["nees_excess"] <= 1.1 * s["nees_excess"])
            cell["pass"] = bool(a["rms_m"] <= 1.05 * s["rms_m"] and a["target_rms_m"] <= 1.10 * s["target_rms_m"] and nees_ok)
            ok[rx] &= cell["pass"]
            cases.append(cell)
            print(cell["case"], {o: (round(cell[o]["rms_m"], 3), round(cell[o]["target_rms_m"], 3),
                                     round(cell[o]["nees_excess"], 2)) for o in OPTIONS}, cell["pass"], flush=True)
    # E: the README's missions
    u2 = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(700.0)
    for rx in RECEIVERS:
        missions, _ = _sims(u2, rx, E_SEEDS[:2] if quick else E_SEEDS)
        for fl in FLAVOURS:
            (s, ns), (a, na) = (_runs(missions, fl, o, counter) for o in OPTIONS)
            cases.append({"case": f"E README missions {rx} {fl}", "widenings": {"scaled": ns, "added": na},
                          "equal_to_the_bit": bool(_equal(s, a))})
            print(cases[-1], flush=True)
    cases.append({"case": "decision", "added_becomes_default": ok, "minutes": (time.perf_counter() - t_start) / 60.0})
    return cases


if __name__ == "__main__":
    write("probe-fault-inflation-differential", run(), notes=__doc__.split("\n\n")[0])
