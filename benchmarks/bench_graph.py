"""Graph estimators: batch smoothing, iSAM2 and fixed-lag against mission length (issues 6, 8).

Each case runs in a fresh process (so its peak resident memory, GTSAM's C++
heap included, is its own): simulate one U-2 mission, run the EKF (the batch
smoother's initial values and the baseline of the ratio), the batch smoother,
iSAM2 (online, then the final smoothed solution) and, up to 1,200 s, the
fixed-lag smoother, ``REPEAT`` times on the same mission. Times are medians over
the repetitions with their range; the per-epoch figures are percentiles over the
mission's epochs, each the median over the repetitions with its range; ratios are
taken within a repetition, then the median.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
SEED = 6000
REPEAT = 3  # repetitions of each case (a CHOICE: the full suite in about 25 minutes on 2 cores)


def _scenario(duration):
    """The U-2 scenario cut at ``duration``; beyond its 3,700 s racetrack, the racetrack flown again."""
    import dataclasses

    from fgsar.scenario import load_scenario

    scen = load_scenario(SCENARIO)
    total = sum(seg.duration_s for seg in scen.segments)
    if duration > total:
        laps = int(np.ceil(duration / total))
        scen = dataclasses.replace(scen, segments=tuple(scen.segments) * laps)
    return scen.truncated(duration)


def _stats(xs):
    xs = [float(x) for x in xs]
    return {"median": float(np.median(xs)), "min": min(xs), "max": max(xs), "times": xs}


def _percentiles(ept):
    return {q: float(np.percentile(ept, p) * 1e3) for q, p in (("median", 50), ("p99", 99), ("max", 100))}


def _median_of(dicts):
    """The per-key median over repetitions of percentile dicts, with each key's spread."""
    return {q: float(np.median([d[q] for d in dicts])) for q in dicts[0]} | {
        f"{q}_range": [float(min(d[q] for d in dicts)), float(max(d[q] for d in dicts))] for q in dicts[0]}


def _case(args):
    receiver, duration, with_fixed_lag, with_isam2, all_in_view, reps = args
    from fgsar.estimators import estimate
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(duration), receiver, SEED, all_in_view=all_in_view)
    view = ", all in view" if all_in_view else ""
    out = {"case": f"{receiver}, {duration:.0f} s ({m.gnss.time_s.size} epochs, {m.gnss.sv_id.shape[1]} channels{view})",
           "repeat": reps}
    t_ekf, t_batch, its, t_isam, t_smooth, t_online, ep_isam, diff, t_fl, ep_fl, fl_online = ([] for _ in range(11))
    for _ in range(reps):  # the same mission each time: the spread is the machine's
        t0 = time.perf_counter()
        (e,) = estimate(m, "ekf")
        t_ekf.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        (b,) = estimate(m, "batch", init=e)
        t_batch.append(time.perf_counter() - t0)
        its.append(b.solver_iterations)
        if "batch_peak_rss_mib" not in out:  # the process's peak through the simulation, EKF and batch
            out["batch_peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        if with_isam2:
            t0 = time.perf_counter()
            on, sm = estimate(m, "isam2")
            t_isam.append(time.perf_counter() - t0)
            t_smooth.append(float(sm.compute_time_s - on.compute_time_s))
            diff.append(float(np.max(np.linalg.norm(sm.position_e_m - b.position_e_m, axis=1))))
            t_online.append(float(on.epoch_compute_time_s.sum()))
            ep_isam.append(_percentiles(on.epoch_compute_time_s))
        if with_fixed_lag:
            t0 = time.perf_counter()
            (fl,) = estimate(m, "fixed-lag")
            t_fl.append(time.perf_counter() - t0)
            ep_fl.append(_percentiles(fl.epoch_compute_time_s))
            fl_online.append(float(fl.epoch_compute_time_s.sum()))
    ekf_s, batch_s = _stats(t_ekf), _stats(t_batch)
    out.update(median_s=batch_s["median"], min_s=batch_s["min"], max_s=batch_s["max"], batch_times_s=batch_s["times"])
    out["ekf_s"] = ekf_s["median"]
    out["ekf_times_s"] = ekf_s["times"]
    out["batch_s"] = batch_s["median"]
    out["batch_iterations"] = its[-1]  # the same mission: the same count every repetition
    out["batch_over_ekf"] = float(np.median(np.array(t_batch) / np.array(t_ekf)))  # paired, per repetition
    out["batch_per_epoch_ms"] = batch_s["median"] / m.gnss.time_s.size * 1e3
    if with_isam2:
        out["isam2_total_s"] = _stats(t_isam)["median"]
        # The smoothed solution after the online pass, against the batch smoother (time and answer).
        out["isam2_smoothing_s"] = _stats(t_smooth)["median"]
        out["isam2_smoothing_over_batch"] = float(np.median(np.array(t_smooth) / np.array(t_batch)))
        out["isam2_smoothed_minus_batch_max_m"] = max(diff)
        out["isam2_online_s"] = _stats(t_online)["median"]
        out["isam2_epoch_ms"] = _median_of(ep_isam)
        out["isam2_real_time_factor"] = float(duration / out["isam2_online_s"])
    if with_fixed_lag:
        out["fixed_lag_s"] = _stats(t_fl)["median"]
        out["fixed_lag_epoch_ms"] = _median_of(ep_fl)
        out["fixed_lag_real_time_factor"] = float(duration / np.median(fl_online))
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # with iSAM2, fixed-lag
    return out


def run(quick=False):
    # (receiver, duration s, fixed-lag, iSAM2, all in view)
    cases = [("sgps", 300.0, True, True, False), ("sgps", 1200.0, True, True, False)]
    if not quick:
        cases += [("cpgps", 1200.0, True, True, False), ("sgps", 1200.0, False, True, True),
                  ("sgps", 3700.0, False, True, False),
                  ("sgps", 14800.0, False, False, False)]  # four racetracks: batch and EKF only (iSAM2 is minutes)
    reps = 1 if quick else REPEAT
    cases = [c + (reps,) for c in cases]
    ctx = mp.get_context("spawn")
    results = []
    for c in cases:
        with ctx.Pool(1) as pool:
            results.append(pool.apply(_case, (c,)))
    if not quick:  # where the time goes: one profiled run of each estimator, sgps and cpgps, 1,200 s
        from benchmarks.goals import where_time_goes

        for receiver in ("sgps", "cpgps"):
            with ctx.Pool(1) as pool:
                prof = pool.apply(where_time_goes, (receiver, 1200.0, SEED))
            results.append({"case": f"where the time goes (cProfile), {prof.pop('mission')}", "median_s": float("nan"),
                            "min_s": float("nan"), "max_s": float("nan")} | prof)
    sg = {r["case"].split(" ")[1]: r for r in results if r["case"].startswith("sgps") and "all in view" not in r["case"]}
    lengths = sorted((float(k), v["batch_s"]) for k, v in sg.items())
    if len(lengths) >= 2:
        x = np.log([a for a, _ in lengths])
        y = np.log([b for _, b in lengths])
        slope = float(np.polyfit(x, y, 1)[0])
        results.append({"case": "sgps batch time against mission length (log-log slope; 1 = linear)",
                        "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"), "slope": slope})
        long = [(a, b) for a, b in lengths if a >= 1200.0]
        if len(long) >= 2:  # the target's form: time per epoch at the longest over at 1,200 s
            (a0, b0), (a1, b1) = long[0], long[-1]
            results.append({"case": f"sgps batch time per epoch, {a1:.0f} s over {a0:.0f} s (1 = linear)",
                            "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                            "slope": float((b1 / a1) / (b0 / a0))})
    if not quick:
        from benchmarks.goals import assess_graph

        results.append({"case": "issue 20's graph goals, on this run", "median_s": float("nan"), "min_s": float("nan"),
                        "max_s": float("nan"), "goals": assess_graph(results)})
    return write("graph", results, f"Seed 6000; EKF, batch, iSAM2 (online + smoothed), fixed-lag 60 s; one fresh "
                 f"process per case, {reps} repetition(s) in it; peak RSS includes the Python interpreter and the "
                 "imports: batch_peak_rss_mib is the process's peak after its first batch (simulation, EKF, "
                 "batch), peak_rss_mib after every estimator of the case.")


def run_long():
    """The estimators the main run leaves out of its long missions (issue 20 asks for every
    estimator from 300 to 14,800 s): the fixed-lag smoother at 3,700 and 14,800 s and iSAM2 at
    14,800 s, one repetition each (a CHOICE: about ten minutes; the EKF and batch figures of these
    cases repeat the main run's). ``python -m benchmarks.bench_graph long`` writes
    ``benchmarks/results/graph-long.json``."""
    ctx = mp.get_context("spawn")
    results = []
    for c in (("sgps", 3700.0, True, False, False, 1), ("sgps", 14800.0, True, True, False, 1)):
        with ctx.Pool(1) as pool:
            results.append(pool.apply(_case, (c,)))
    return write("graph-long", results, "Seed 6000, as the main run; 1 repetition a case; the fixed-lag smoother "
                 "(60 s) at 3,700 and 14,800 s, iSAM2 (online + smoothed) at 14,800 s; EKF and batch as well.")


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] == ["long"]:
        print(run_long().read_text())
