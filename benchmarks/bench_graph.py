"""Graph estimators: batch smoothing, iSAM2 and fixed-lag against mission length (issues 6, 8).

Each case runs in a fresh process (so its peak resident memory, GTSAM's C++
heap included, is its own): simulate one U-2 mission, run the EKF (the batch
smoother's initial values and the baseline of the ratio), the batch smoother,
iSAM2 (online, then the final smoothed solution) and, up to 1,200 s, the
fixed-lag smoother. One repetition per case (minutes each); the per-epoch
figures are medians and percentiles over the mission's epochs.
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


def _case(args):
    receiver, duration, with_fixed_lag, with_isam2, all_in_view = args
    from fgsar.estimators import ekf, graph
    from fgsar.simulate import simulate

    m, _, _ = simulate(_scenario(duration), receiver, SEED, all_in_view=all_in_view)
    view = ", all in view" if all_in_view else ""
    out = {"case": f"{receiver}, {duration:.0f} s ({m.gnss.time_s.size} epochs, {m.gnss.sv_id.shape[1]} channels{view})"}
    t0 = time.perf_counter()
    e = ekf.run(m)
    out["ekf_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    b = graph.batch(m, init=e)
    out["batch_s"] = time.perf_counter() - t0
    out["batch_over_ekf"] = out["batch_s"] / out["ekf_s"]
    out["batch_per_epoch_ms"] = out["batch_s"] / m.gnss.time_s.size * 1e3
    if not with_isam2:
        out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        out.update(median_s=out["batch_s"], min_s=out["batch_s"], max_s=out["batch_s"], repeat=1)
        return out
    t0 = time.perf_counter()
    on, sm = graph.isam2(m)
    out["isam2_total_s"] = time.perf_counter() - t0
    # The smoothed solution after the online pass, against the batch smoother (time and answer).
    out["isam2_smoothing_s"] = float(sm.compute_time_s - on.compute_time_s)
    out["isam2_smoothing_over_batch"] = out["isam2_smoothing_s"] / out["batch_s"]
    out["isam2_smoothed_minus_batch_max_m"] = float(np.max(np.linalg.norm(sm.position_e_m - b.position_e_m, axis=1)))
    ept = on.epoch_compute_time_s
    out["isam2_online_s"] = float(ept.sum())
    out["isam2_epoch_ms"] = {q: float(np.percentile(ept, p) * 1e3) for q, p in (("median", 50), ("p99", 99), ("max", 100))}
    out["isam2_real_time_factor"] = float(duration / ept.sum())
    if with_fixed_lag:
        t0 = time.perf_counter()
        fl = graph.fixed_lag(m)
        out["fixed_lag_s"] = time.perf_counter() - t0
        ept = fl.epoch_compute_time_s
        out["fixed_lag_epoch_ms"] = {q: float(np.percentile(ept, p) * 1e3) for q, p in (("median", 50), ("p99", 99), ("max", 100))}
        out["fixed_lag_real_time_factor"] = float(duration / ept.sum())
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    # Summary fields of the harness's printout.
    out.update(median_s=out["batch_s"], min_s=out["batch_s"], max_s=out["batch_s"], repeat=1)
    return out


def run(quick=False):
    # (receiver, duration s, fixed-lag, iSAM2, all in view)
    cases = [("sgps", 300.0, True, True, False), ("sgps", 1200.0, True, True, False)]
    if not quick:
        cases += [("cpgps", 1200.0, True, True, False), ("sgps", 1200.0, False, True, True),
                  ("sgps", 3700.0, False, True, False),
                  ("sgps", 14800.0, False, False, False)]  # four racetracks: batch and EKF only (iSAM2 is minutes)
    ctx = mp.get_context("spawn")
    results = []
    for c in cases:
        with ctx.Pool(1) as pool:
            results.append(pool.apply(_case, (c,)))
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
    return write("graph", results, "Seed 6000; EKF, batch, iSAM2 (online + smoothed), fixed-lag 60 s; one fresh "
                 "process per case; peak RSS includes the Python interpreter and the imports.")
