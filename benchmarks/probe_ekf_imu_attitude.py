"""Probe (trust): the EKF IMU watch's repair freeing the attitude with the velocity at its first
replay, per flavour and receiver.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: the
replay form (``benchmarks/probe_ekf_imu_replay.py``, seeds 7685-7692) missed for ``ekf-paper`` on
sgps (position 79 -> 31 m but its target 52 -> 59 m), and the watch is off there, so that filter
still ends 80-140 m off after a gyro burst with NEES 250-660. A development look (tuning seeds
1001-1004, U-2 600 s gross-error mission, the yaw burst of seed 1001): the burst leaves an 80 mrad
heading error whose sigma stays 0.2 mrad; it makes no displacement until the turn, so the watch
finds it at 332 s (a burst at 300 s), locates a velocity step at 331-332 s, frees the velocity there
and the heading error stays; it fails again at 372 s and 399 s, more than a span after each repair,
so no escalation frees the attitude until 401 s, after the SAR collection (375-435 s) had taken its
samples against a drifting aircraft; the filter ends with a 7-10 mrad heading error at a 0.7 mrad
sigma, its velocity 1.1 m/s off at 0.13 m/s, and the target drifts with it after the collection,
24 -> 98 m. A gyro burst is a step of the attitude: freeing the attitude on any interval after it
lets the measurements since set it again, wherever the located onset falls. The change
(``EkfOptions.imu_watch_attitude_first``, per (filter, receiver) by default as the span): each
repair frees the attitude (``IMU_WATCH_FREED_TILT_SIGMA_RAD``, 0.1 rad) with the velocity on the
located intervals; an escalation then has nothing more to free, and a second failure within a
span of a repair anchors the chains again without a replay (the prototype replayed the same
intervals again, with the same freeing, which reproduces the state the run has; the change's
answers are to be checked equal to the prototype's, to round-off, before the runs). Development look (tuning seeds 1001-1004, the six faults,
24 runs per cell, pooled RMS / target / mean NEES, off / the replay form / this form):
``ekf-paper`` sgps 79.8 / 24.8 / 10.0 m, target 57.9 / 76.3 / 14.1 m, NEES 243 / 17.6 / 3.2;
``ekf`` sgps 10.08 / 5.64 / 5.63 m, target 25.9 / 8.38 / 7.87 m; ``ekf`` dgps 1.97 / 1.89 / 1.86 m;
``ekf-paper`` dgps 3.96 / 2.24 / 2.15 m; ``ekf-paper`` cpgps 2.59 / 2.38 / 2.30 m, NEES 22.8 / 14.0 /
13.0; ``ekf`` cpgps worse with either (a yaw burst, seed 1002: 1.8 -> 2.5 m, NEES 4 -> 94).

- code: the working tree after the change; three arms in one process: off
  (``EkfOptions.imu_watch_span_s`` None), "velocity" (20 s, ``imu_watch_attitude_first`` False:
  the replay probe's form, today's default where the watch is on), "attitude" (20 s,
  ``imu_watch_attitude_first`` True); every other option the flavour's default;
- flavours ``ekf`` and ``ekf-paper``; receivers sgps, dgps, cpgps; seeds 7701-7708 (not used
  before), none of the tuning seeds;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, each receiver,
  seeds 7701-7704: the "attitude" arm's repairs, its answers against off (equal to the bit where it
  made none);
- A2, the targeting study's missions (U-2 700 s, seeds 90001-90100, every receiver, both
  flavours, batches of 25 as the study runs them), the "attitude" arm: repairs and the largest
  statistic;
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the six sub-floor faults of
  ``probe_ekf_imu_watch`` from epoch 300, seeds 7701-7708: per run and arm RMS 3-D position, mean
  position NEES from 310 s, final target error, repairs, time;
- decision rule, per flavour and receiver. The rule against an arm ("the pooled rule"): over the
  cell's 48 faulty runs, pooled RMS at most 1.02 times plus 0.01 m, pooled target at most 1.05 times
  plus 0.05 m, mean NEES at most 1.05 times. For the three cells where the watch is on now
  ((ekf, sgps), (ekf, dgps), (ekf-paper, dgps)): the attitude form becomes the cell's default if
  "attitude" meets the pooled rule against "velocity" and against off, no faulty run's RMS is above
  1.25 times its off RMS plus 0.1 m, and A1 has no repair; otherwise the cell keeps the velocity
  form. For the three cells where it is off now ((ekf-paper, sgps), (ekf, cpgps), (ekf-paper,
  cpgps)): the watch is turned on with the attitude form if "attitude" meets the pooled rule
  against off, no faulty run past its bound (as above), A1 and A2 have no repair; otherwise it
  stays off. Reported either way.

Outcome (2026-12-25, 10:24-10:41 UTC, two processes on 2 cores, calibration 35.5 ms: a slow hour;
code f89f1c3; ``benchmarks/results/probe-ekf-imu-attitude-*.json``; ``decision()`` gives the
defaults below): **``ekf-paper`` takes the attitude form on every receiver, its watch now on for
sgps and cpgps too; the full EKF keeps the velocity form on sgps and dgps and stays off on cpgps.**
Pooled over each cell's 48 faulty runs, off / velocity / attitude: **``ekf-paper`` sgps 79.1 / 24.8 /
9.3 m, target 59.4 / 58.0 / 18.4 m, mean NEES 244 / 31.1 / 2.7** (the gyro bursts per axis 85 / 81 /
135 m off, 47 / 26 / 25 m velocity, 8.7 / 10.4 / 9.2 m attitude; the accelerometer faults 8.1-10.0
m velocity against 8.5-10.2 m attitude); ``ekf-paper`` dgps 3.56 / 1.80 / 1.67 m, target 9.26 / 9.69 /
9.60 m, NEES 39.0 / 7.1 / 6.3; ``ekf-paper`` cpgps 2.50 / 2.03 / 1.96 m, target 7.27 / 6.27 / 5.99 m,
NEES 18.0 / 8.0 / 7.5; no ``ekf-paper`` run past its bound. The full EKF: sgps 11.03 / 5.67 / 5.71
m, target 34.3 / 9.44 / 10.15 m (past 1.05 times the velocity form's plus 0.05 m), NEES 48.9 / 8.3
/ 8.3, and a yaw burst (seed 7702) 6.34 m off, 8.56 velocity, 8.52 attitude, past its bound with
either form; dgps 1.65 / 1.51 / 1.46 m, target 8.05 / 7.37 / 7.90 m (past the rule), NEES 11.4 / 9.7
/ 9.2; cpgps 0.70 / 1.21 / 1.26 m, NEES 3.0 / 6.8 / 8.2 (runs past their bound). Repairs over the
48 runs, velocity / attitude: ``ekf-paper`` sgps 135 / 46, dgps 76 / 48, cpgps 76 / 56. A1: 48 clean
missions, no repair, equal to the bit; A2: the targeting study's 600 EKF runs, no repair (largest
statistic 16.4-19.6, gate 31.8), so no stored figure moves. Faulty runs' median time off /
velocity / attitude 1.05-1.23 / 1.32-1.64 / 1.35-1.55 s.

``python -m benchmarks.probe_ekf_imu_attitude [RECEIVER ... | clean | targeting]`` writes
``benchmarks/results/probe-ekf-imu-attitude-{RECEIVER,clean,targeting}.json``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

from benchmarks import probe_ekf_imu_onset as onset
from benchmarks import probe_ekf_imu_watch as first
from benchmarks.harness import write

BASE_COMMIT = "95774d5"
SEEDS = tuple(range(7701, 7709))
CLEAN_SEEDS = SEEDS[:4]
ARMS = {"off": (None, False), "velocity": (20.0, False), "attitude": (20.0, True)}
ON_NOW = (("ekf", "sgps"), ("ekf", "dgps"), ("ekf-paper", "dgps"))
STEM = "probe-ekf-imu-attitude"
ROOT = Path(__file__).resolve().parents[1]


def _run(missions, flavour, arm):
    """The EKF on ``missions`` (one or a batch) with the arm's span and repair form."""
    from fgsar.estimators import default_options, ekf

    span, attitude = ARMS[arm]
    one = not isinstance(missions, list)
    opt = dataclasses.replace(default_options(flavour, (missions if one else missions[0]).receiver),
                              imu_watch_span_s=span, imu_watch_attitude_first=attitude)
    t = time.perf_counter()
    est = ekf.run(missions, opt)
    return est, time.perf_counter() - t


def run_receiver(rx, quick=False, seeds=SEEDS):
    return onset.run_receiver(rx, quick, seeds, _run, ARMS, "attitude", "velocity")


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """{(flavour, receiver): "velocity" | "attitude" | "off"} by the rule, from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    clean, targeting = load("clean"), load("targeting")
    a2 = {tuple(c["case"].split()[2:0:-1]): c["pass"] for c in targeting}  # (flavour, receiver)
    out = {}
    for rx in first.RECEIVERS:
        for c in load(rx):
            if not c["case"].startswith("summary"):
                continue
            fl = c["case"].split()[2]
            a1 = all(x["pass"] for x in clean if x["case"].split()[2:4] == [rx, fl])
            if (fl, rx) in ON_NOW:
                out[fl, rx] = "attitude" if (c["B_pass"] and c["attitude_vs_velocity_pass"] and a1) else "velocity"
            else:
                out[fl, rx] = "attitude" if (c["B_pass"] and a1 and a2[fl, rx]) else "off"
    return out


if __name__ == "__main__":
    for what in sys.argv[1:] or [*first.RECEIVERS, "clean", "targeting"]:
        if what == "clean":
            cases = first.run_clean(CLEAN_SEEDS, _run, ("off", "attitude"), "A1")
        elif what == "targeting":
            cases = onset.run_targeting(onset.TARGETING_SEEDS, _run, "attitude")
        else:
            cases = run_receiver(what)
        write(f"{STEM}-{what}", cases, notes=__doc__.split("\n\n")[0])
