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
