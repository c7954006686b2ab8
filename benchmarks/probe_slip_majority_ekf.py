"""Probe (trust; beside issue 20's ledger): the majority slip rule in the full-order EKFs only.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed (BASE_COMMIT is the protocol's parent). Why: ``benchmarks/probe_slip_majority.py``
(seeds 7531-7540) tested one switch for every estimator: a cycle-slip test that flags half or
more of three or more channels restarts none (an IMU fault moves the INS-predicted antenna on
every line of sight, and the per-channel verdict then restarts the ambiguities whose carrier
rows would correct it). It missed its rule and the switch is off: the gain was large for the
full EKF (pooled RMS over 24 faulty runs 18.1 -> 1.49 m, every roll burst 24-43 m -> 1.1-1.8 m,
no run worse) but mixed for the paper's reduced filter (3.69 -> 3.72 m) and for iSAM2 (three
graph runs past the no-worse bound; the graph's IMU watch and screens repair these bursts
otherwise). This follow-up is informed by that result (so it uses fresh seeds): the rule as an
option of the EKF (``EkfOptions.slip_majority_restarts_none``), on for the full-order EKFs
(``ekf`` and ``ekf-white-bias``, whose IMU-bias states the first probe did not isolate: the
white-bias flavour was not run there), off for ``ekf-paper`` (``paper_options``: its answers
unchanged) and the graph (``noise.SLIP_MAJORITY_RESTARTS_NONE`` stays off).

- code: the working tree; per flavour, its default options with the option True against False;
- receivers: cpgps only (sgps and dgps have no carrier phase: no slip test, unaffected);
- seeds: 7541-7555 (not used before), none of the tuning seeds;
- A1, clean missions: the U-2 scenario cut at 1,200 s, cpgps, seeds 7541-7550: channels
  restarted (every one a false slip: the simulation has none), the number of slip tests that
  flagged a majority, RMS 3-D position and mean position NEES, on and off;
- A2, true cycle slips: the RTK scenario cut at 300 s, slips at 0.003 per second per satellite,
  seeds 7551-7555: the true slips the EKF detects and its RMS, on and off;
- B, IMU bursts under the floors (as the first probe): the gross-error probe's mission (U-2
  600 s, SAR thinned by 5), cpgps, seeds 7541-7550, from epoch 300: ten gyro increments +0.008
  rad on the x, y or z axis, twenty accelerometer-x increments +0.25 m/s, and the clean mission:
  RMS 3-D position, final target 3-D error, mean position NEES, on and off;
- ekf-paper: its default answers on the B clean missions against its options with the rule off
  (expected equal: its default is off);
- decision rule, per flavour (``ekf``, ``ekf-white-bias``): the option stays on for a flavour if
  all hold: A1 (and B0, the clean missions of B) restarted channels on at most off, pooled RMS
  on at most 1.02 times off plus 0.01 m, mean of the runs' mean NEES on at most 1.05 times off;
  A2 every true slip detected on as off and each run's RMS on at most 1.05 times off plus
  0.02 m; B1 pooled RMS over the 40 faulty runs on at most off; B2 no faulty run on above 1.25
  times off plus 0.1 m; B3 mean of the faulty runs' mean NEES on at most off. A flavour that
  misses any gets the option off. Reported either way.

Outcome (2026-12-25, 7.7 min, calibration 32.0 / 19.0 / 7.7 ms; commit 01c3b45;
``benchmarks/results/probe-slip-majority-ekf.json``): **every rule held for both flavours; the
option stays on for ``ekf`` and ``ekf-white-bias``.** Faulty runs (40 per flavour), pooled RMS 3-D
position with / without: **ekf 0.90 / 20.9 m**, ekf-white-bias 0.91 / 15.6 m; roll bursts 0.37-1.66
m against 38.1-42.4 m (ekf), pitch 0.40-1.58 against 1.39-28.8 m, heading 0.39-1.75 against
1.93-2.98 m, the accelerometer burst 0.37-1.62 against 1.49-2.19 m (clean 0.41-1.33 m); no run
worse. Mean position NEES 24.6 / 1,015 (ekf): **still over-confident after such a fault** (3 is
consistent), less so by 40 times. Clean 1,200 s missions: one of ten had a majority test (seed
7549, at the start: 0 channels restarted against 2; RMS 0.798 against 0.796 m), the rest equal
to the bit; pooled RMS 0.7646 / 0.7644 m, NEES 3.463 / 3.460. True slips: all 32 on the five RTK
missions found with the option as without, RMS equal. ekf-paper's default answers equal its
options with the rule off (unchanged).

Found after the outcome (not in the protocol, whose true slips were independent per satellite and
never on a majority at once; a development look, tuning seeds 1001-1003, the outage tests' 600 s
cpgps mission): true slips on half or more of the channels at one epoch (two, three or all four
of four, 1 to 5 cycles, from 300 s on, no gap in the record) are not restarted with the option
on: RMS 0.38 / 0.50 / 1.08 m against 0.35 / 0.34 / 0.36 m off (seed 1001, clean 0.35), 2.33 /
2.62 / 2.25 against 1.79 / 1.83 / 1.79 (1002, clean 1.79), 1.29 / 1.72 / 1.29 against 0.90 /
0.95 / 0.90 (1003, clean 0.90). Such slips without a loss of track are rarer than an IMU fault
(a lost and re-acquired satellite leaves a gap, which starts a new arc whatever the test says),
but the option trades them for the bursts; telling the two apart (a slip is a step, one epoch's
verdict; a prediction error recurs at every epoch) was the next step: ``probe_slip_step.py``
(``EkfOptions.slip_majority_deferred``, on since; this runner's "on" arm is then the deferred
rule; its figures here are reproduced at 01c3b45).

``python -m benchmarks.probe_slip_majority_ekf`` writes ``benchmarks/results/probe-slip-majority-ekf.json``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_slip_majority import FAULTS, _counting, _fault, _figures, rtk_slip_mission

BASE_COMMIT = "18681c1"
SEEDS = tuple(range(7541, 7556))
A1_SEEDS, A2_SEEDS, B_SEEDS = SEEDS[:10], SEEDS[10:], SEEDS[:10]
FLAVOURS = ("ekf", "ekf-white-bias")
ROOT = Path(__file__).resolve().parents[1]


def _options(name, on):
    from fgsar.estimators import default_options

    return dataclasses.replace(default_options(name, "cpgps"), slip_majority_restarts_none=on)


def _on_off(row, m, truth, name, count):
    """Flavour ``name`` on ``m`` with the option on and off, into ``row``."""
    from fgsar.estimators import ekf

    for on in (True, False):
        count[:] = [0, 0]
        key = "on" if on else "off"
        row[key] = _figures(ekf.run(m, _options(name, on)), truth)
        row["majority_tests_" + key], row["restarted_" + key] = count


def _clean_rule(rows):
    out = {"restarted_on": sum(r["restarted_on"] for r in rows), "restarted_off": sum(r["restarted_off"] for r in rows),
           "rms_m": {k: float(np.sqrt(np.mean([r[k]["rms_m"] ** 2 for r in rows]))) for k in ("on", "off")},
           "nees": {k: float(np.mean([r[k]["nees"] for r in rows])) for k in ("on", "off")}}
    ok = (out["restarted_on"] <= out["restarted_off"] and out["rms_m"]["on"] <= 1.02 * out["rms_m"]["off"] + 0.01
          and out["nees"]["on"] <= 1.05 * out["nees"]["off"])
    return bool(ok), out


def run(quick=False):
    from fgsar.estimators import ekf, estimate
    from fgsar.estimators.ekf.filter import _Filter
    from fgsar.models import noise
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    t_start = time.perf_counter()
    cases, verdict, summary = [], {}, {}
    count, inner = _counting(noise)
    rows = {f: {"A1": [], "A2": [], "B0": [], "B": []} for f in FLAVOURS}
    paper_equal = True
    try:
        scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(1200.0)
        for seed in A1_SEEDS[:1] if quick else A1_SEEDS:
            m, truth, _ = simulate(scen, "cpgps", seed)
            for f in FLAVOURS:
                row = {"case": f"A1 clean {f} seed {seed}"}
                _on_off(row, m, truth, f, count)
                rows[f]["A1"].append(row)
                cases.append(row)
        for seed in A2_SEEDS[:1] if quick else A2_SEEDS:
            m, truth, true = rtk_slip_mission(seed)
            for f in FLAVOURS:
                row = {"case": f"A2 cycle slips {f} seed {seed}", "true_slips": sorted(true)}
                for on in (True, False):
                    filt = _Filter([m], _options(f, on))
                    e = filt.run()[0]
                    row["on" if on else "off"] = _figures(e, truth) | {
                        "found": sorted({(int(k), int(j)) for k, j, _ in filt.slips} & true)}
                rows[f]["A2"].append(row)
                cases.append(row)
        scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
        for seed in B_SEEDS[:1] if quick else B_SEEDS:
            clean, truth, _ = simulate(scen, "cpgps", seed)
            paper = estimate(clean, "ekf-paper")[0]
            paper_off = ekf.run(clean, _options("ekf-paper", False))
            paper_equal &= bool(np.array_equal(paper.position_e_m, paper_off.position_e_m))
            for fault in (None,) + FAULTS:
                m = clean if fault is None else _fault(clean, *fault)
                label = "clean" if fault is None else f"{fault[0]} axis {fault[1]}"
                for f in FLAVOURS:
                    row = {"case": f"B {label} {f} seed {seed}"}
                    _on_off(row, m, truth, f, count)
                    rows[f]["B0" if fault is None else "B"].append(row)
                    cases.append(row)
                    print(row["case"], round(row["on"]["rms_m"], 2), round(row["off"]["rms_m"], 2), flush=True)
    finally:
        noise.slipped_channels = inner
    for f in FLAVOURS:
        a1_ok, a1 = _clean_rule(rows[f]["A1"])
        b0_ok, b0 = _clean_rule(rows[f]["B0"])
        a2_ok = all(set(map(tuple, r["on"]["found"])) >= set(map(tuple, r["off"]["found"]))
                    and r["on"]["rms_m"] <= 1.05 * r["off"]["rms_m"] + 0.02 for r in rows[f]["A2"])
        b = rows[f]["B"]
        pooled = {k: float(np.sqrt(np.mean([r[k]["rms_m"] ** 2 for r in b]))) for k in ("on", "off")}
        nees = {k: float(np.mean([r[k]["nees"] for r in b])) for k in ("on", "off")}
        worse = [r["case"] for r in b if r["on"]["rms_m"] > 1.25 * r["off"]["rms_m"] + 0.1]
        verdict[f] = {"A1": a1_ok, "B0": b0_ok, "A2": a2_ok, "B1": pooled["on"] <= pooled["off"], "B2": not worse,
                      "B3": nees["on"] <= nees["off"]}
        summary[f] = {"A1": a1, "B0": b0, "B_pooled_rms_m": pooled, "B_mean_nees": nees, "B2_worse_runs": worse}
    cases.append({"case": "summary per flavour", "summary": summary, "ekf_paper_default_equal_to_off": paper_equal})
    cases.append({"case": "decision", "rules": verdict, "keep": {f: all(v.values()) for f, v in verdict.items()},
                  "minutes": (time.perf_counter() - t_start) / 60.0})
    return cases


if __name__ == "__main__":
    write("probe-slip-majority-ekf", run(), notes=__doc__.split("\n\n")[0])
