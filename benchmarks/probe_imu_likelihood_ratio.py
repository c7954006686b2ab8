"""Probe (trust): the batch's second IMU screen, a likelihood-ratio test for a fault its solution
spread under the first screen's gate.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why
(development look, 2026-12-25, tuning seeds 1001-1003, sgps, the gross-error mission): after ten
accelerometer-x increments +0.2 m/s at 300 s (a 2 m/s step over 0.1 s, under the spike repair's
floors) the batch is 22-25 m RMS with mean position NEES 43-69 and its target 91-106 m off (clean
2.9-5.1 m, 6-10 m), because its IMU screen (``batch._imu_fault``) never fires: the IMU factors'
noise is conservative, the solution spreads the step along the trajectory, and the largest
interval chi-square is 15 (the faulty interval, 301) under the gate's 46 for 9 rows; on 36 clean
missions (600-700 s, seeds 1001-1006, every receiver) the largest is at most 0.27. Leaving the
faulty interval out lowers twice the total error by about 6,000. The change
(``GraphOptions.imu_fault_likelihood_ratio``): where no interval passes the gate but one's
chi-square passes ``batch.IMU_LIKELIHOOD_RATIO_TRIGGER_CHI2`` (1.0), the five largest are each
left out and solved again, and the one with the least total error is left out when twice the
fall of the total error (the generalized likelihood ratio of a fault there) is beyond the gate
for 9 rows. Prototype on seed 1003: 22.19 -> 3.01 m, NEES 43.0 -> 1.0, target 106 -> 8.2 m.

- code: the working tree after the change, the batch with its defaults at the run's commit (the
  IMU candidate count as ``probe_imu_candidates_by_receiver`` decided), the option off against on,
  started from the default EKF;
- receivers sgps, dgps, cpgps; seeds 7667-7676 (not used before), none of the tuning seeds;
- A1, clean, the gross-error mission (U-2 600 s, SAR thinned by 5), each receiver and seed: the
  two arms' answers equal to the bit;
- A2, clean, the targeting study's missions (U-2 700 s, seeds 90001-90100, every receiver; the
  stored ``targeting-graph.json``): the batch with the option off, the largest interval
  chi-square at each of its screens recorded; a receiver with any mission past the trigger is
  not changed by this probe (its stored figures would need the targeting rerun first);
- B, six sub-floor bursts from epoch 300 of the gross-error mission: the five of the earlier
  probes (gyro x / y / z ten increments +0.008 rad, accelerometer-x twenty +0.25 m/s,
  accelerometer-x ten +0.2 m/s) and accelerometer-x ten +0.1 m/s (a 1 m/s step): per run RMS 3-D
  position, mean position NEES from 310 s, final target error, batch time;
- decision rule, per receiver (the candidates probes' rule): the option becomes that receiver's
  default (``IMU_LIKELIHOOD_RATIO_BY_RECEIVER``) if all hold: A1 equal to the bit; A2 no mission
  past the trigger; B over its 60 faulty runs, pooled position RMS on at most 1.02 times off plus
  0.01 m, pooled target RMS at most 1.05 times plus 0.05 m, the mean of the runs' NEES at most
  1.05 times; and no faulty run's RMS on above 1.25 times its off RMS plus 0.1 m. Otherwise it
  stays off for that receiver. The batch's time on faulty runs reported.

Outcome (2026-12-25, 62 min on 2 cores, three processes at times beside development runs,
calibration 32.6-54.6 / 19.9-28.4 / 6.7-14.3 ms: slow hours; code c42761b, the candidates' outcome;
``benchmarks/results/probe-imu-likelihood-ratio-*.json``): **every rule held for every receiver; the
second screen is on by default for every receiver** (``IMU_LIKELIHOOD_RATIO_BY_RECEIVER``). A1:
every clean run equal to the bit. A2: the largest interval chi-square on the 300 targeting missions
was 0.23 sgps, 0.19 dgps, 0.36 cpgps (medians 0.03 / 0.04 / 0.13), none past the trigger: no stored
figure moves, no targeting rerun. B, pooled over 60 faulty runs, off / on: **sgps RMS 11.54 / 5.34 m,
target 48.8 / 8.7 m, mean NEES 13.9 / 3.4** (the 2 m/s step: 20.5-24.4 -> 2.1-9.8 m, targets 90-126 ->
2.6-16 m; the 1 m/s step: 10.7-14.1 -> 2.6-10.2 m; the other four bursts unchanged, 2.0-11.7 m
either way); **dgps 2.02 / 0.72 m, target 14.7 / 5.7 m, mean NEES 26.9 / 2.3** (the 1 m/s
step: 4.4-5.1 m, NEES 140-163, targets 29-39 m -> 0.39-0.98 m, NEES 0.8-4.1, 1.2-9.1 m; the 2 m/s
step is caught by the first screen there); **cpgps equal, no run changed** (why the second screen
finds nothing more there was not examined; the rule held as equal). No run worse (largest ratio on /
off 1.0). Faulty-run time, median off / on: 9.2 / 9.9 s sgps, 15.6 / 16.4 s dgps, 16.9 / 16.6 s
cpgps (the runs it changes: 2.1-4.7 s -> 8.7-15.7 s). Not covered: the sgps pitch bursts (2.4-11.7
m here with the first screen's five candidates; clean figures of these seeds not run) and one 1 m/s
step on sgps (seed 7676, 11.3 -> 10.2 m, NEES 9.7 both).

``python -m benchmarks.probe_imu_likelihood_ratio [RECEIVER ... | clean]`` writes
``benchmarks/results/probe-imu-likelihood-ratio-{RECEIVER,clean}.json``.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_batch_imu_candidates import compare_arms, last_passes
from benchmarks.probe_ekf_fault_inflation import _burst
from benchmarks.probe_imu_candidates_by_receiver import screened_clean_missions

BASE_COMMIT = "730d600"
SEEDS = tuple(range(7667, 7677))
CLEAN_SEEDS = tuple(range(90001, 90101))
CLEAN_DURATION_S = 700.0
RECEIVERS = ("sgps", "dgps", "cpgps")
ARMS = (False, True)
ROOT = Path(__file__).resolve().parents[1]


def run_receiver(rx, quick=False, seeds=SEEDS):
    extra = lambda missions: {"B3 accel +0.1 m/s x10": [_burst(m, 0.1) for m in missions]}  # noqa: E731
    return compare_arms(rx, seeds[:1] if quick else seeds, "imu_fault_likelihood_ratio", ARMS, ("off", "on"),
                        a_case="A1", extra_faults=extra, rejected=True)


def run_clean(seeds=CLEAN_SEEDS):
    """A2: per receiver, the largest IMU-interval chi-square at the batch's screens (option off)."""
    from fgsar.estimators import default_options

    batch = importlib.import_module("fgsar.estimators.graph.batch")

    def largest(batch, mg, values, out):
        chi2 = batch._imu_chi2(mg, values)
        return float(chi2.max()) if chi2.size else 0.0

    options = lambda rx: dataclasses.replace(default_options("batch", rx), imu_fault_likelihood_ratio=False)  # noqa: E731
    got = {rx: [] for rx in RECEIVERS}
    for rx, s, seen in screened_clean_missions(seeds, largest, options):
        got[rx].append((s, max(seen)))
    cases = []
    for rx in RECEIVERS:
        past = [s for s, x in got[rx] if x > batch.IMU_LIKELIHOOD_RATIO_TRIGGER_CHI2]
        big = [x for _, x in got[rx]]
        cases.append({"case": f"A2 {rx}", "missions": len(big), "largest_chi2": float(max(big)),
                      "median_of_largest_chi2": float(np.median(big)), "past_the_trigger": past, "pass": not past})
        print(cases[-1]["case"], cases[-1]["largest_chi2"], past, flush=True)
    return cases


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """{receiver: pass} from every file (A1 and B per receiver, A2 from the clean file)."""
    return last_passes(results_dir, "probe-imu-likelihood-ratio", RECEIVERS, clean=True)


if __name__ == "__main__":
    for what in sys.argv[1:] or [*RECEIVERS, "clean"]:
        runner = run_clean if what == "clean" else (lambda w=what: run_receiver(w))
        write(f"probe-imu-likelihood-ratio-{what}", runner(), notes=__doc__.split("\n\n")[0])
