"""Probe (trust): the EKFs' IMU watch, per flavour and receiver.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why
(development look, 2026-12-25, tuning seeds 1001-1002, the gross-error mission: U-2 600 s, SAR
thinned by 5): under the spike repair's floors an IMU fault leaves the EKFs with errors far past
their sigmas, because no update fails their gate: the full EKF on sgps after a 1 m/s
accelerometer step 11.0 / 30.9 m RMS with mean position NEES 117 / 102 (clean 2.9 / 6.3 m);
``ekf-paper`` on sgps after the gyro bursts 83-140 m, NEES 254-660, and after the 5 m/s
accelerometer burst 66-69 m, NEES 247-257 (clean 8.6 / 11.8 m). The change
(``fgsar.estimators.ekf.imu_watch``, ``EkfOptions.imu_watch_span_s``): the online graph
estimators' watch (dead reckoning from the filter's estimate against time-differenced
pseudoranges) in the filter, where a failure widens the navigation covariance over the located
intervals (velocity by three times the fitted step, 0.5-30 m/s; attitude by 0.1 rad when it
fails again within a span). Prototype on those seeds (off / on): ekf-paper sgps accelerometer
burst 69 / 66 -> 8.4 / 11.8 m, NEES 1.6 / 6.1; ekf sgps 1 m/s step 11.0 -> 3.2 m; but the gyro
bursts mixed, ekf sgps 3.2 / 3.6 -> 4.4 / 4.6 m (worse), ekf-paper sgps 87 -> 116 m on one seed,
85 -> 23 m on the other. Hence a rule per flavour and receiver.

- code: the working tree after the change; ``EkfOptions.imu_watch_span_s`` None (off) against
  20.0 (on, the graph's span), every other option the flavour's default, in one process;
- flavours ``ekf`` (the full EKF) and ``ekf-paper``; receivers sgps, dgps, cpgps; seeds 7677-7684
  (not used before), none of the tuning seeds;
- A, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, each receiver,
  seeds 7677-7680: the watch's repairs with it on (and the answers of both arms, equal to the bit
  where it made none);
- B, the gross-error mission, six sub-floor faults from epoch 300 (the earlier probes' five: gyro
  x / y / z ten increments +0.008 rad, accelerometer-x twenty +0.25 m/s, accelerometer-x ten +0.2
  m/s; and accelerometer-x ten +0.1 m/s), seeds 7677-7684: per run RMS 3-D position, mean
  position NEES from 310 s, final target error, the watch's repairs, the run's time;
- decision rule, per flavour and receiver: the watch is on by default for it if all hold: A no
  repair on any clean mission; B over its 48 faulty runs, pooled position RMS on at most 1.02
  times off plus 0.01 m, pooled target RMS at most 1.05 times plus 0.05 m, the mean of the runs'
  NEES at most 1.05 times; and no faulty run's RMS on above 1.25 times its off RMS plus 0.1 m.
  Otherwise it stays off for it (an option). Reported either way.

Outcome (2026-12-25, 07:52-08:08 UTC, two processes on 2 cores beside development runs,
calibration 29.2 ms; code 7c045dd, the widening form; ``benchmarks/results/probe-ekf-imu-watch-*.json``):
**held for cpgps (both flavours), missed for sgps and dgps (both flavours).** A: 48 clean missions,
no repair, every answer equal to the bit. B, pooled over 48 faulty runs, off / on: sgps ``ekf``
11.63 / 17.51 m, target 43.8 / 23.4 m, mean NEES 43.7 / 121.0, one gyro-x burst 5.9 -> 109 m;
sgps ``ekf-paper`` 79.8 / 244.4 m, target 58.5 / 166.7 m, NEES 244 / 116, one gyro-y burst 80.7 ->
1,575 m; dgps ``ekf`` 1.68 / 1.62 m but target 5.36 / 6.18 m (past its 1.05 bound); dgps ``ekf-paper``
3.84 / 2.32 m, target 10.5 / 6.4 m, NEES 40.7 / 9.3, one run past its bound (gyro-z 2.25 -> 3.26 m);
cpgps ``ekf`` 0.72 / 0.73 m, target 5.70 / 5.73, NEES 2.94 / 2.91; cpgps ``ekf-paper`` 2.47 / 2.13 m,
target 5.90 / 5.80, NEES 19.5 / 10.5. Why (a development look on tuning seeds 1003-1005 after the
runs): by the finding, 5-7 s after the fault, the filter's slow states (the range errors) hold the
fault's position error, which a widening of the navigation states does not free, and widening the
velocity of a gyro fault leaves the filter without the velocity it observes the tilt by. Not made
the default anywhere: before this probe finished, the repair became a replay (e1d54b4, 6884750),
judged by its own pre-registered probe, ``benchmarks/probe_ekf_imu_replay.py``.

The widening form exists at 7c045dd only: run on later code this probe measures the replay (its
functions are also ``probe_ekf_imu_replay``'s and ``probe_ekf_imu_onset``'s).

``python -m benchmarks.probe_ekf_imu_watch [RECEIVER ... | clean]`` writes
``benchmarks/results/probe-ekf-imu-watch-{RECEIVER,clean}.json``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_ekf_fault_inflation import _burst, _figures, _sims
from benchmarks.probe_fault_inflation_differential import _faults, _pooled

BASE_COMMIT = "849dadc"
SEEDS = tuple(range(7677, 7685))
CLEAN_SEEDS = SEEDS[:4]
RECEIVERS = ("sgps", "dgps", "cpgps")
FLAVOURS = ("ekf", "ekf-paper")
ARMS = (None, 20.0)
NAMES = ("off", "on")
ROOT = Path(__file__).resolve().parents[1]


def _run(mission, flavour, span):
    from fgsar.estimators import default_options, estimate

    opt = dataclasses.replace(default_options(flavour, mission.receiver), imu_watch_span_s=span)
    t = time.perf_counter()
    est = estimate(mission, flavour, opt)[0]
    return est, time.perf_counter() - t


def kind_count(est, kind):
    """The count of ``kind`` (e.g. "imu watch repairs") in an Estimate's ``rejected_by_kind`` line, 0
    where it is not there."""
    for part in est.rejected_by_kind.split(", "):
        if part.startswith(kind + " "):
            return int(part.rsplit(" ", 1)[1])
    return 0


def _repairs(est):
    """The watch's repairs of a run, from its Estimate's ``rejected_by_kind`` line."""
    return kind_count(est, "imu watch repairs")


def faulty_missions(rx, seeds):
    """B's missions: ``({fault: missions of seeds}, truths)``, the gross-error mission (U-2 600 s,
    SAR thinned by 5) of receiver ``rx`` with the six sub-floor faults from epoch 300."""
    from fgsar.scenario import load_scenario

    gross = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    missions, truths = _sims(gross, rx, seeds)
    return {**_faults(missions), "B3 accel +0.1 m/s x10": [_burst(m, 0.1) for m in missions]}, truths


def run_receiver(rx, quick=False, seeds=SEEDS):
    """B: the faulty runs of receiver ``rx``, both flavours, and the rule's summary."""
    seeds = seeds[:1] if quick else seeds
    faulty, truths = faulty_missions(rx, seeds)
    cases = []
    for fl in FLAVOURS:
        rows = {n: [] for n in NAMES}
        runs = []
        for label, ms in faulty.items():
            for m, t, seed in zip(ms, truths, seeds):
                row = {"case": f"B {rx} {fl} {label} seed {seed}"}
                for span, name in zip(ARMS, NAMES):
                    est, dt = _run(m, fl, span)
                    f = _figures(est, t)
                    rows[name].append(f)
                    row[name] = {"rms_m": f["pos_sq_m2"] ** 0.5, "nees_window": f["nees_window"],
                                 "target_m": f["target_sq_m2"] ** 0.5, "seconds": dt, "repairs": _repairs(est)}
                runs.append(row)
                print(row["case"], {n: round(row[n]["rms_m"], 2) for n in NAMES}, row["on"]["repairs"], flush=True)
        summary = {n: {"pooled_rms_m": _pooled(rows[n], "pos_sq_m2"), "pooled_target_m": _pooled(rows[n], "target_sq_m2"),
                       "mean_nees": float(np.mean([x["nees_window"] for x in rows[n]]))} for n in NAMES}
        s, c = summary["off"], summary["on"]
        worst = all(r["on"]["rms_m"] <= 1.25 * r["off"]["rms_m"] + 0.1 for r in runs)
        ok = bool(c["pooled_rms_m"] <= 1.02 * s["pooled_rms_m"] + 0.01
                  and c["pooled_target_m"] <= 1.05 * s["pooled_target_m"] + 0.05
                  and c["mean_nees"] <= 1.05 * s["mean_nees"] and worst)
        cases.extend(runs)
        cases.append({"case": f"summary {rx} {fl}", "summary": summary, "no_run_past_its_bound": bool(worst), "B_pass": ok})
        print(cases[-1], flush=True)
    return cases


def run_clean(seeds=CLEAN_SEEDS, run=_run, arms=ARMS, label="A"):
    """A: the watch's repairs on clean missions, each flavour and receiver: ``run(mission,
    flavour, arm)`` with the two ``arms`` (off first), the second's repairs and its answers
    against the first's (also the later probes', with their arms and case ``label``)."""
    from benchmarks.probe_ekf_fault_inflation import clean_missions

    cases = []
    for name, rx, missions, _truths in clean_missions(RECEIVERS, seeds):
        for fl in FLAVOURS:
            for m, seed in zip(missions, seeds):
                (a, _), (b, dt) = (run(m, fl, arm) for arm in arms)
                n = _repairs(b)
                same = bool(np.array_equal(a.position_e_m, b.position_e_m)
                            and np.array_equal(a.position_cov_n_m2, b.position_cov_n_m2)
                            and np.array_equal(a.target_position_e_m, b.target_position_e_m))
                cases.append({"case": f"{label} {name} {rx} {fl} seed {seed}", "repairs": n, "equal_to_the_bit": same,
                              "seconds_on": dt, "pass": bool(n == 0 and same)})
                print(cases[-1], flush=True)
    return cases


def decision(results_dir=ROOT / "benchmarks" / "results", stem="probe-ekf-imu-watch"):
    """{(flavour, receiver): on by default} from the stored files."""
    clean = json.loads((results_dir / f"{stem}-clean.json").read_text())["cases"]
    out = {}
    for rx in RECEIVERS:
        got = json.loads((results_dir / f"{stem}-{rx}.json").read_text())["cases"]
        for fl in FLAVOURS:
            a = all(c["pass"] for c in clean if c["case"].split()[2:4] == [rx, fl])
            b = next(c["B_pass"] for c in got if c["case"] == f"summary {rx} {fl}")
            out[fl, rx] = bool(a and b)
    return out


if __name__ == "__main__":
    for what in sys.argv[1:] or [*RECEIVERS, "clean"]:
        runner = run_clean if what == "clean" else (lambda w=what: run_receiver(w))
        write(f"probe-ekf-imu-watch-{what}", runner(), notes=__doc__.split("\n\n")[0])
