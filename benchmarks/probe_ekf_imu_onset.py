"""Probe (trust): the EKF IMU watch's onset region, the located intervals widened to every onset
that fits nearly as well as the best.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why:
``benchmarks/probe_ekf_imu_replay.py`` (seeds 7685-7692) missed for both flavours on cpgps, the
full EKF's pitch bursts 0.64 -> 5.64 m: the watch's locator fits a velocity step, a tilt's
displacement grows with the time squared, so the best onset falls late and the replay freed
intervals after the fault (tuning seeds 1004 / 1006: 302-304 / 303-305 for a burst in 301). The
change (``imu_watch.IMU_WATCH_ONSET_CHI2``): every candidate onset whose weighted residual sum of
squares is within 4 of the best's is flagged too (a CHOICE: the 95 % region of one parameter),
with one interval each side as before. Development look (tuning seeds 1001-1006, pooled over six
runs, off / the replay probe's form / this one): cpgps ``ekf`` pitch bursts 1.03 / 2.24 / 1.04 m,
NEES 3.0 / 20.3 / 3.1; cpgps ``ekf-paper`` yaw 2.46 / 2.31 / 2.36 m; sgps ``ekf`` 5 m/s burst 6.46 /
4.75 / 4.75 m; sgps ``ekf-paper`` gyro bursts 83-136 / 24-47 / 24-47 m (its targets 14-27 / 56-147 /
56-148 m: the replay's harm to that filter's target is not this change's).

- code: the working tree after the change; three arms in one process: off
  (``EkfOptions.imu_watch_span_s`` None), "replay" (20 s, ``IMU_WATCH_ONSET_CHI2`` 0, the form
  judged by ``probe_ekf_imu_replay``), "onset" (20 s, ``IMU_WATCH_ONSET_CHI2`` 4); every other
  option the flavour's default;
- flavours ``ekf`` and ``ekf-paper``; receivers sgps, dgps, cpgps; seeds 7693-7700 (not used
  before), none of the tuning seeds;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, each receiver,
  seeds 7693-7696: the repairs of the "onset" arm, its answers against off (equal to the bit
  where it made none);
- A2, the targeting study's missions (U-2 700 s, seeds 90001-90100, every receiver, both
  flavours, batches of 25 as the study runs them), the "onset" arm: its repairs and largest
  statistic (a repair would move a stored targeting figure);
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the six sub-floor faults of
  ``probe_ekf_imu_watch`` from epoch 300, seeds 7693-7700: per run and arm RMS 3-D position, mean
  position NEES from 310 s, final target error, repairs, time;
- decision rule. The onset region is adopted (``IMU_WATCH_ONSET_CHI2`` = 4) if, in each of the
  three cells where the watch is on by default ((ekf, sgps), (ekf, dgps), (ekf-paper, dgps)),
  "onset" against "replay" over the cell's 48 faulty runs has pooled RMS at most 1.02 times plus
  0.01 m, pooled target at most 1.05 times plus 0.05 m, mean NEES at most 1.05 times; and no A2
  repair in those cells. If adopted, each cell's default is then the rule of the earlier probes
  for "onset" against off (A1 no repair; B pooled RMS at most 1.02 x + 0.01 m, target 1.05 x +
  0.05 m, mean NEES 1.05 x, no run above 1.25 x its off RMS + 0.1 m; and, for a cell turned on, no
  A2 repair); if not adopted, ``IMU_WATCH_ONSET_CHI2`` stays 0 and the defaults stay as they are.
  Reported either way.

Outcome (2026-12-25, 08:42-09:00 UTC, two processes on 2 cores, calibration 42.9 ms: a slow hour;
code 97ab75f; ``benchmarks/results/probe-ekf-imu-onset-*.json``): **not adopted**
(``IMU_WATCH_ONSET_CHI2`` stays 0, the defaults stay the replay probe's): in the cell (ekf-paper,
dgps) "onset" against "replay" pooled 2.165 against 2.097 m, past 1.02 times plus 0.01 m (target
6.59 / 6.60 m, NEES 8.71 / 8.31); in the other two default-on cells it held ((ekf, sgps) 7.05 / 7.07
m, target 15.07 / 15.13 m, NEES 11.6 / 11.8; (ekf, dgps) 1.650 / 1.641 m, target 5.43 / 5.29 m, NEES
8.86 / 8.79). Where it was made for, cpgps ``ekf``, it cut the replay's harm but not below off:
pooled 0.925 m against the replay's 1.122 and off's 0.882, NEES 4.96 / 10.09 / 4.16 (the replay
arm had two runs past their bound, the pitch burst of seed 7694 0.50 -> 4.61 m). A1: 48 clean
missions, no repair, equal to the bit. A2: the targeting study's 600 EKF runs, no repair
(largest statistic 16.4-19.6 against the gate's 31.8): no stored figure moves. The replay's form
against off on these fresh seeds, a second look at the replay probe's three default-on cells
(not a rule here): (ekf, sgps) pooled 21.12 -> 7.07 m, target 32.6 -> 15.1 m, NEES 143 -> 11.8;
(ekf, dgps) 1.78 -> 1.64 m, target 5.96 -> 5.29 m, NEES 9.4 -> 8.8; (ekf-paper, dgps) 3.75 -> 2.10 m,
target 11.9 -> 6.6 m, NEES 37.3 -> 8.3; no run past its bound in any of the three.

``python -m benchmarks.probe_ekf_imu_onset [RECEIVER ... | clean | targeting]`` writes
``benchmarks/results/probe-ekf-imu-onset-{RECEIVER,clean,targeting}.json``.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_ekf_fault_inflation import _figures
from benchmarks.probe_ekf_imu_watch import FLAVOURS, RECEIVERS, _repairs, faulty_missions
from benchmarks.probe_fault_inflation_differential import _pooled

BASE_COMMIT = "35db571"
SEEDS = tuple(range(7693, 7701))
CLEAN_SEEDS = SEEDS[:4]
TARGETING_SEEDS = tuple(range(90001, 90101))
ARMS = {"off": (None, 0.0), "replay": (20.0, 0.0), "onset": (20.0, 4.0)}
ON_NOW = (("ekf", "sgps"), ("ekf", "dgps"), ("ekf-paper", "dgps"))
STEM = "probe-ekf-imu-onset"
ROOT = Path(__file__).resolve().parents[1]


def _watch():
    return importlib.import_module("fgsar.estimators.ekf.imu_watch")


def _run(missions, flavour, arm):
    """The EKF on ``missions`` (one or a batch) with the arm's span and onset region."""
    from fgsar.estimators import default_options, ekf

    span, region = ARMS[arm]
    w = _watch()
    keep = w.IMU_WATCH_ONSET_CHI2
    w.IMU_WATCH_ONSET_CHI2 = region
    try:
        one = not isinstance(missions, list)
        opt = dataclasses.replace(default_options(flavour, (missions if one else missions[0]).receiver),
                                  imu_watch_span_s=span)
        t = time.perf_counter()
        est = ekf.run(missions, opt)
        return est, time.perf_counter() - t
    finally:
        w.IMU_WATCH_ONSET_CHI2 = keep


def _rule(rows, new, base):
    """The candidates probes' pooled rule of arm ``new`` against ``base`` over ``rows``."""
    f = {a: [r[a]["figures"] for r in rows] for a in (new, base)}
    s = {a: {"pooled_rms_m": _pooled(f[a], "pos_sq_m2"), "pooled_target_m": _pooled(f[a], "target_sq_m2"),
             "mean_nees": float(np.mean([x["nees_window"] for x in f[a]]))} for a in (new, base)}
    ok = bool(s[new]["pooled_rms_m"] <= 1.02 * s[base]["pooled_rms_m"] + 0.01
              and s[new]["pooled_target_m"] <= 1.05 * s[base]["pooled_target_m"] + 0.05
              and s[new]["mean_nees"] <= 1.05 * s[base]["mean_nees"])
    return s, ok


def run_receiver(rx, quick=False, seeds=SEEDS, run=None, arms=ARMS, new="onset", base="replay", ref="off",
                 flavours=FLAVOURS):
    """B for receiver ``rx``: every arm on the faulty runs, each flavour, the two comparisons
    (arm ``new`` against ``base`` and against ``ref``, each run's bound from ``ref``'s; also the
    later probes', with their ``run(mission, flavour, arm)``, arms and flavours)."""
    run = run or _run
    seeds = seeds[:1] if quick else seeds
    faulty, truths = faulty_missions(rx, seeds)
    cases = []
    for fl in flavours:
        rows = []
        for label, ms in faulty.items():
            for m, t, seed in zip(ms, truths, seeds):
                row = {"case": f"B {rx} {fl} {label} seed {seed}"}
                for arm in arms:
                    est, dt = run(m, fl, arm)
                    f = _figures(est, t)
                    row[arm] = {"rms_m": f["pos_sq_m2"] ** 0.5, "nees_window": f["nees_window"],
                                "target_m": f["target_sq_m2"] ** 0.5, "seconds": dt, "repairs": _repairs(est),
                                "figures": f}
                rows.append(row)
                print(row["case"], {a: round(row[a]["rms_m"], 2) for a in arms}, flush=True)
        s_adopt, adopt_ok = _rule(rows, new, base)
        s_off, off_ok = _rule(rows, new, ref)
        worst = all(r[new]["rms_m"] <= 1.25 * r[ref]["rms_m"] + 0.1 for r in rows)
        for r in rows:
            for arm in arms:
                del r[arm]["figures"]
        cases.extend(rows)
        cases.append({"case": f"summary {rx} {fl}", f"{new}_vs_{base}": s_adopt, f"{new}_vs_{base}_pass": adopt_ok,
                      f"{new}_vs_{ref}": s_off, "no_run_past_its_bound": bool(worst), "B_pass": bool(off_ok and worst)})
        print(cases[-1], flush=True)
    return cases


def run_clean(seeds=CLEAN_SEEDS):
    """A1: the "onset" arm's repairs on clean missions, and its answers against off."""
    from benchmarks import probe_ekf_imu_watch

    return probe_ekf_imu_watch.run_clean(seeds, _run, ("off", "onset"), "A1")


def run_targeting(seeds=TARGETING_SEEDS, run=None, arm="onset"):
    """A2: the ``arm`` (``run(missions, flavour, arm)``, "onset" by default) on the targeting
    study's missions: repairs and the largest statistic."""
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    filt = importlib.import_module("fgsar.estimators.ekf.filter")
    made, base = [], filt.ImuWatch

    class Recorded(base):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            made.append(self)

    filt.ImuWatch = Recorded
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(700.0)
    cases = []
    try:
        for rx in RECEIVERS:
            ms = [simulate(scen, rx, s)[0] for s in seeds]
            for fl in FLAVOURS:
                made.clear()
                for i in range(0, len(ms), 25):
                    (run or _run)(ms[i : i + 25], fl, arm)
                if not made:  # the arm's filter has no watch on these missions (off by default)
                    cases.append({"case": f"A2 {rx} {fl}", "missions": len(ms), "repairs": 0, "watch": False, "pass": True})
                    print(cases[-1], flush=True)
                    continue
                rep = np.concatenate([w.count for w in made])
                big = np.concatenate([w.largest_chi2 for w in made])
                cases.append({"case": f"A2 {rx} {fl}", "missions": int(rep.size), "repairs": int(rep.sum()),
                              "largest_chi2": float(big.max()), "median_largest_chi2": float(np.median(big)),
                              "gate": float(made[0].gate), "pass": bool(rep.sum() == 0)})
                print(cases[-1], flush=True)
    finally:
        filt.ImuWatch = base
    return cases


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """(adopted, {(flavour, receiver): on by default}) from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    clean, targeting = load("clean"), load("targeting")
    summaries = {}
    for rx in RECEIVERS:
        for c in load(rx):
            if c["case"].startswith("summary"):
                summaries[c["case"].split()[2], rx] = c
    a2 = {tuple(c["case"].split()[2:0:-1]): c["pass"] for c in targeting}  # (flavour, receiver)
    adopted = all(summaries[cell]["onset_vs_replay_pass"] and a2[cell] for cell in ON_NOW)
    if not adopted:
        return False, {cell: cell in ON_NOW for cell in summaries}
    on = {}
    for fl, rx in summaries:
        a1 = all(c["pass"] for c in clean if c["case"].split()[2:4] == [rx, fl])
        on[fl, rx] = bool(a1 and summaries[fl, rx]["B_pass"] and a2[fl, rx])
    return True, on


if __name__ == "__main__":
    for what in sys.argv[1:] or [*RECEIVERS, "clean", "targeting"]:
        runner = {"clean": run_clean, "targeting": run_targeting}.get(what, lambda w=what: run_receiver(w))
        write(f"{STEM}-{what}", runner(), notes=__doc__.split("\n\n")[0])
