"""Monte Carlo throughput: the three-receiver study on the local process pool with 1 and 2
workers, runs per minute and the scaling efficiency, measured in one run (issue 8)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
ESTIMATORS = ("ekf", "batch", "isam2", "fixed-lag")  # the four estimators of the 15-minute target


def _study(out, seeds, duration_s):
    from fgsar import montecarlo

    return montecarlo.Study(scenario=str(SCENARIO), out_dir=str(out), receivers=montecarlo.RECEIVERS,
                            estimators=ESTIMATORS, seeds=tuple(seeds), duration_s=duration_s)


def run(quick=False):
    from fgsar import montecarlo

    duration_s, per_receiver = (60.0, 1) if quick else (1200.0, 1)  # the analysed window, as the study's default
    results = []
    rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            st = _study(tmp, range(1000, 1000 + 2 * per_receiver if workers == 2 else 1000 + per_receiver),
                        duration_s)
            t0 = time.perf_counter()
            done, failed = montecarlo.run_study(st, workers=workers)
            wall = time.perf_counter() - t0
        if failed:
            raise RuntimeError(f"study benchmark: {len(failed)} runs failed")
        rates[workers] = len(done) / wall * 60.0
        results.append({"case": f"{len(done)} runs ({', '.join(ESTIMATORS)}; sgps, dgps, cpgps; {duration_s:.0f} s), "
                                f"{workers} worker(s)", "median_s": wall, "min_s": wall, "max_s": wall, "repeat": 1,
                        "runs_per_minute": rates[workers]})
    results.append({"case": "scaling efficiency, 2 workers over 1 (rate ratio / 2)", "median_s": float("nan"),
                    "min_s": float("nan"), "max_s": float("nan"), "efficiency": rates[2] / rates[1] / 2.0})
    # The target: a 100-run, three-receiver, four-estimator study (100 runs per receiver,
    # 300 in all) under 15 minutes on 2 cores; projected from the 2-worker rate.
    results.append({"case": f"projected 300-run study ({duration_s:.0f} s missions, 2 workers), minutes",
                    "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                    "projected_minutes": 300.0 / rates[2]})
    return write("study", results, "Seeds from 1000; with 2 workers twice the runs, so both pools are full; "
                 "one repetition (minutes each).")
