"""Probe (trust; beside issue 20's ledger): how the EKF widens its prediction when a majority of
an update's rows fail, by scaling (today's) or by adding (a fault's own process noise).

Pre-registered: this protocol was committed before its runs, and before the option it compares
was written beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: after an
accelerometer burst (``IMU burst +0.5 m/s x10``, a 5 m/s velocity step in 100 ms) the EKF's
majority rule fires and ``Updates._inflated`` widens the predicted covariance of position,
velocity, attitude and clock by ``D P D`` (``D`` the square root of a factor that brings the
update's NIS to its row count). That keeps every correlation coefficient, those with the
range-error states too, which 300 s of data had made well known relative to the INS: the GNSS
rows then pin the wrong position through them, and the filter stays 6-8 m off in north with
0.7-2.3 m sigmas for 200 s (design notes, 1786644). A fault in the prediction is an error the
filter's model did not have, independent of what it knew: process noise, added, ``P + (f - 1)
P_ff`` with ``P_ff`` the same states' block of ``P`` (zeros elsewhere), ``f`` found the same way.
Development look on the tuning seeds 1001-1003 (600 s, the gross-error probe's mission, the full
EKF): after the burst, mean position NEES from 310 s to the end, scaled / added: sgps 22.8 /
1.26, 41.8 / 2.57, 24.8 / 1.32 (clean 0.84, -, 0.79); dgps 3.67 / 3.18, 11.9 / 5.99, 2.24 / 1.87;
cpgps 12.0 / 5.04, 48.6 / 8.34, 8.84 / 2.00; position RMS sgps 4.90 / 3.39, 7.83 / 6.33, 5.51 /
3.83, dgps 1.42 / 1.44, 2.79 / 2.81, 1.44 / 1.47, cpgps 1.51 / 1.41, 2.61 / 2.39, 1.91 / 1.86 m.
Adding the range-error states to the widened set instead made the sgps burst 70 m RMS (the rows'
error went into them): not pursued. On seed 1001 the majority rule fired in none of the probe's
other eleven corrupt-record cases on any receiver.

- code: the working tree; ``EkfOptions.prediction_inflation`` "scaled" (today's ``D P D``)
  against "added" (``P + (f - 1) P_ff``), by the option, in one process; EKF flavours ``ekf``,
  ``ekf-paper`` and ``ekf-white-bias`` with their default options otherwise;
- seeds: 7471-7480 (not used before), none of the tuning seeds; the EKF runs each case's ten
  missions as one batch, as the study does;
- A, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting`` (600 s) on sgps,
  dgps and cpgps, seeds 7471-7480, every flavour (180 runs): how often the majority rule widens
  the prediction, and whether the two options' estimates are equal to the bit;
- B, bursts: the gross-error probe's mission (the U-2 scenario's first 600 s, SAR thinned by 5),
  each receiver, seeds 7471-7480, the burst at epoch 300 (ten accelerometer-x increments +0.5
  m/s, B5) and a smaller one (+0.2 m/s, B2), every flavour, both options, and the clean mission:
  per run the RMS 3-D position error, the mean position NEES over the epochs from 310 s (10 s
  after the burst) to the end, the final target error and NEES; per cell (flavour, receiver,
  burst) the pooled RMS over the ten runs and the NEES excess, the ten runs' mean post-burst NEES
  over the clean missions' same-window mean;
- C, the gross-error probe's eleven other corrupt-record cases (``CASES`` but clean,
  ``SAR_CASES``, ``PREDICTION_CASES`` but the burst), seeds 7471-7473, each receiver, every
  flavour: the widenings, estimates equal to the bit or, where the rule fired, the pooled RMS;
- decision rule: "added" becomes the default if all hold: A, no widening on any clean run, or
  where one fired the run's RMS under "added" at most 1.05 times "scaled"'s plus 0.05 m, and the
  estimates equal to the bit wherever none fired; B1, the full EKF, every receiver and burst: the
  NEES excess under "added" at most the larger of half "scaled"'s and 1.5; B2, every flavour,
  receiver and burst: pooled position RMS under "added" at most 1.05 times "scaled"'s, and the
  pooled final target RMS at most 1.10 times; B3, ``ekf-paper`` and ``ekf-white-bias``, every
  receiver and burst: the NEES excess under "added" at most 1.1 times "scaled"'s; C, as A's
  (equal to the bit where none fired, the pooled RMS at most 1.05 times where one did).
  Otherwise "scaled" stays the default. Reported either way.

Outcome (2026-12-24, 11 min, calibration 33.2 / 23.7 / 10.4 ms; commit af3de37;
``benchmarks/results/probe-ekf-fault-inflation.json``): **the rule was missed; "scaled" stays the
default.** A and C passed: no widening on any of the 180 clean runs nor in the 270 other-fault
runs, the estimates equal to the bit. B3 passed. B1 missed in one cell: the full EKF, cpgps, the
2 m/s burst, NEES excess 34.4 -> 30.1 (both far over-confident: post-burst mean position NEES
12-260 per run against a clean 3.3; its position RMS 2.07 -> 1.98 m). B2 missed in ``ekf-white-
bias`` sgps: the 5 m/s burst's target RMS 9.48 -> 11.03 m (1.16 > 1.10; position 5.71 -> 5.03 m,
excess 13.3 -> 1.45), the 2 m/s burst's position RMS 6.67 -> 7.53 m (1.13 > 1.05; one run 9.3 ->
17.1 m, excess 17.4 -> 4.1). Elsewhere "added" was the better: the full EKF's NEES excess sgps
12.9 -> 1.17 (5 m/s) and 21.9 -> 4.80 (2 m/s), dgps 2.39 -> 1.07 and 4.50 -> 1.96, cpgps 5.51 ->
1.85; position RMS lower in every full-EKF cell (sgps 5.69 -> 4.81 m, 7.40 -> 7.13), target RMS
lower too (sgps 11.2 -> 9.4, 31.9 -> 28.2 m). Also seen: ``ekf-paper`` on sgps never widened
(its pseudorange noise carries the range-error budget times 200, so no update fails the gate):
the 5 m/s burst gave it 68.7 m RMS (clean 7.45), its target 107 m, NEES excess 153, with nothing
flagged; the 2 m/s burst 25.5 m, excess 20. The option stays for a user who prefers "added" (the
probe reruns it); the over-confidence after a burst stays open (design notes).

``python -m benchmarks.probe_ekf_fault_inflation`` writes
``benchmarks/results/probe-ekf-fault-inflation.json``.
"""

from __future__ import annotations

import copy
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.harness import write

BASE_COMMIT = "40c333e"
SEEDS = tuple(range(7471, 7481))
C_SEEDS = SEEDS[:3]
RECEIVERS = ("sgps", "dgps", "cpgps")
FLAVOURS = ("ekf", "ekf-paper", "ekf-white-bias")
OPTIONS = ("scaled", "added")
BURSTS = {"B5": 0.5, "B2": 0.2}  # m/s per increment, ten increments from epoch 300
BURST_EPOCH, WINDOW_FROM_S = 300, 310.0
ROOT = Path(__file__).resolve().parents[1]


def _burst(mission, dv_mps, k=BURST_EPOCH):
    m = copy.deepcopy(mission)
    i = int(np.searchsorted(m.imu.time_s, m.gnss.time_s[k]))
    m.imu.dv_b_mps[i : i + 10, 0] += dv_mps
    return m


class _Counter:
    """Wraps ``Updates._inflated``: how many runs it widened, since ``clear``."""

    def __init__(self):
        from fgsar.estimators.ekf import updates

        self.cls, self.base, self.runs = updates.Updates, updates.Updates._inflated, 0
        counter = self

        def counted(obj, P, y, H, Rm, runs):
            counter.runs += int(np.count_nonzero(runs))
            return counter.base(obj, P, y, H, Rm, runs)

        self.cls._inflated = counted


def _runs(missions, flavour, option, counter):
    from fgsar.estimators import default_options, ekf

    opt = replace(default_options(flavour, missions[0].receiver), prediction_inflation=option)
    counter.runs = 0
    return ekf.run(missions, opt), counter.runs


def _figures(est, truth):
    from analysis.metrics import nees, run_errors

    r = run_errors(est, truth)
    t = est.time_s - est.time_s[0]
    w = t >= WINDOW_FROM_S
    pos = r.position_n_m
    out = {"pos_sq_m2": float(np.mean(np.sum(pos**2, axis=1))),
           "nees_window": float(np.mean(nees(pos[None, w], r.position_cov_n_m2[None, w])[0]))}
    if r.target_n_m.shape[1]:
        out["target_sq_m2"] = float(np.sum(r.target_n_m[-1, 0] ** 2))
        out["target_nees"] = float(nees(r.target_n_m[None, -1:, 0], r.target_cov_n_m2[None, -1:, 0])[0, 0])
    return out


def _equal(a, b):
    return all(np.array_equal(x.position_e_m, y.position_e_m) and np.array_equal(x.position_cov_n_m2, y.position_cov_n_m2)
               and np.array_equal(x.target_position_e_m, y.target_position_e_m) for x, y in zip(a, b))


def clean_missions(receivers, seeds):
    """The A cases' clean missions: ``(scenario name, receiver, missions, truths)`` for the U-2
    scenario cut at 1,200 s and ``fighter_targeting``, each receiver."""
    from fgsar.scenario import load_scenario

    for name, dur in (("u2_racetrack", 1200.0), ("fighter_targeting", None)):
        scen = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        scen = scen.truncated(dur) if dur else scen
        for rx in receivers:
            yield (name, rx, *_sims(scen, rx, seeds))


def clean_pair(ms, truths, flavour, counter, options=OPTIONS):
    """Both options on clean missions ``ms``: ``(widenings scaled, widenings added, equal to the
    bit, pass)``, pass = equal where none fired, else each run's RMS under the second at most
    1.05 times the first's plus 0.05 m."""
    (es, ns), (ea, na) = (_runs(ms, flavour, o, counter) for o in options)
    eq = _equal(es, ea)
    ok = eq if ns == 0 and na == 0 else all(
        _figures(a, t)["pos_sq_m2"] ** 0.5 <= 1.05 * _figures(s, t)["pos_sq_m2"] ** 0.5 + 0.05
        for s, a, t in zip(es, ea, truths))
    return ns, na, bool(eq), bool(ok)


def _sims(scen, rx, seeds):
    from fgsar.simulation.simulate import simulate

    out = [simulate(scen, rx, s) for s in seeds]
    return [o[0] for o in out], [o[1] for o in out]


def run(quick=False):
    from benchmarks.probe_gross_errors import CASES, PREDICTION_CASES, SAR_CASES, corrupt
    from fgsar.scenario import load_scenario

    t_start = time.perf_counter()
    counter = _Counter()
    seeds = SEEDS[:2] if quick else SEEDS
    cases = []
    # A: clean missions
    a_ok = True
    for name, rx, ms, truths in clean_missions(RECEIVERS, seeds):
        for fl in FLAVOURS:
            ns, na, eq, ok = clean_pair(ms, truths, fl, counter)
            a_ok &= ok
            cases.append({"case": f"A clean {name} {rx} {fl}", "runs": len(ms), "widened_scaled": ns,
                          "widened_added": na, "bit_equal": bool(eq), "pass": bool(ok)})
    # B: bursts on the gross-error probe's mission
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    b1_ok = b2_ok = b3_ok = True
    for rx in RECEIVERS:
        ms, truths = _sims(scen, rx, seeds)
        for fl in FLAVOURS:
            clean = [_figures(e, t) for e, t in zip(_runs(ms, fl, "added", counter)[0], truths)]
            clean_nees = float(np.mean([c["nees_window"] for c in clean]))
            for label, dv in BURSTS.items():
                bad = [_burst(m, dv) for m in ms]
                cell = {"case": f"B {label} {rx} {fl}", "clean_nees_window": round(clean_nees, 3),
                        "clean_rms_m": round(float(np.sqrt(np.mean([c["pos_sq_m2"] for c in clean]))), 3)}
                for o in OPTIONS:
                    est, n = _runs(bad, fl, o, counter)
                    f = [_figures(e, t) for e, t in zip(est, truths)]
                    cell[o] = {"widened": n,
                               "rms_m": float(np.sqrt(np.mean([x["pos_sq_m2"] for x in f]))),
                               "nees_window_mean": float(np.mean([x["nees_window"] for x in f])),
                               "nees_excess": float(np.mean([x["nees_window"] for x in f]) / clean_nees),
                               "target_rms_m": float(np.sqrt(np.mean([x["target_sq_m2"] for x in f]))),
                               "target_nees_mean": float(np.mean([x["target_nees"] for x in f])),
                               "per_run_nees_window": [round(x["nees_window"], 3) for x in f],
                               "per_run_rms_m": [round(x["pos_sq_m2"] ** 0.5, 3) for x in f]}
                s, a = cell["scaled"], cell["added"]
                r1 = fl != "ekf" or a["nees_excess"] <= max(0.5 * s["nees_excess"], 1.5)
                r2 = a["rms_m"] <= 1.05 * s["rms_m"] and a["target_rms_m"] <= 1.10 * s["target_rms_m"]
                r3 = fl == "ekf" or a["nees_excess"] <= 1.1 * s["nees_excess"]
                b1_ok, b2_ok, b3_ok = b1_ok and r1, b2_ok and r2, b3_ok and r3
                cell.update(b1_pass=bool(r1), b2_pass=bool(r2), b3_pass=bool(r3))
                cases.append(cell)
    # C: the other corrupt-record cases
    c_ok = True
    others = CASES[1:] + SAR_CASES + tuple(k for k in PREDICTION_CASES if k != "IMU burst +0.5 m/s x10")
    for rx in RECEIVERS:
        ms, truths = _sims(scen, rx, C_SEEDS[:1] if quick else C_SEEDS)
        for kind in others:
            bad = [corrupt(m, kind) for m in ms]
            for fl in FLAVOURS:
                (es, ns), (ea, na) = (_runs(bad, fl, o, counter) for o in OPTIONS)
                eq = _equal(es, ea)
                if ns == 0 and na == 0:
                    ok = eq
                else:
                    rs = np.sqrt(np.mean([_figures(e, t)["pos_sq_m2"] for e, t in zip(es, truths)]))
                    ra = np.sqrt(np.mean([_figures(e, t)["pos_sq_m2"] for e, t in zip(ea, truths)]))
                    ok = ra <= 1.05 * rs
                c_ok &= bool(ok)
                cases.append({"case": f"C {kind} {rx} {fl}", "widened_scaled": ns, "widened_added": na,
                              "bit_equal": bool(eq), "pass": bool(ok)})
    seconds = time.perf_counter() - t_start
    adopt = a_ok and b1_ok and b2_ok and b3_ok and c_ok
    cases.append({"case": "decision", "median_s": seconds, "a_pass": bool(a_ok), "b1_pass": bool(b1_ok),
                  "b2_pass": bool(b2_ok), "b3_pass": bool(b3_ok), "c_pass": bool(c_ok),
                  "added_by_default": bool(adopt), "base_commit": BASE_COMMIT})
    return write("probe-ekf-fault-inflation", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text()[-3000:])
