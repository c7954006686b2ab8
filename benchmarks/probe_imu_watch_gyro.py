"""Probe (trust; beside issue 20's ledger): the IMU watch's escalation to the gyros.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: the
online IMU watch (``imu_watch``) repairs a failing interval with the accelerometers' noise alone
scaled. A gyro burst under the spike repair's floors (ten increments +0.008 rad, 0.8 rad/s for
100 ms: a 4.6 deg tilt) is found (its displacement grows as g times the tilt times half the time
squared) but not cured: the rotation stays linked, the watch fails again at every re-anchor, and
iSAM2 online cascaded (tuning seed 1001, the gross-error probe's mission, roll: sgps 126 m RMS,
dgps 682 m, cpgps 59 m; the batch's screen, which tests the rotation rows, 3.3 / 0.4 / 0.5 m).
The change: a failure within a span of a repair means the repaired estimate still carries the
fault, so that repair's intervals are made again with the gyros' noise scaled too (an
escalation) instead of flagging new ones (``IMU_WATCH_ESCALATE``). Development look (tuning seeds
1001-1002, iSAM2 online): roll sgps 3.17 m, dgps 1.04, cpgps 1.14 (clean 2.87 / 0.86 / 0.35);
pitch 3.22 / 1.14 / 2.05 and 6.40 / 2.61 / 1.73 (clean 6.28 / 2.42 / 1.78 on 1002); heading
found late (23 s) and its onset misplaced, 3.27 / 2.64 / 4.19 m on 1001; an accelerometer burst
under the floors (twenty increments +0.25 m/s) repaired once, no escalation.

- code: the working tree; ``imu_watch.IMU_WATCH_ESCALATE`` True against False, in one process;
- seeds: 7521-7530 (not used before), none of the tuning seeds;
- A, clean missions: the U-2 scenario cut at 1,200 s, sgps, dgps and cpgps, seeds 7521-7525 (15
  missions), iSAM2 online with the escalation: repairs and escalations (an escalation needs a
  repair before it, so with none the answers are today's);
- B, gyro bursts under the floors: the gross-error probe's mission (U-2 600 s, SAR thinned by 5),
  each receiver, seeds 7521-7523, ten gyro increments +0.008 rad on the x, y or z axis from epoch
  300, and the clean mission: iSAM2 online with the fixed-lag smoother on one builder
  (``isam2_and_fixed_lag``, no smoothed answer), escalation on and off: RMS 3-D position and final
  target error, repairs and escalations;
- C, accelerometer bursts under the floors: the same missions, twenty accelerometer-x increments
  +0.25 m/s from epoch 300, on and off;
- decision rule (on iSAM2 online; the fixed-lag smoother reported): the escalation stays on if all
  hold: A, no repair on any clean mission; B1, every x- and y-axis gyro run's RMS with the
  escalation at most the larger of 0.2 times its RMS without and 1.5 times its clean RMS plus
  0.5 m; B2, for the z axis, each receiver's pooled RMS (three seeds) with at most without; C,
  every run's RMS with at most 1.02 times without plus 0.02 m. Otherwise it is set off. Reported
  either way.

Outcome (2026-12-24, 14.1 min, calibration 43.4 / 26.7 / 14.2 ms, a slow hour; commit 236a72f:
the change c65fbab and a mend of the runner's pair indexing, made after its first start had
stopped in A with no result; ``benchmarks/results/probe-imu-watch-gyro.json``): **every rule
held; the escalation stays on.** A: no repair on the 15 clean missions (largest statistic 15.3
against the gate's 31.8). B: with the escalation iSAM2 online 1.0-4.5 m RMS on every gyro burst
(clean 0.58-4.47; the x and y axes -0.01 to +2.6 m over clean, most under 0.6, the z axis +0.04 to +2.7 m), one
escalation each, 10-17 s after the burst (z: 27-34 s); without it 22-3,370 m (roll 59-174 m,
pitch 79-3,370 m, heading 22-238 m), targets up to 4 km off. The fixed-lag smoother alike (1.0-4.5
m against 22-3,360 m). C: the accelerometer bursts' answers equal with and without (no escalation).

``python -m benchmarks.probe_imu_watch_gyro`` writes ``benchmarks/results/probe-imu-watch-gyro.json``.
"""

from __future__ import annotations

import copy
import importlib
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_imu_watch import _recorder

BASE_COMMIT = "8c0a34a"
SEEDS = tuple(range(7521, 7531))
A_SEEDS, B_SEEDS = SEEDS[:5], SEEDS[:3]
RECEIVERS = ("sgps", "dgps", "cpgps")
GYRO_RAD, ACCEL_MPS, EPOCH = 0.008, 0.25, 300
ROOT = Path(__file__).resolve().parents[1]


def _fault(mission, sensor, axis):
    m = copy.deepcopy(mission)
    i = int(np.searchsorted(m.imu.time_s, m.gnss.time_s[EPOCH]))
    if sensor == "gyro":
        m.imu.dtheta_b_rad[i : i + 10, axis] += GYRO_RAD
    else:
        m.imu.dv_b_mps[i : i + 20, axis] += ACCEL_MPS
    return m


def _figures(est, truth):
    from analysis.metrics import run_errors

    r = run_errors(est, truth)
    return float(np.sqrt(np.mean(np.sum(r.position_n_m**2, axis=1)))), float(np.linalg.norm(r.target_n_m[-1, 0]))


def run(quick=False):
    from fgsar.estimators.graph import GraphOptions
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    online = importlib.import_module("fgsar.estimators.graph.online")
    watch = importlib.import_module("fgsar.estimators.graph.imu_watch")
    made = _recorder()
    opt = GraphOptions()
    t_start = time.perf_counter()
    cases = []
    # A: clean missions
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(1200.0)
    repairs = 0
    for rx in RECEIVERS:
        for seed in A_SEEDS[:1] if quick else A_SEEDS:
            m, _, _ = simulate(scen, rx, seed)
            made.clear()
            online.isam2(m, opt, smoothed=False)
            repairs += len(made[-1].repairs)
            cases.append({"case": f"A clean {rx} seed {seed}", "repairs": len(made[-1].repairs),
                          "escalations": len(made[-1].escalated), "largest_statistic": round(made[-1].largest_chi2, 2)})
    a_ok = repairs == 0
    # B and C
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    b1_ok = b2_ok = c_ok = True
    pooled = {}
    for rx in RECEIVERS:
        for seed in B_SEEDS[:1] if quick else B_SEEDS:
            clean, truth, _ = simulate(scen, rx, seed)
            pair = online.isam2_and_fixed_lag(clean, opt, smoothed=False)  # (online, None, fixed-lag)
            ref = [_figures(pair[0], truth), _figures(pair[2], truth)]
            for sensor, axis in (("gyro", 0), ("gyro", 1), ("gyro", 2), ("accel", 0)):
                bad = _fault(clean, sensor, axis)
                row = {"case": f"{'B' if sensor == 'gyro' else 'C'} {sensor} axis {axis} {rx} seed {seed}",
                       "clean_isam2_rms_target_m": ref[0], "clean_fixed_lag_rms_target_m": ref[1]}
                for on in (True, False):
                    watch.IMU_WATCH_ESCALATE = on
                    made.clear()
                    out = online.isam2_and_fixed_lag(bad, opt, smoothed=False)
                    row["on" if on else "off"] = {
                        "isam2_rms_target_m": _figures(out[0], truth), "fixed_lag_rms_target_m": _figures(out[2], truth),
                        "repairs": [[int(r[0]), [int(f) for f in r[1]]] for r in made[-1].repairs],
                        "escalations": [int(e) for e in made[-1].escalated]}
                watch.IMU_WATCH_ESCALATE = True
                w, wo, c = row["on"]["isam2_rms_target_m"][0], row["off"]["isam2_rms_target_m"][0], ref[0][0]
                if sensor == "gyro" and axis < 2:
                    ok = w <= max(0.2 * wo, 1.5 * c + 0.5)
                    b1_ok &= ok
                elif sensor == "gyro":
                    p = pooled.setdefault(rx, [[], []])
                    p[0].append(w**2)
                    p[1].append(wo**2)
                    ok = True
                else:
                    ok = w <= 1.02 * wo + 0.02
                    c_ok &= ok
                row["pass"] = bool(ok)
                cases.append(row)
    for rx, (w2, wo2) in pooled.items():
        ok = np.sqrt(np.mean(w2)) <= np.sqrt(np.mean(wo2))
        b2_ok &= bool(ok)
        cases.append({"case": f"B2 gyro axis 2 {rx} pooled", "isam2_rms_on_m": float(np.sqrt(np.mean(w2))),
                      "isam2_rms_off_m": float(np.sqrt(np.mean(wo2))), "pass": bool(ok)})
    seconds = time.perf_counter() - t_start
    keep = a_ok and b1_ok and b2_ok and c_ok
    cases.append({"case": "decision", "median_s": seconds, "a_pass": bool(a_ok), "b1_pass": bool(b1_ok),
                  "b2_pass": bool(b2_ok), "c_pass": bool(c_ok), "escalation_on": bool(keep), "base_commit": BASE_COMMIT})
    return write("probe-imu-watch-gyro", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text()[-3000:])
