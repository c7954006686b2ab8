"""Monte Carlo throughput: the three-receiver study on the local process pool with 1 and 2
workers, runs per minute and the scaling efficiency, measured in one run (issue 8); and, in each
repetition, four-estimator runs computed in EKF blocks (``montecarlo.blocks``: a large
study's EKFs run ``EKF_BLOCK_RUNS`` missions at once) on 2 workers, the 300-run study's
projection (issue 20). Then issue
20's acceptance command itself, ``ACCEPTANCE_REPEAT`` times, with where its time went (each
run's estimator times and wall time from its run file, and the report re-rendered), and issue
20's study goals against these figures (``benchmarks.goals``)."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
REPEAT = 2  # passes of each pool size and of the blocked runs (a CHOICE: about 18 minutes on 2 cores, 2026-12-22)
ESTIMATORS = ("ekf", "batch", "isam2", "fixed-lag")  # the four estimators of the 15-minute target
ACCEPTANCE_REPEAT = 2  # a CHOICE: about 2.5 minutes
BLOCK_WORKERS = 2  # the blocked runs' pool: the 300-run study's
#: Issue 20's acceptance command (goal: 18 s on this machine, its report included).
ACCEPTANCE = ("study", str(SCENARIO), "--runs", "2", "--duration", "1200", "--estimators", ",".join(ESTIMATORS),
              "--workers", "2")


def _fgsar(*args):
    """``fgsar ARGS`` in a fresh interpreter, as a user runs it; its wall time (s)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "fgsar", *args], check=True, capture_output=True)
    return time.perf_counter() - t0


def _run_times(out):
    """Per run of a study directory: its wall time and each estimator's compute time (s)."""
    import h5py

    rows = []
    for path in sorted(Path(out, "runs").glob("*/run-*.h5")):
        with h5py.File(path, "r") as f:
            meta = json.loads(f.attrs["meta"])
            rows.append({"receiver": meta["receiver"], "wall_s": meta["wall_s"],
                         "shared_build_s": float(meta.get("shared_build_s", 0.0))}
                        | {name: float(f[name]["compute_time_s"][()]) for name in ESTIMATORS})
    return rows


def acceptance_case(reps=ACCEPTANCE_REPEAT):
    """Issue 20's acceptance command, ``reps`` times: its wall time and where it went."""
    walls, runs, reports = [], [], []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as tmp:
            out = str(Path(tmp, "study"))
            walls.append(_fgsar(*ACCEPTANCE, "--out", out))
            runs += _run_times(out)
            reports.append(_fgsar("report", out))
    per_run = {name: statistics.median(r[name] for r in runs) for name in ESTIMATORS}
    wall = statistics.median(r["wall_s"] for r in runs)
    # iSAM2's and the fixed-lag smoother's times each count the builder they share (compute_run):
    # the rest counts it once
    shared = statistics.median(r["shared_build_s"] for r in runs)
    return {"case": "acceptance command: fgsar " + " ".join(ACCEPTANCE[:1] + ("SCENARIO",) + ACCEPTANCE[2:]),
            "median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls), "repeat": reps,
            "runs": len(runs) // reps,
            "per_run_median_s": {"wall": wall} | per_run | {"shared by isam2 and fixed-lag": shared,
                                                              "simulation and the rest": wall - sum(per_run.values()) + shared},
            "report_rerendered_s": statistics.median(reports),
            "note": "per run: one worker's wall time for one mission (simulate, four estimators, scoring, "
                    "writing); the command's 6 runs go 3 to each of its 2 workers, then the report"}


def _study(out, seeds, duration_s, estimators=ESTIMATORS):
    from fgsar.study import montecarlo

    return montecarlo.Study(scenario=str(SCENARIO), out_dir=str(out), receivers=montecarlo.RECEIVERS,
                            estimators=tuple(estimators), seeds=tuple(seeds), duration_s=duration_s)


def blocked_study(seeds, duration_s, workers, estimators=ESTIMATORS):
    """A study of ``seeds`` (per receiver) with its EKFs in blocks of ``EKF_BLOCK_RUNS``, as a study
    of 16 or more runs a receiver computes them, on ``workers``: ``(runs done, wall time s)``."""
    from analysis.metrics import run_errors
    from fgsar.study import montecarlo

    saved = montecarlo.EKF_BLOCK_FROM_RUNS
    montecarlo.EKF_BLOCK_FROM_RUNS = montecarlo.EKF_BLOCK_RUNS
    try:
        with tempfile.TemporaryDirectory() as tmp:
            st = _study(tmp, seeds, duration_s, estimators)
            t0 = time.perf_counter()
            done, failed = montecarlo.run_study(st, score=run_errors, workers=workers)
            wall = time.perf_counter() - t0
    finally:
        montecarlo.EKF_BLOCK_FROM_RUNS = saved
    if failed:
        raise RuntimeError(f"study benchmark: {len(failed)} blocked runs failed")
    return len(done), wall


def run(quick=False):
    from analysis.metrics import run_errors
    from fgsar.study import montecarlo

    duration_s, per_receiver = (60.0, 1) if quick else (1200.0, 1)  # the analysed window, as the study's default
    reps = 1 if quick else REPEAT
    results = []
    rates = {1: [], 2: []}
    walls = {1: [], 2: []}
    blocked = []
    for rep in range(reps):  # 1 worker, 2 workers, 1 worker, ...: a slow spell falls on both
        for workers in (1, 2):
            n_seeds = per_receiver * workers  # with 2 workers twice the runs, so both pools are full
            with tempfile.TemporaryDirectory() as tmp:
                seed0 = 1000 + 10 * rep
                st = _study(tmp, range(seed0, seed0 + n_seeds), duration_s)
                t0 = time.perf_counter()
                done, failed = montecarlo.run_study(st, score=run_errors, workers=workers)
                wall = time.perf_counter() - t0
            if failed:
                raise RuntimeError(f"study benchmark: {len(failed)} runs failed")
            walls[workers].append(wall)
            rates[workers].append(len(done) / wall * 60.0)
        # Two blocks of EKF_BLOCK_RUNS runs per receiver on BLOCK_WORKERS workers, every
        # repetition, as a study of 16 or more runs a receiver computes them (a single pass ran
        # at 0.89 of the run-by-run rate on 2026-12-20 where the paired probe measured the EKF
        # blocks 0.375 of the time, probe-ekf-blocks.json: one pass is noise). On 2 workers, not
        # on 1 times an efficiency: on 2026-12-20 the 1-worker rate times a 2-worker efficiency of
        # 1.03 projected 33.6 min; on 2026-12-22 2 workers measured 49.8 (probe-study-subsets.json),
        # partly a slower machine, partly blocks that gained less on 2 workers (1.21, against 1.39).
        n_seeds = (1 if quick else 2) * montecarlo.EKF_BLOCK_RUNS
        blocked.append(blocked_study(range(2000 + 10 * rep, 2000 + 10 * rep + n_seeds), duration_s, BLOCK_WORKERS))
    for workers in (1, 2):
        n_runs = 3 * per_receiver * workers
        results.append({"case": f"{n_runs} runs ({', '.join(ESTIMATORS)}; sgps, dgps, cpgps; {duration_s:.0f} s), "
                                f"{workers} worker(s)", "median_s": statistics.median(walls[workers]),
                        "min_s": min(walls[workers]), "max_s": max(walls[workers]), "repeat": reps,
                        "runs_per_minute": statistics.median(rates[workers]),
                        "runs_per_minute_each": rates[workers]})
    n_blk = blocked[0][0]
    walls_blk = [w for _, w in blocked]
    rates_blk = [n / w * 60.0 for n, w in blocked]
    rate_blk = statistics.median(rates_blk)
    results.append({"case": f"{n_blk} runs ({', '.join(ESTIMATORS)}; sgps, dgps, cpgps; {duration_s:.0f} s), "
                            f"EKFs in blocks of {montecarlo.EKF_BLOCK_RUNS}, {BLOCK_WORKERS} workers",
                    "median_s": statistics.median(walls_blk),
                    "min_s": min(walls_blk), "max_s": max(walls_blk), "repeat": len(blocked),
                    "runs_per_minute": rate_blk, "runs_per_minute_each": rates_blk,
                    "over_run_by_run_2_workers": rate_blk / statistics.median(rates[2])})
    eff = [r2 / r1 / 2.0 for r1, r2 in zip(rates[1], rates[2])]  # paired per repetition
    results.append({"case": "scaling efficiency, 2 workers over 1 (rate ratio / 2)", "median_s": float("nan"),
                    "min_s": float("nan"), "max_s": float("nan"), "efficiency": statistics.median(eff),
                    "efficiency_each": eff})
    # The target: a 100-run, three-receiver, four-estimator study (100 runs per receiver,
    # 300 in all) under 15 minutes on 2 cores; projected from the 2-worker rate.
    results.append({"case": f"projected 300-run study ({duration_s:.0f} s missions, 2 workers), minutes",
                    "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                    "projected_minutes": 300.0 / statistics.median(rates[2])})
    # The 300-run study computes its EKFs in blocks: the blocked rate on 2 workers.
    results.append({"case": f"projected 300-run study with EKF blocks ({duration_s:.0f} s missions, 2 workers), minutes",
                    "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                    "projected_minutes": 300.0 / rate_blk})
    if not quick:
        from benchmarks.goals import assess_study

        results.append(acceptance_case())
        results.append({"case": "issue 20's study goals, on this run", "median_s": float("nan"), "min_s": float("nan"),
                        "max_s": float("nan"), "goals": assess_study(results)})
    return write("study", results, f"Seeds from 1000 (10 apart per repetition); {reps} repetition(s), 1 and 2 "
                 "workers alternating; with 2 workers twice the runs, so both pools are full.")
