"""The EKF IMU watch's cost on clean missions (issue 20's cases): the EKF with the watch off and
with it on (its test at each GNSS epoch, the replay's checkpoints), alternated in one process.

Cases: the U-2 scenario cut at 1,200 s, sgps and dgps (where the watch is on by default), seed
6000 (issue 20's benchmark seed): one run, and a batch of 25 runs (seeds 6000-6024; the study's
EKF runs a block of missions at once). Per case the median of ``REPEAT`` alternated pairs and the
ratio of the medians (on / off); the clean answers equal to the bit (no repair).

Result (2026-12-25, 09:08-09:12 UTC, code 2fbc5a7; one process, the
other core idle): a batch of 25 runs on / off 1.11 (sgps 10.39 -> 11.57 s) and 1.08 (dgps 11.59 ->
12.51 s); one run 1.45 (sgps 2.68 -> 3.87 s) and 1.27 (dgps 2.68 -> 3.40 s): the watch's test is
about 0.5-1 ms an epoch of small-array work whatever the number of runs (a profile of one sgps run:
its observe 13 % of the filter's time), so a filter of one run pays it most; answers equal to the
bit (no repair on these clean missions).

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
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(1200.0)
    cases = []
    for rx in ("sgps", "dgps"):
        missions = [simulate(scen, rx, SEED + k)[0] for k in range(BATCH)]
        for label, ms in (("one run", missions[0]), (f"a batch of {BATCH} runs", missions)):
            opts = {arm: dataclasses.replace(default_options("ekf", rx), imu_watch_span_s=span)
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
            cases.append({"case": f"ekf {rx} 1200 s, {label}", "median_s": med["on"], "off_median_s": med["off"],
                          "on_over_off": med["on"] / med["off"], "min_s": min(times["on"]), "max_s": max(times["on"]),
                          "repeat": repeat, "equal_to_the_bit": bool(same)})
            print(cases[-1], flush=True)
    return cases


if __name__ == "__main__":
    write("bench-ekf-watch", run(), notes=__doc__.split("\n\n")[0])
