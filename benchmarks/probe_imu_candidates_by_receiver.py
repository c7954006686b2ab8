"""Probe (trust): the batch's IMU screen with five candidate intervals, judged per receiver.

Pre-registered: this protocol was committed before its runs, and before the change it measures
(BASE_COMMIT is the protocol's parent). Why: ``benchmarks/probe_batch_imu_candidates.py``
(seeds 7656-7659, 2026-12-25) judged ``GraphOptions.imu_fault_candidates`` 5 against 1 for every
receiver at once; its rule held on sgps (pooled RMS after five sub-floor bursts 12.73 -> 12.17 m,
mean NEES 20.3 -> 18.1) and dgps (2.27 -> 0.58 m, NEES 51.9 -> 1.65) and missed on cpgps (mean
NEES 2.32 -> 3.48 against 1.05 times; one accelerometer burst's run 4.2 -> 18.9). A development
look since (tuning seeds 1001-1004, cpgps, the accelerometer bursts; not pre-registered): the
burst's first increment falls in the interval before the faulty one, and on seed 1003 the two
intervals' totals are near a tie, so 5 kept 300 where 1 kept 301 (RMS 0.391 -> 0.476 m, NEES
1.31 -> 6.57). Choosing a per-receiver default on the seeds that showed the split would be
choosing on the answer, so it is judged again here on fresh seeds, per receiver, with the
earlier probe's rule unchanged.

- code: the working tree; the batch with ``imu_fault_candidates`` 1 against 5, started from the
  default EKF; the change this protocol measures lets the option be "by-receiver" (a map in
  ``fgsar.estimators.graph.options``, every receiver 1 until this outcome);
- receivers sgps, dgps, cpgps; seeds 7661-7666 (not used before), none of the tuning seeds;
- A1, clean, the gross-error mission (U-2 600 s, SAR thinned by 5), each receiver and seed: the two
  arms' answers equal to the bit;
- A2, clean, the targeting study's missions (U-2 700 s, seeds 90001-90100, every receiver; the
  stored ``targeting-graph.json``): the batch with today's default, the screen's firings counted
  (the candidates are tried only where it fires, so where it fires on none no stored figure can
  move); reported, and a receiver whose screen fires on any of them is not changed by this probe
  (its stored figures would need the targeting rerun first);
- B, the five sub-floor bursts (gyro x / y / z ten increments +0.008 rad, accelerometer-x twenty
  +0.25 m/s, accelerometer-x ten +0.2 m/s) from epoch 300 of the gross-error mission: per run RMS
  3-D position, mean position NEES from 310 s, final target error, batch time;
- decision rule, per receiver (the earlier probe's, unchanged): 5 becomes that receiver's default
  if all hold: A1 equal to the bit; A2 no firing; B over its 30 faulty runs, pooled position RMS at
  most 1.02 times 1's plus 0.01 m, pooled target RMS at most 1.05 times plus 0.05 m, the mean of
  the runs' NEES at most 1.05 times; and no faulty run's RMS above 1.25 times its 1 RMS plus
  0.1 m. Otherwise 1 stays for that receiver. The batch's time on faulty runs reported.

Outcome (2026-12-25, 35 min on 2 cores beside development runs, calibration 26.7-49.3 / 15.2-29.3 /
6.4-15.8 ms; run from a1d2317, the protocol's commit: the change 730d600 adds the "by-receiver"
value only, and the arms name their counts; ``benchmarks/results/probe-imu-candidates-by-receiver-*.json``):
**every rule held for every receiver; 5 is every receiver's default**
(``IMU_FAULT_CANDIDATES_BY_RECEIVER``). A1: every clean run equal to the bit. A2: the screen fired
on none of the 300 targeting missions (no stored figure moves; no targeting rerun). B, pooled over
30 faulty runs, 1 / 5: **sgps RMS 12.71 / 12.15 m**, target 50.07 / 49.95 m, mean NEES 16.72 /
15.26 (the pitch bursts 7.8-18.9 -> 3.8-15.5 m); **dgps 2.35 / 1.03 m**, target 5.76 / 5.77 m,
**mean NEES 51.2 / 3.79** (every pitch burst 4.75-5.03 -> 0.50-1.40 m, NEES 236-248 -> 1.6-5.8);
**cpgps 0.684 / 0.604 m**, target 5.358 / 5.398 m (bound 5.68), mean NEES 2.506 / 2.554 (bound
2.63). Largest run ratio 5 / 1: 1.01 sgps, 1.14 dgps, 1.29 cpgps (0.219 -> 0.282 m, inside 1.25 x
+ 0.1 m). Faulty-run time, median 1 / 5: 4.4 / 13.6 s sgps, 4.4 / 11.6 s dgps, 5.6 / 15.9 s cpgps.
So on these fresh seeds cpgps held what it missed on seeds 7656-7659 (mean NEES 2.32 -> 3.48 there,
one accelerometer run 4.2 -> 18.9). Correction to the Why above: the burst does not reach into the
interval before the faulty one (the graph's interval k takes the IMU samples from epoch k-1's up to,
not including, epoch k's, and the burst starts at epoch 300's sample, so it lies wholly in 301);
that five candidates kept 300 on seed 1003 is a near tie of the two totals whose cause is not
established. Over both probes' 50 cpgps faulty runs (descriptive, not a rule): pooled RMS 0.630 /
0.535 m, mean NEES 2.43 / 2.92 (3 is consistent).

``python -m benchmarks.probe_imu_candidates_by_receiver [RECEIVER ...]`` writes
``benchmarks/results/probe-imu-candidates-by-receiver-RECEIVER.json``;
``python -m benchmarks.probe_imu_candidates_by_receiver clean`` writes
``benchmarks/results/probe-imu-candidates-by-receiver-clean.json`` (A2).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from benchmarks.harness import write
from benchmarks.probe_batch_imu_candidates import last_passes, run_receiver

BASE_COMMIT = "d1414a7"
SEEDS = tuple(range(7661, 7667))
CLEAN_SEEDS = tuple(range(90001, 90101))
CLEAN_DURATION_S = 700.0
RECEIVERS = ("sgps", "dgps", "cpgps")
ROOT = Path(__file__).resolve().parents[1]


def screened_clean_missions(seeds, record, options=None):
    """The batch on the targeting study's clean missions (U-2 700 s) of ``seeds``, every receiver,
    its IMU screen (``batch._imu_fault``) wrapped: ``record(batch module, mg, values, its verdict)``
    at each call. ``options(receiver)``: the batch's options (None: its defaults). Yields
    ``(receiver, seed, [what record returned, per screen])``."""
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    batch = importlib.import_module("fgsar.estimators.graph.batch")
    seen, base = [], batch._imu_fault

    def wrapped(mg, values, opt):
        out = base(mg, values, opt)
        seen.append(record(batch, mg, values, out))
        return out

    batch._imu_fault = wrapped
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(CLEAN_DURATION_S)
    try:
        for rx in RECEIVERS:
            for s in seeds:
                seen.clear()
                estimate(simulate(scen, rx, s)[0], "batch", None if options is None else options(rx))
                yield rx, s, list(seen)
    finally:
        batch._imu_fault = base


def run_clean(seeds=CLEAN_SEEDS):
    """A2: per receiver, on how many of the targeting study's missions the batch's IMU screen fires."""
    runs = {rx: [] for rx in RECEIVERS}
    for rx, s, got in screened_clean_missions(seeds, lambda batch, mg, values, out: None if out is None else out[0]):
        fired = [k for k in got if k is not None]
        runs[rx].append({"seed": s, "firings": len(fired), "intervals": fired})
    cases = []
    for rx in RECEIVERS:
        n = sum(r["firings"] > 0 for r in runs[rx])
        cases.append({"case": f"A2 {rx}", "missions": len(runs[rx]), "missions_where_it_fired": n,
                      "fired": [r for r in runs[rx] if r["firings"]], "pass": n == 0})
        print(cases[-1]["case"], n, flush=True)
    return cases


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """{receiver: pass} from every file (A1 and B per receiver, A2 from the clean file)."""
    return last_passes(results_dir, "probe-imu-candidates-by-receiver", RECEIVERS, clean=True)


if __name__ == "__main__":
    args = sys.argv[1:] or [*RECEIVERS, "clean"]
    for what in args:
        if what == "clean":
            write("probe-imu-candidates-by-receiver-clean", run_clean(), notes=__doc__.split("\n\n")[0])
        else:
            write(f"probe-imu-candidates-by-receiver-{what}", run_receiver(what, seeds=SEEDS),
                  notes=__doc__.split("\n\n")[0])
