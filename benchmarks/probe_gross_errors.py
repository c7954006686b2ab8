"""Gross-error probe (issue 21): one corrupt record in a 600 s Mission, every estimator with its
default options; RMS and max 3-D position error (m), rejections, chi2/dof, one line per case.

``python -m benchmarks.probe_gross_errors [RECEIVER [SEED [ESTIMATORS]]]`` (default sgps, seed
1001, a tuning seed, not an evaluation seed; ekf,batch,isam2). The figures of 2026-12-16 are in
docs/design-notes.md; the suite's acceptance test is tests/test_faults.py (seed 41, 200 s).
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CASES = ("clean", "pseudorange +1e6 m", "satellite position sign-flipped", "10 epochs of one channel +1e4 m",
         "baro +5,000 m")
EPOCH = 300  # the corrupt record's epoch
#: One SAR sample of a collection corrupt (added 2026-12-24: the graph estimators had no SAR screen,
#: and one such sample in 1,202 moved the batch's target by 35 / 106 m with a 3.4 m sigma).
SAR_CASES = ("SAR range +1 km", "SAR range rate +50 m/s")
#: Added later on 2026-12-24: one IMU accelerometer increment +5 m/s (500 m/s^2 over its 10 ms) at
#: the epoch, and a receiver clock jump of 1 ms (every pseudorange, and carrier phase, +299,792.458 m
#: from the epoch on): each made the estimators cascade before that day's changes (docs/design-notes.md).
#: Later still: the IMU spike repair (``imu_spikes``) takes the +5 m/s increment out before any
#: estimator sees it; ten increments +0.5 m/s each (a burst, 100 ms: the median moves with it, no
#: spike) still reach the screens behind it.
#: Since the burst repair (``imu_spikes._bursts``, ``probe_imu_bursts``) that burst is repaired
#: before any estimator sees it too; ``IMU burst +0.25 m/s x20`` (2.5 g for 200 ms, under the
#: repair's 4 g floor: the same 5 m/s step) is the one that reaches the screens (not in the lists
#: below, whose figures predate it).
#: And a step of one satellite's pseudoranges, +30 m from the epoch on (under the graph's code
#: screen; a satellite clock jump or a tracking fault): the range-error jump tests.
#: And the baro +20 m from the epoch on (under the baro screen): the baro jump tests.
PREDICTION_CASES = ("IMU increment +5 m/s", "IMU burst +0.5 m/s x10", "receiver clock +1 ms",
                    "one satellite +30 m from the epoch on", "baro +20 m from the epoch on")


def corrupt(mission, kind, k=EPOCH):
    m = copy.deepcopy(mission)
    g = m.gnss
    j = int(np.flatnonzero(g.sv_id[k] > 0)[0])
    if kind == "pseudorange +1e6 m":
        g.rover.pseudorange_m[k, j] += 1e6
    elif kind == "satellite position sign-flipped":
        g.rover.sv_position_e_m[k, j] *= -1.0
    elif kind == "10 epochs of one channel +1e4 m":
        g.rover.pseudorange_m[k : k + 10, j] += 1e4
    elif kind == "baro +5,000 m":
        m.baro.altitude_m[int(np.searchsorted(m.baro.time_s, g.time_s[k]))] += 5000.0
    elif kind == "IMU increment +5 m/s":
        m.imu.dv_b_mps[int(np.searchsorted(m.imu.time_s, g.time_s[k])), 0] += 5.0
    elif kind == "IMU burst +0.5 m/s x10":
        i = int(np.searchsorted(m.imu.time_s, g.time_s[k]))
        m.imu.dv_b_mps[i : i + 10, 0] += 0.5
    elif kind == "IMU burst +0.25 m/s x20":
        i = int(np.searchsorted(m.imu.time_s, g.time_s[k]))
        m.imu.dv_b_mps[i : i + 20, 0] += 0.25
    elif kind == "one satellite +30 m from the epoch on":
        g.rover.pseudorange_m[(g.sv_id == g.sv_id[k, j]) & (np.arange(g.time_s.size) >= k)[:, None]] += 30.0
    elif kind == "baro +20 m from the epoch on":
        m.baro.altitude_m[m.baro.time_s >= g.time_s[k]] += 20.0
    elif kind == "receiver clock +1 ms":
        later = (np.arange(g.time_s.size) >= k)[:, None] & (g.sv_id > 0)
        g.rover.pseudorange_m[later] += 299_792.458
        if g.rover.carrier_phase_m is not None:
            g.rover.carrier_phase_m[later] += 299_792.458
    elif kind in SAR_CASES:  # the first SAR sample at or after epoch k's time (its collection's first if none)
        i = min(int(np.searchsorted(m.sar.time_s, g.time_s[k])), m.sar.time_s.size - 1)
        if kind == "SAR range +1 km":
            m.sar.range_m[i] += 1000.0
        else:
            m.sar.range_rate_mps[i] += 50.0
    else:
        raise ValueError(f"unknown case {kind!r}")
    return m


def main(argv):
    from analysis.metrics import run_errors
    from fgsar.estimators import ekf, graph
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    receiver = argv[0] if argv else "sgps"
    seed = int(argv[1]) if len(argv) > 1 else 1001
    names = argv[2].split(",") if len(argv) > 2 else ["ekf", "batch", "isam2"]
    scen = load_scenario(REPO / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    clean, truth, _ = simulate(scen, receiver, seed)
    for kind in CASES + SAR_CASES + PREDICTION_CASES:
        m = clean if kind == "clean" else corrupt(clean, kind)
        e = ekf.run(m)
        row = [kind]
        for name in names:
            t0 = time.perf_counter()
            est = e if name == "ekf" else graph.batch(m, init=e) if name == "batch" else graph.isam2(m)[0]
            d = np.linalg.norm(run_errors(est, truth).position_n_m, axis=1)
            row.append(f"{name} rms {np.sqrt(np.mean(d**2)):.2f} max {d.max():.1f} rejected {est.rejected_measurements} "
                       f"({est.rejected_by_kind}) "
                       f"chi2/dof {est.chi2_per_dof:.2f} ({time.perf_counter() - t0:.0f} s)")
        print(" | ".join(row), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
