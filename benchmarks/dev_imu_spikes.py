"""The IMU spike repair on clean missions: does it touch a good sample? (a development check, 2026-12-24).

One accelerometer increment +1 m/s (100 m/s^2 over its 10 ms) put the targets of the EKF, the
batch smoother and iSAM2 118-159 m off, and +5 m/s iSAM2's 714 m off; the batch's IMU-interval
screen caught +2 m/s and above, the online estimators nothing. Every estimator now repairs, before
it integrates them, the increments farther than a physical floor (4 g, 1 rad/s) or 20 noise sigmas
from the median of the 9 samples around them (``fgsar.models.imu_spikes``), with the gate.

Committed before its run. Missions: the default U-2 scenario (whole, 3,700 s), the fighter
targeting scenario and the fighter-turns scenario, seeds 7331-7380 (fresh; 50 per scenario, 150
missions), sgps (the IMU stream is the same whatever the receiver). Figures per scenario: samples
tested, samples repaired by ``imu_spikes.repaired`` (its own test) and the largest deviation from
the 9-sample median over its threshold, per sensor, computed independently here with
``scipy.ndimage.median_filter``. Reading, fixed before the runs: fit for the default if no sample
of any clean mission is repaired. What this cannot show: the simulator's IMU is smoother than a
real airframe's (no vibration), so the floor's margin against a real IMU's transients is the
CHOICE argued in ``imu_spikes``, not a measurement. ``python -m benchmarks.dev_imu_spikes`` writes
``benchmarks/results/dev-imu-spikes.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("u2_racetrack.toml", "fighter_targeting.toml", "fighter_turns.toml")
SEEDS = range(7331, 7381)


def largest_ratio(m):
    """(gyro, accelerometer): the largest |rate - 9-sample median| over its threshold."""
    from scipy.ndimage import median_filter

    from fgsar.models import imu_spikes

    dt = np.diff(m.imu.time_s)[:, None]
    limits = imu_spikes.thresholds(m.spec, float(np.median(dt)))
    out = []
    for inc, limit in zip((m.imu.dtheta_b_rad, m.imu.dv_b_mps), limits):
        rate = inc / dt
        med = median_filter(rate, size=(2 * imu_spikes.HALF_WINDOW_SAMPLES + 1, 1), mode="nearest")
        out.append(float(np.abs(rate - med).max() / limit))
    return out


def main():
    from fgsar.models import imu_spikes
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    t_start = time.perf_counter()
    cases, summary = [], []
    for name in SCENARIOS:
        scen = load_scenario(REPO / "scenarios" / name)
        rows = []
        for seed in SEEDS:
            m, _, _ = simulate(scen, "sgps", seed)
            _, _, mask = imu_spikes.repaired(m.imu.time_s, m.imu.dtheta_b_rad, m.imu.dv_b_mps, m.spec)
            gyro, accel = largest_ratio(m)
            rows.append({"case": f"{name} seed {seed}", "samples": int(mask.size), "repaired": int(mask.sum()),
                         "largest_gyro_deviation_over_threshold": gyro,
                         "largest_accel_deviation_over_threshold": accel})
            print(rows[-1], flush=True)
        cases += rows
        repaired = sum(r["repaired"] for r in rows)
        summary.append({"case": f"{name}: IMU samples repaired on clean missions", "missions": len(rows),
                        "samples": sum(r["samples"] for r in rows), "repaired": repaired,
                        "largest_gyro_deviation_over_threshold": max(r["largest_gyro_deviation_over_threshold"] for r in rows),
                        "largest_accel_deviation_over_threshold": max(r["largest_accel_deviation_over_threshold"] for r in rows),
                        "fit_for_default": repaired == 0})
        print(summary[-1], flush=True)
    summary.append({"case": "wall time", "median_s": round(time.perf_counter() - t_start, 1)})
    print(write("dev-imu-spikes", summary + cases, __doc__))


if __name__ == "__main__":
    main()
