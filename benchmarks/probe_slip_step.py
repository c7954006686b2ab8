"""Probe (trust; beside issue 20's ledger): a majority slip verdict, a step or a recurring prediction error.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed (BASE_COMMIT is the protocol's parent). Why: the full-order EKF takes a slip verdict
on half or more of the channels for the prediction's error and restarts none
(``EkfOptions.slip_majority_restarts_none``, kept by ``probe_slip_majority_ekf.py``: IMU bursts
pooled 20.9 -> 0.90 m). Found after that probe: true slips on half or more of the channels at one
epoch with no gap in the record are then never restarted (tuning seeds 1001-1003, 600 s: 0.38-2.62
m RMS against 0.34-1.83 m with the per-channel verdict). The two differ in time: a slip is a step,
so the test at the next epoch (the phase change from the slipped epoch on) is clean, while a
prediction error recurs at every epoch until the state is corrected. The change
(``EkfOptions.slip_majority_deferred``): at a majority verdict that did not recur from the
previous epoch, the run's carrier rows are left out of that epoch's update (its code rows kept)
and no ambiguity restarts; at the next epoch, a clean verdict confirms a step and the channels
flagged before restart; a majority again is the prediction's error (the carrier rows are used,
nothing restarts, as now).

- code: the working tree; the EKF (``ekf``), three arms on the same missions: "per-channel"
  (``slip_majority_restarts_none=False``), "none" (True, ``slip_majority_deferred=False``: today's
  default) and "deferred" (True, True); ``ekf-white-bias`` reported, not judged (the option's
  default applies to both full-order flavours);
- receivers: cpgps only; seeds 7561-7580 (not used before), none of the tuning seeds;
- A, clean missions: the U-2 scenario cut at 1,200 s, seeds 7561-7570: RMS 3-D position, mean
  position NEES, channels restarted;
- B, IMU bursts under the floors (as the earlier probes): the gross-error mission (U-2 600 s, SAR
  thinned by 5), seeds 7561-7570, ten gyro increments +0.008 rad on x, y or z, twenty
  accelerometer-x increments +0.25 m/s, from epoch 300;
- C, simultaneous true slips: the outage tests' 600 s mission (no SAR), seeds 7561-7570, from epoch
  300 the rover carrier phase of two, three or all four channels offset by (1, -2), (1, -2, 3),
  (1, -2, 3, 5) cycles;
- D, independent true slips: the RTK scenario cut at 300 s, 0.003 slips per second per satellite,
  seeds 7571-7575: true slips found, RMS;
- E, the README's missions: the U-2 scenario cut at 700 s as shipped (the targeting study's), cpgps,
  seeds 90001-90100: the EKF's answers "deferred" against "none", the number of missions that
  differ and the largest position difference (reported; a difference means the README's EKF and
  batch figures need the targeting rerun);
- decision rule (on ``ekf``): "deferred" becomes the default if all hold: A, pooled RMS at most
  1.02 times "none"'s plus 0.01 m and mean NEES at most 1.05 times; B, pooled RMS over the 40 runs
  at most 1.10 times "none"'s (it gives up one epoch of carrier) and no run above 1.25 times
  "none"'s plus 0.1 m; C, pooled RMS over the 30 runs at most 1.05 times "per-channel"'s plus
  0.02 m, and at most "none"'s; D, every true slip found that "per-channel" finds, each run's RMS
  at most 1.05 times "per-channel"'s plus 0.02 m. Otherwise it stays off. Reported either way.

Outcome (2026-12-25, 21.2 min, calibration 33.3 / 16.3 / 6.7 ms; commit 9ed3403;
``benchmarks/results/probe-slip-step.json``): **every rule held; "deferred" is the default**
(``slip_majority_deferred=True``). Pooled RMS 3-D position, ekf, per-channel / none / deferred:
A (10 clean 1,200 s missions) 0.943 / 0.943 / 0.943 m, equal to the bit (no majority verdict on
them), NEES 4.07 all; B (40 IMU bursts) 22.5 / 1.287 / 1.273 m, NEES 1,043 / 41.2 / 37.1, the
worst run 1.105 times "none"'s (gyro y, seed 7566; within 1.25 x + 0.1 m); **C (30 simultaneous
slips on 2-4 channels) 1.121 / 1.531 / 1.119 m**, NEES 3.8 / 159 / 3.7, every run within 0.08 m
of the per-channel verdict; D (five RTK missions, independent slips) 0.176 m in every arm, every
true slip found. ekf-white-bias alike (B 6.36 / 1.280 / 1.278, C 1.117 / 1.525 / 1.114 m). E: on
the README's 100 cpgps missions (700 s, seeds 90001-90100) the EKF's answers with "deferred" equal
"none"'s to the bit, so the targeting rerun on 6ad2a34 stands for this code.

``python -m benchmarks.probe_slip_step`` writes ``benchmarks/results/probe-slip-step.json``.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_slip_majority import FAULTS, _fault, _figures, rtk_slip_mission

BASE_COMMIT = "113cc78"
SEEDS = tuple(range(7561, 7576))
A_SEEDS, D_SEEDS = SEEDS[:10], SEEDS[10:]
E_SEEDS = tuple(range(90001, 90101))
ARMS = {"per-channel": dict(slip_majority_restarts_none=False),
        "none": dict(slip_majority_restarts_none=True, slip_majority_deferred=False),
        "deferred": dict(slip_majority_restarts_none=True, slip_majority_deferred=True)}
SLIPS = (((0, 1), (1, -2)), ((0, 1, 2), (1, -2, 3)), ((0, 1, 2, 3), (1, -2, 3, 5)))
ROOT = Path(__file__).resolve().parents[1]


def _options(name, arm):
    from fgsar.estimators import default_options

    return dataclasses.replace(default_options(name, "cpgps"), **ARMS[arm])


def _slipped(mission, chans, cycles, epoch=300):
    m = copy.deepcopy(mission)
    for j, c in zip(chans, cycles):
        m.gnss.rover.carrier_phase_m[epoch:, j] += c * m.spec.wavelength_m
    return m


def _arms(m, truth, name="ekf"):
    from fgsar.estimators.ekf.filter import _Filter

    out = {}
    for arm in ARMS:
        filt = _Filter([m], _options(name, arm))
        out[arm] = _figures(filt.run()[0], truth) | {"slips": [[int(k), int(j)] for k, j, _ in filt.slips]}
    return out


def _pooled(rows, arm, name="ekf"):
    return float(np.sqrt(np.mean([r[name][arm]["rms_m"] ** 2 for r in rows])))


def run(quick=False):
    from fgsar.estimators import ekf
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate
    from tests.test_faults import _outage_scenario

    t_start = time.perf_counter()
    cases = []
    seeds = A_SEEDS[:1] if quick else A_SEEDS
    groups = {"A": [], "B": [], "C": [], "D": []}

    def add(group, label, m, truth):
        row = {"case": f"{group} {label}", "ekf": _arms(m, truth), "ekf-white-bias": _arms(m, truth, "ekf-white-bias")}
        groups[group].append(row)
        cases.append(row)
        print(row["case"], {a: round(row["ekf"][a]["rms_m"], 2) for a in ARMS}, flush=True)

    u2 = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml")
    for seed in seeds:
        m, truth, _ = simulate(u2.truncated(1200.0), "cpgps", seed)
        add("A", f"clean seed {seed}", m, truth)
    gross = u2.sar_thinned(5).truncated(600.0)
    for seed in seeds:
        clean, truth, _ = simulate(gross, "cpgps", seed)
        for fault in FAULTS:
            add("B", f"{fault[0]} axis {fault[1]} seed {seed}", _fault(clean, *fault), truth)
    for seed in seeds:
        clean, truth, _ = simulate(_outage_scenario(), "cpgps", seed)
        for chans, cycles in SLIPS:
            add("C", f"{len(chans)} channels slipped seed {seed}", _slipped(clean, chans, cycles), truth)
    for seed in D_SEEDS[:1] if quick else D_SEEDS:
        m, truth, true = rtk_slip_mission(seed)
        add("D", f"cycle slips seed {seed}", m, truth)
        groups["D"][-1]["true_slips"] = sorted(true)
    # E: the README's missions, "deferred" against "none"
    differ, largest = 0, 0.0
    for seed in E_SEEDS[:2] if quick else E_SEEDS:
        m, _, _ = simulate(u2.truncated(700.0), "cpgps", seed)
        a, b = (ekf.run(m, _options("ekf", arm)) for arm in ("deferred", "none"))
        d = float(np.max(np.abs(a.position_e_m - b.position_e_m)))
        differ += d > 0.0
        largest = max(largest, d)
    cases.append({"case": "E the README's cpgps missions (700 s, seeds 90001-90100): deferred against none",
                  "missions_that_differ": int(differ), "largest_position_difference_m": largest})
    # the rule, on ekf
    A, B, C, D = (groups[g] for g in "ABCD")
    nees = {arm: float(np.mean([r["ekf"][arm]["nees"] for r in A])) for arm in ARMS}
    rule = {
        "A": _pooled(A, "deferred") <= 1.02 * _pooled(A, "none") + 0.01 and nees["deferred"] <= 1.05 * nees["none"],
        "B": _pooled(B, "deferred") <= 1.10 * _pooled(B, "none")
        and all(r["ekf"]["deferred"]["rms_m"] <= 1.25 * r["ekf"]["none"]["rms_m"] + 0.1 for r in B),
        "C": _pooled(C, "deferred") <= 1.05 * _pooled(C, "per-channel") + 0.02 and _pooled(C, "deferred") <= _pooled(C, "none"),
        "D": all({tuple(s) for s in r["ekf"]["deferred"]["slips"]} & set(map(tuple, r["true_slips"]))
                 >= {tuple(s) for s in r["ekf"]["per-channel"]["slips"]} & set(map(tuple, r["true_slips"]))
                 and r["ekf"]["deferred"]["rms_m"] <= 1.05 * r["ekf"]["per-channel"]["rms_m"] + 0.02 for r in D)}
    cases.append({"case": "pooled RMS 3-D position (m) per group and arm, and A's mean NEES",
                  "pooled": {g: {f: {arm: _pooled(groups[g], arm, f) for arm in ARMS} for f in ("ekf", "ekf-white-bias")}
                             for g in "ABCD"}, "A_nees": nees})
    cases.append({"case": "decision", "rules": rule, "keep": all(rule.values()),
                  "minutes": (time.perf_counter() - t_start) / 60.0})
    return cases


if __name__ == "__main__":
    write("probe-slip-step", run(), notes=__doc__.split("\n\n")[0])
