"""The EKF IMU watch's cost on clean missions (issue 20's cases): the EKF with the watch off and
with it on (its test at each GNSS epoch, the replay's checkpoints), alternated in one process.

Cases: the U-2 scenario cut at 1,200 s, each (filter, receiver) where the watch is on by default
(``IMU_WATCH_SPAN_S_BY_RECEIVER``: the full EKF on sgps and dgps, ``ekf-paper`` on every receiver
since 2026-12-25's ``probe_ekf_imu_attitude``), seed 6000 (issue 20's benchmark seed): one run, and
a batch of 25 runs (seeds 6000-6024; the study's EKF runs a block of missions at once). Per case the median of ``REPEAT`` alternated pairs and the
ratio of the medians (on / off); the clean answers equal to the bit (no repair).

Result (2026-12-25, 09:21-09:24 UTC, code ee94f64, both chains tested in one pass; one process,
the other core idle): a batch of 25 runs on / off 1.10 (sgps 11.96 -> 13.17 s) and 1.06 (dgps
12.94 -> 13.70 s); one run 1.12 (sgps 3.28 -> 3.67 s) and 1.21 (dgps 2.93 -> 3.53 s): the watch's
test is a fixed per-epoch cost of small-array work whatever the number of runs, so a filter of one
run pays it most. Before the one-pass test (2fbc5a7, 09:08-09:12): a batch 1.08-1.11, one run
1.27-1.45 (the VM's spread: the off runs alone moved 2.68 -> 3.28 s between the two). Answers equal
to the bit (no repair on these clean missions).

Rerun (2026-12-25, 11:05-11:13 UTC, code ef4399a, every default-on cell, calibration 28.5 ms; one
process, the other core idle): one run on / off 1.38 (``ekf`` sgps 2.74 -> 3.79 s), 1.28 (``ekf``
dgps), 1.36 / 1.26 / 1.18 (``ekf-paper`` sgps / dgps / cpgps, 2.54-2.87 -> 3.10-3.62 s); a batch of
25 runs 1.21, 0.86, 1.02, 1.01, 1.07: the batches' ratios spread past the effect (the dgps
batch's off median 15.6 s against 13.4 s on), so this run's batch figures say the cost is small,
not how small. Answers equal to the bit.

``python -m benchmarks.bench_ekf_watch`` writes ``benchmarks/results/bench-ekf-watch.json``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

REPEAT = 3
SEED = 6000
BATCH = 25
SPAN_S = 20.0
ROOT = Path(__file__).resolve().parents[1]


def run(repeat=REPEAT):
    from fgsar.estimators import default_options, ekf
    from fgsar.estimators.ekf.options import IMU_WATCH_SPAN_S_BY_RECEIVER
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(1200.0)
    cases = []
    for rx in ("sgps", "dgps", "cpgps"):
        cells = [fl for fl in ("ekf", "ekf-paper") if (fl, rx) in IMU_WATCH_SPAN_S_BY_RECEIVER]
        if not cells:
            continue
        missions = [simulate(scen, rx, SEED + k)[0] for k in range(BATCH)]
        runs = (("one run", missions[0]), (f"a batch of {BATCH} runs", missions))
        for fl, (label, ms) in ((fl, r) for fl in cells for r in runs):
            opts = {arm: dataclasses.replace(default_options(fl, rx), imu_watch_span_s=span)
                    for arm, span in (("off", None), ("on", SPAN_S))}
            times = {arm: [] for arm in opts}
            got = {}
            for _ in range(repeat):
                for arm, opt in opts.items():
                    t = time.perf_counter()
                    got[arm] = ekf.run(ms, opt)
                    times[arm].append(time.perf_counter() - t)
            a, b = (got[arm] if isinstance(got[arm], list) else [got[arm]] for arm in ("off", "on"))
            same = all(np.array_equal(x.position_e_m, y.position_e_m) for x, y in zip(a, b))
            med = {arm: float(np.median(v)) for arm, v in times.items()}
            cases.append({"case": f"{fl} {rx} 1200 s, {label}", "median_s": med["on"], "off_median_s": med["off"],
                          "on_over_off": med["on"] / med["off"], "min_s": min(times["on"]), "max_s": max(times["on"]),
                          "repeat": repeat, "equal_to_the_bit": bool(same)})
            print(cases[-1], flush=True)
    return cases


if __name__ == "__main__":
    write("bench-ekf-watch", run(), notes=__doc__.split("\n\n")[0])
