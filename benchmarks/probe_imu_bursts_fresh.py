"""Probe (trust; beside issue 20's ledger): the IMU burst repair again, its offset fitted, on
fresh seeds.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why:
``probe_imu_bursts`` (seeds 7481-7500) found every burst and kept every estimator at its clean
answer, but three 5 rad/s gyro bursts in ``fighter_turns`` were repaired with errors of 12, 22
and 57 noise sigmas (its limit 5), so the repair was reverted. Cause: the offset was the mean of
the two edge jumps, and each jump carries the airframe's own body-rate change across its sample
(a roll's onset: many gyro noise sigmas in 10 ms). Now each edge's step is fitted with a line
through the ``HALF_WINDOW_SAMPLES`` samples beside it on either side (offset, slope, step;
``imu_spikes._step``), so the airframe's change is the line's. Development: on the tuning seeds
1001-1005 (480 bursts of B's kinds) every burst found exactly, the largest error 3.0 sigmas
(median 0.69, 99th percentile 2.49), every edge case left alone; the three failing bursts of the
spent seeds 7483-7485, repaired again, 0.52, 0.83 and 0.66 sigmas.

- code, cases, figures and decision rule: ``probe_imu_bursts``'s, unchanged (A: 60 clean
  missions; B: 480 written bursts in ``fighter_turns`` and the edge cases; C: EKF, ``ekf-paper``,
  batch and iSAM2 on the accelerometer and gyro bursts, with and without the repair; D: the
  other corrupt-record cases' masks), run by its ``run`` on the working tree;
- seeds: 7501-7520 (not used before), none of the tuning seeds;
- the repair stays if all of A, B, C and D hold; otherwise it is reverted. Reported either way.

Outcome (2026-12-24, 9.1 min, calibration 26.0 / 14.3 / 6.3 ms; commit 3f77d43;
``benchmarks/results/probe-imu-bursts-fresh.json``): **every rule held; the repair stays.** A: no
sample repaired on the 60 clean missions (the largest adjacent jump 1.1 % of its threshold). B:
all 480 bursts found exactly, the largest repair error 3.7 noise sigmas, every edge case left
alone. C: with the repair every estimator within 0.026 m of its clean RMS and target on both
bursts (EKF, ``ekf-paper``, batch, iSAM2; every receiver, seeds 7501-7503); without it the
accelerometer burst gave ``ekf-paper`` sgps 64.8-71.8 m RMS (clean 4.4-8.4) and the gyro burst
(1.5 rad/s for 100 ms) gave iSAM2 online 101-420 m RMS on every receiver and the cpgps EKF
49.4-59.5 m, ``ekf-paper`` sgps 76.9-80.6 m. D: the other cases' masks unchanged. (The run wrote
its file under the name ``fighter_turns.json``: the runner's scenario loop shadowed its ``name``
argument, mended after the run; the file was copied to its name with its ``benchmark`` field set,
the figures as written.)

``python -m benchmarks.probe_imu_bursts_fresh`` writes ``benchmarks/results/probe-imu-bursts-fresh.json``.
"""

from __future__ import annotations

from benchmarks import probe_imu_bursts

BASE_COMMIT = "1b0f2ad"
SEEDS = tuple(range(7501, 7521))


def run(quick=False):
    return probe_imu_bursts.run(quick, seeds=SEEDS, name="probe-imu-bursts-fresh", doc=__doc__,
                                base_commit=BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text()[-3000:])
