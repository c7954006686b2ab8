"""Probe (trust; beside issue 20's ledger): the online estimators' IMU watch, on by default or not.

Pre-registered: this protocol was committed before its runs (BASE_COMMIT is the commit before the
watch). Why: an accelerometer burst (ten increments +0.5 m/s, a 5 m/s velocity step in 100 ms)
reaches the screens behind the IMU spike repair, and the online estimators took it into the
trajectory for the rest of the mission (sgps, tuning seed 1001, 600 s: iSAM2 online 29.3 m RMS and
42 m off at 500 s with a 5.4 m sigma, NEES 120; dgps seed 1002: 209 m RMS, a cascade through the
screens; cpgps 50 m; the EKF 4.9 m; design notes). ``fgsar.estimators.graph.imu_watch`` tests the
IMU's dead reckoning from the online estimate against time-differenced pseudoranges and has the
builder make the failing intervals' factors again with the accelerometers' noise scaled (as the
batch's screen does), which the trackers swap into their solvers. Development looks on the tuning
seeds 1001-1003 (iSAM2 online): the burst sgps 29.32 -> 3.13 m (clean 2.87), dgps 208.8 -> 2.57
(clean 2.42), cpgps 50.4 -> 2.06 (1.78); no repair and answers unchanged in the gross-error
probe's other cases; on clean missions (U-2 1,200 s, the two fighters) no repair, the largest
statistic 15.7 against the gate's 31.8; the watch's own time 0.25-0.4 ms an epoch.

- code: the working tree (the watch's commit); the watch on (the default options) against off
  (``imu_watch_span_s=None``) by the option, in one process;
- seeds: 7461-7470 (not used before), none of the tuning seeds;
- A, false repairs on clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``
  (600 s) on sgps, dgps and cpgps, ``fighter_turns`` cut at 1,200 s on sgps, seeds 7461-7470 (70
  missions), iSAM2 online with the watch: its repairs and largest statistic;
- B, faults: the gross-error probe's mission (``probe_gross_errors``: the U-2 scenario's first
  600 s, SAR thinned by 5) on each receiver. B1, the burst (``IMU burst +0.5 m/s x10`` at epoch
  300), seeds 7461-7463: iSAM2 with the fixed-lag smoother on one builder (online, the smoothed
  answer too) with the watch on and off, and the clean mission with it on: RMS 3-D position error
  against truth. B2, the probe's other corrupt-record cases (its CASES, SAR_CASES and
  PREDICTION_CASES but the burst), seed 7461: the watch's repairs;
- C, cost (reported, not a rule): the pair (iSAM2 with the fixed-lag smoother on one builder, the
  study's path, no smoothed answer), sgps 1,200 s, seed 7461, on and off alternated, 4 times each:
  the median ratio of the wall times;
- decision rule: the watch stays on by default if (A) no clean mission gets a repair, (B1) on
  every burst run with the watch iSAM2 online, iSAM2 smoothed and the fixed-lag smoother are each
  within 1.5x of the clean run's RMS plus 0.5 m and each got a repair, and (B2) no other case gets
  a repair (so its answers are those without the watch). Otherwise the watch goes off by default
  (``imu_watch_span_s`` None) and stays an option. Reported either way.

Outcome (2026-12-24, 20:07-20:21 UTC, 814 s on 2 cores; ``benchmarks/results/probe-imu-watch.json``):
**every rule passed; the watch stays on by default.** A: 70 clean missions, no repair; the largest
statistic 22.1 (U-2), 15.3 (fighter_targeting), 14.1 (fighter_turns) against the gate's 31.8.
B1: every burst run found within 2-3 s (at epoch 302 or 303, the burst at 300), two or three
intervals repaired (301-302 or 301-303); iSAM2 online with / without the watch against clean, sgps
4.83 / 28.2 (4.75), 4.50 / 28.4 (4.47), 5.92 / 28.3 (5.90) m; dgps 1.25 / 72.4 (1.02), 1.17 /
203.7 (0.78), 0.99 / 201.3 (0.81) m; cpgps 0.75 / 51.5 (0.56), 0.53 / 51.1 (0.45), 0.63 / 49.1
(0.45) m; iSAM2's smoothed answer and the fixed-lag smoother alike (smoothed 0.44-6.16 m with it,
45-178 m without). B2: no repair in any of the other 30 corrupt-record runs (largest statistic
9.1-9.5). C: the pair with the watch took 0.948 of its time without (median of 4 alternated
pairs, 9.9-12.6 s each): the watch's cost, about 0.3 ms an epoch measured by its own timer, is
inside the VM's spread.

``python -m benchmarks.probe_imu_watch`` writes ``benchmarks/results/probe-imu-watch.json``.
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

BASE_COMMIT = "1d2f38b"
SEEDS = tuple(range(7461, 7471))
BURST_SEEDS = SEEDS[:3]
BURST = "IMU burst +0.5 m/s x10"
RECEIVERS = ("sgps", "dgps", "cpgps")
CLEAN = (("u2_racetrack", 1200.0, RECEIVERS), ("fighter_targeting", None, RECEIVERS),
         ("fighter_turns", 1200.0, ("sgps",)))
LIMIT_RATIO, LIMIT_PLUS_M = 1.5, 0.5
COST_REPEAT = 4
ROOT = Path(__file__).resolve().parents[1]


def _recorder():
    """Every ImuWatch made from now on, in a list (the builder module's class wrapped)."""
    builder = importlib.import_module("fgsar.estimators.graph.builder")
    made = []
    base = builder.ImuWatch

    class Recorded(base):
        def __init__(self, *args):
            super().__init__(*args)
            made.append(self)

    builder.ImuWatch = Recorded
    return made


def _rms_m(est, truth):
    from analysis.metrics import run_errors

    return float(np.sqrt(np.mean(np.sum(run_errors(est, truth).position_n_m ** 2, axis=1))))


def run(quick=False):
    from benchmarks.probe_gross_errors import CASES, PREDICTION_CASES, SAR_CASES, corrupt
    from fgsar.estimators.graph import GraphOptions
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    online = importlib.import_module("fgsar.estimators.graph.online")
    made = _recorder()
    t_start = time.perf_counter()
    on, off = GraphOptions(), GraphOptions(imu_watch_span_s=None)
    seeds = SEEDS[:2] if quick else SEEDS
    cases = []
    # A: clean missions
    false_repairs, largest = 0, 0.0
    for name, dur, receivers in CLEAN:
        scen = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        if dur:
            scen = scen.truncated(dur)
        for rx in receivers:
            for seed in seeds:
                m, _, _ = simulate(scen, rx, seed)
                made.clear()
                online.isam2(m, on, smoothed=False)
                w = made[-1]
                false_repairs += len(w.repairs)
                largest = max(largest, w.largest_chi2)
                cases.append({"case": f"A clean {name} {rx} seed {seed}", "epochs": int(m.gnss.time_s.size),
                              "repairs": [[int(r[0]), [int(f) for f in r[1]], float(r[2])] for r in w.repairs],
                              "largest_statistic": round(w.largest_chi2, 2), "gate": round(w.gate, 2)})
    a_ok = false_repairs == 0
    cases.append({"case": "A: clean missions", "missions": len([c for c in cases if c["case"].startswith("A clean")]),
                  "repairs": false_repairs, "largest_statistic": round(largest, 2), "pass": a_ok})
    # B: faults on the gross-error probe's mission
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    b1_ok = b2_ok = True
    for rx in RECEIVERS:
        for seed in BURST_SEEDS[:1] if quick else BURST_SEEDS:
            clean, truth, _ = simulate(scen, rx, seed)
            bad = corrupt(clean, BURST)
            row = {"case": f"B1 burst {rx} seed {seed}"}
            ref = online.isam2_and_fixed_lag(clean, on)
            made.clear()
            got = online.isam2_and_fixed_lag(bad, on)
            repaired = len(made[-1].repairs)
            without = online.isam2_and_fixed_lag(bad, off)
            for label, c, g, w in zip(("isam2", "isam2 smoothed", "fixed-lag"), ref, got, without):
                rc, rg, rw = _rms_m(c, truth), _rms_m(g, truth), _rms_m(w, truth)
                ok = rg <= LIMIT_RATIO * rc + LIMIT_PLUS_M and repaired > 0
                b1_ok &= ok
                row[label] = {"clean_rms_m": round(rc, 3), "watch_rms_m": round(rg, 3), "off_rms_m": round(rw, 3),
                              "rejected_by_kind": g.rejected_by_kind, "pass": bool(ok)}
            row["repairs"] = [[int(r[0]), [int(f) for f in r[1]], float(r[2])] for r in made[-1].repairs]
            cases.append(row)
        clean, truth, _ = simulate(scen, rx, BURST_SEEDS[0])
        for kind in CASES[1:] + SAR_CASES + tuple(k for k in PREDICTION_CASES if k != BURST):
            made.clear()
            online.isam2_and_fixed_lag(corrupt(clean, kind), on, smoothed=False)
            n = len(made[-1].repairs)
            b2_ok &= n == 0
            cases.append({"case": f"B2 {kind} {rx} seed {BURST_SEEDS[0]}", "repairs": n,
                          "largest_statistic": round(made[-1].largest_chi2, 2)})
    cases.append({"case": "B: faults", "b1_pass": bool(b1_ok), "b2_pass": bool(b2_ok)})
    # C: cost
    from fgsar.study.montecarlo import _simulate

    _s, _d, m, _t, _r = _simulate("scenarios/u2_racetrack.toml", "sgps", SEEDS[0], 1200.0)
    times = {"on": [], "off": []}
    for rep in range(1 if quick else COST_REPEAT):
        for label in (("on", "off") if rep % 2 == 0 else ("off", "on")):
            t0 = time.perf_counter()
            online.isam2_and_fixed_lag(m, on if label == "on" else off, smoothed=False)
            times[label].append(time.perf_counter() - t0)
    ratio = float(np.median(np.array(times["on"]) / np.array(times["off"])))
    cases.append({"case": "C: the pair's time, sgps 1,200 s, watch on over off", "times_s": times, "ratio": ratio})
    seconds = time.perf_counter() - t_start
    default_on = a_ok and b1_ok and b2_ok
    cases.append({"case": "decision", "median_s": seconds, "watch_on_by_default": bool(default_on)})
    return write("probe-imu-watch", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text()[-3000:])
