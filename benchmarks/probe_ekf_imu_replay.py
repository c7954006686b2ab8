"""Probe (trust): the EKFs' IMU watch with its repair by replay, per flavour and receiver.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: the
watch's first form (``benchmarks/probe_ekf_imu_watch.py``, seeds 7677-7684) widened the
navigation covariance at the finding and missed its rule on sgps for both flavours (the full
EKF's pooled RMS over 48 faulty runs 11.6 -> 17.5 m, one gyro burst 5.9 -> 109 m; ``ekf-paper``
79.8 -> 244 m): by the finding, 5-7 s after the fault, the filter's slow states (the range
errors) had taken the fault's position error in, which a widening of the navigation states does
not undo. The change (``fgsar.estimators.ekf.replay``): checkpoints of the filter's state at each
GNSS epoch, and a failure's run processed again from the checkpoint before the located
intervals, its velocity freed on them (30 m/s added to its covariance at each; the attitude too,
0.1 rad, on a second failure within a span), as the graph makes those intervals' factors again.
Prototype on tuning seeds 1001-1002 (sgps, off / on): the full EKF after the gyro-x burst 3.21 /
6.44 -> 3.33 / 6.42 m with NEES 9 / 24 -> 1.2 / 2.6, after the 5 m/s accelerometer burst 4.91 / 7.37
-> 3.16 / 6.32 m (clean 2.90 / 6.27); ``ekf-paper`` after the gyro bursts 83-140 m -> 16-67 m (clean
8.6 / 11.8), one target 8 -> 311 m; after the accelerometer burst 69 / 66 -> 8.3 / 11.8 m.

- code: the working tree after the change; ``EkfOptions.imu_watch_span_s`` None (off) against
  20.0 (on), every other option the flavour's default, in one process;
- flavours ``ekf`` and ``ekf-paper``; receivers sgps, dgps, cpgps; seeds 7685-7692 (not used
  before), none of the tuning seeds;
- A, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, each receiver,
  seeds 7685-7688: the watch's repairs with it on, the answers of both arms (equal to the bit
  where it made none), the run's time with it on (the checkpoints' cost; reported, not a rule);
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the six sub-floor faults from epoch
  300 of ``probe_ekf_imu_watch`` (gyro x / y / z ten increments +0.008 rad, accelerometer-x twenty
  +0.25 m/s, ten +0.2 m/s, ten +0.1 m/s), seeds 7685-7692: per run RMS 3-D position, mean position
  NEES from 310 s, final target error, the watch's repairs, the run's time;
- decision rule, per flavour and receiver, as ``probe_ekf_imu_watch``'s: the watch is on by
  default for it if all hold: A no repair on any clean mission; B over its 48 faulty runs, pooled
  position RMS on at most 1.02 times off plus 0.01 m, pooled target RMS at most 1.05 times plus
  0.05 m, the mean of the runs' NEES at most 1.05 times; and no faulty run's RMS on above 1.25
  times its off RMS plus 0.1 m. Otherwise it stays off for it (an option). Reported either way.

Outcome (2026-12-25, 08:08-08:25 UTC, two processes on 2 cores, calibration 30.0 ms: a slow
hour; code 6884750, the replay with the tied-onset locator; the first start on e1d54b4 was stopped
before any of its output was read, when a batched-against-alone check found the locator's tie;
``benchmarks/results/probe-ekf-imu-replay-*.json``): **held for the full EKF on sgps and dgps and
for ``ekf-paper`` on dgps; missed for ``ekf-paper`` on sgps and for both flavours on cpgps.** A: 48
clean missions (16 per receiver, both flavours), no repair, every answer equal to the bit. B,
pooled over 48 faulty runs, off / on: **sgps ``ekf`` 27.26 / 5.23 m, target 43.8 / 9.9 m, mean NEES
249 / 5.9** (no run past its bound; the largest ratio to it 0.94); **dgps ``ekf`` 1.68 / 1.52 m,
target 6.91 / 6.98 m (within 1.05), NEES 10.0 / 8.9; dgps ``ekf-paper`` 3.54 / 1.62 m, target 9.74 /
9.45 m, NEES 38.5 / 4.7**. Missed: sgps ``ekf-paper`` 79.3 / 31.0 m, NEES 239 / 21, but its target
52.2 / 59.3 m (past 1.05); cpgps ``ekf`` 0.88 / 1.47 m, NEES 3.8 / 8.9, the pitch bursts 0.64 ->
5.64 m and 1.42 -> 6.04 m (seeds 7685, 7689); cpgps ``ekf-paper`` 2.45 / 2.06 m, target 8.27 / 7.43 m,
NEES 19.6 / 9.3, but one run past its bound (the yaw burst, seed 7685, 2.69 -> 3.90 m). Why the
cpgps pitch bursts (a development look after the runs, tuning seeds 1001-1006): the step locator
fits a velocity step, and a tilt's displacement grows with the time squared, so the best onset
falls late: on seeds 1004 and 1006 it flagged 302-304 and 303-305 for a burst in 301, and the
replay freed the wrong intervals (1004: 0.38 -> 4.85 m). Faulty runs' median time off / on 1.1-1.8
/ 1.6-2.5 s. Default since: ``IMU_WATCH_SPAN_S_BY_RECEIVER`` 20 s for (ekf, sgps), (ekf, dgps),
(ekf-paper, dgps); off for the rest and for ``ekf-white-bias`` (not probed).

``python -m benchmarks.probe_ekf_imu_replay [RECEIVER ... | clean]`` writes
``benchmarks/results/probe-ekf-imu-replay-{RECEIVER,clean}.json``.
"""

from __future__ import annotations

import sys

from benchmarks import probe_ekf_imu_watch as first
from benchmarks.harness import write

BASE_COMMIT = "7c045dd"
SEEDS = tuple(range(7685, 7693))
CLEAN_SEEDS = SEEDS[:4]
STEM = "probe-ekf-imu-replay"


def decision(results_dir=first.ROOT / "benchmarks" / "results"):
    """{(flavour, receiver): on by default} from the stored files."""
    return first.decision(results_dir, STEM)


if __name__ == "__main__":
    for what in sys.argv[1:] or [*first.RECEIVERS, "clean"]:
        cases = first.run_clean(CLEAN_SEEDS) if what == "clean" else first.run_receiver(what, seeds=SEEDS)
        write(f"{STEM}-{what}", cases, notes=__doc__.split("\n\n")[0])
