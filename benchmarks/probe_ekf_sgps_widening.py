"""Probe (trust): the full EKF's widening on sgps, "scaled" against "added-coast", now that its
IMU watch repairs the faults.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: sgps
kept the "scaled" widening (``options.PREDICTION_INFLATION_BY_RECEIVER``; design notes, 2026-12-24
and 25) because "added" traded the full EKF's position RMS for consistency (7.15 -> 8.61 m, NEES
excess 14.8 -> 3.6, tuning seeds, no IMU watch then). Since 2026-12-25 the watch repairs those
faults by replay, and the filter is still far over-confident after a heading burst: a development
look (tuning seed 1002, the gross-error mission, ten gyro-z increments of 8 mrad at 300 s; the watch
off, to see the widening alone) found the position sigma falling from 3.0 / 2.9 / 4.2 m (N / E / D)
to 1.9 / 1.2 / 2.3 m at the widened update of 328 s and to 1.2 / 0.8 / 1.4 m by 334 s, below its
clean value, with the errors 5-16 m; with the watch on, the 3-D sigma stays 2.3-4.0 m for the rest
of the mission (clean 5.8 m) with errors about 10 m. "scaled" widens
position, velocity, attitude and clock by ``D P D``, every correlation coefficient with the
satellites' range-error states kept, so the rows pin a wrong position through them (the same
mechanism found on cpgps with the float ambiguities). Mean position NEES from 310 s 58.9 and 71.3
on the heading bursts of seeds 1002 and 1004. Development look (tuning seeds 1001-1004, the six
faults, 24 runs, the defaults otherwise, the watch on): pooled RMS "scaled" / "added" /
"added-coast" 5.64 / 5.16 / 5.16 m, target 8.38 / 7.84 / 7.84 m, mean NEES 11.8 / 2.9 / 2.9 (the
heading bursts of 1002 / 1004 9.4 -> 7.2 m and 8.7 -> 5.4 m, NEES 58.9 -> 5.4 and 71.3 -> 3.7; one
worse, seed 1001's, 3.9 -> 5.1 m, target 11.6 -> 15.4 m). ``ekf-paper`` equal to the bit in both
(its gate does not fire on these faults); ``ekf-white-bias`` (no watch) worse with "added-coast"
(pooled 7.97 -> 10.2 m, one run 22.0 -> 39.8 m), so the candidate is the full EKF's alone, a
(filter, receiver) entry over the receiver's form. "added-coast" rather than "added": the two
are equal where no widening reaches the cap, and at the cap it leaves the update out instead of
applying a widening that explains nothing (design notes, cpgps).

- code: the working tree; the full EKF (``ekf``) on sgps, ``EkfOptions.prediction_inflation``
  "scaled" (today's sgps form) against "added-coast", every other option the default (the IMU
  watch on, the velocity form), in one process;
- seeds 7709-7716 (not used before), none of the tuning seeds;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, sgps, seeds
  7709-7712: both arms' answers equal to the bit (no widening on a clean mission);
- A2, the targeting study's sgps missions (U-2 700 s, seeds 90001-90100, batches of 25 as the study
  runs them): both arms' answers equal to the bit (else a stored targeting figure would move);
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the six sub-floor faults of
  ``probe_ekf_imu_watch`` from epoch 300, seeds 7709-7716 (48 runs): per run and arm RMS 3-D
  position, mean position NEES from 310 s, final target error, repairs, time;
- decision rule: "added-coast" becomes the full EKF's sgps form (an entry
  ``("ekf", "sgps")`` over ``PREDICTION_INFLATION_BY_RECEIVER``'s) if all hold: B pooled RMS at
  most 1.02 times "scaled"'s plus 0.01 m, pooled target at most 1.05 times plus 0.05 m, mean NEES
  at most 1.05 times, no run's RMS above 1.25 times its "scaled" RMS plus 0.1 m; A1 and A2 equal to
  the bit. Otherwise "scaled" stays. Reported either way.

Outcome (2026-12-25, 10:56-11:00 UTC, two processes on 2 cores, calibration 32.5 ms; code 567136b;
``benchmarks/results/probe-ekf-sgps-widening-*.json``; ``decision()`` True): **adopted**, "added-coast"
is the full EKF's sgps form (``options.PREDICTION_INFLATION_BY_FILTER``). B, 48 faulty runs,
"scaled" / "added-coast": pooled RMS 8.50 / 8.48 m, target 14.62 / 14.62 m, **mean position NEES
11.4 / 6.8**; nine runs differ, none past its bound (the largest ratio to it 0.97); by fault, the
heading bursts 10.37 / 10.77 m with NEES 20.9 / 6.5 (seed 7710 5.78 -> 2.56 m, seed 7711 25.5 -> 27.0
m, NEES 73 -> 31), the 1 m/s steps 13.17 / 12.77 m, NEES 30.9 / 17.8, the other four faults equal to
the bit. A1: 8 clean missions equal to the bit; A2: the targeting study's 100 sgps missions equal to
the bit, so no stored figure moves. Still far off after it, either form (not this change's): the
1 m/s step of seed 7713 (31.7 m, NEES 106) and the heading burst of seed 7711 (27 m, NEES 31).

``python -m benchmarks.probe_ekf_sgps_widening [B | clean | targeting]`` writes
``benchmarks/results/probe-ekf-sgps-widening-{B,clean,targeting}.json``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

from benchmarks import probe_ekf_imu_onset as onset
from benchmarks.harness import write
from benchmarks.probe_ekf_fault_inflation import _equal

BASE_COMMIT = "1d6893a"
SEEDS = tuple(range(7709, 7717))
CLEAN_SEEDS = SEEDS[:4]
ARMS = ("scaled", "added-coast")
STEM = "probe-ekf-sgps-widening"
ROOT = Path(__file__).resolve().parents[1]


def _run(missions, flavour, arm):
    """The EKF on ``missions`` (one or a batch) with the arm's widening."""
    from fgsar.estimators import default_options, ekf

    opt = dataclasses.replace(default_options(flavour, "sgps"), prediction_inflation=arm)
    t = time.perf_counter()
    est = ekf.run(missions, opt)
    return est, time.perf_counter() - t


def run_b(quick=False):
    return onset.run_receiver("sgps", quick, SEEDS, _run, ARMS, "added-coast", "scaled", "scaled", ("ekf",))


def run_clean(seeds=CLEAN_SEEDS):
    from benchmarks.probe_ekf_fault_inflation import clean_missions

    cases = []
    for name, rx, missions, _truths in clean_missions(("sgps",), seeds):
        for m, seed in zip(missions, seeds):
            (a, _), (b, dt) = (_run(m, "ekf", arm) for arm in ARMS)
            same = bool(_equal([a], [b]))
            cases.append({"case": f"A1 {name} {rx} ekf seed {seed}", "equal_to_the_bit": same, "seconds": dt, "pass": same})
            print(cases[-1], flush=True)
    return cases


def run_targeting(seeds=onset.TARGETING_SEEDS):
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(700.0)
    ms = [simulate(scen, "sgps", s)[0] for s in seeds]
    same = all(_equal(*(_run(ms[i : i + 25], "ekf", arm)[0] for arm in ARMS)) for i in range(0, len(ms), 25))
    case = {"case": "A2 sgps ekf", "missions": len(ms), "equal_to_the_bit": bool(same), "pass": bool(same)}
    print(case, flush=True)
    return [case]


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """True if "added-coast" is adopted for the full EKF on sgps, by the rule, from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    summary = [c for c in load("B") if c["case"].startswith("summary")][0]
    return bool(summary["B_pass"] and all(c["pass"] for c in load("clean")) and all(c["pass"] for c in load("targeting")))


if __name__ == "__main__":
    for what in sys.argv[1:] or ["B", "clean", "targeting"]:
        cases = {"B": run_b, "clean": run_clean, "targeting": run_targeting}[what]()
        write(f"{STEM}-{what}", cases, notes=__doc__.split("\n\n")[0])
