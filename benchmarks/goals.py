"""Issue 20's speed goals against one benchmark run's own figures, and where the time goes.

``assess`` reads the cases of ``graph.json`` / ``study.json`` as a benchmark run has just measured
them and states, per goal, the figure, the goal and whether it was met; for a goal missed, the
next lever, as the design notes have measured it (``docs/design-notes.md``). ``where_time_goes``
profiles one run of each estimator (cProfile, one fresh process) and gives, for its entry
function, the share of each function it calls, two levels deep, and the time inside GTSAM's C++
and other built-ins (``compiled_time``: GTSAM's part is the estimator's floor were its Python
free): the profile a missed goal is explained by, taken in the same benchmark run. cProfile's own cost per Python call inflates the
shares of Python-heavy parts (by about a third, measured against the unprofiled total), so the
shares rank, they do not time.
"""

from __future__ import annotations

import cProfile
import pstats
import time

#: The next lever for each goal, where it is missed: what the design notes measured, not a plan.
NEXT_LEVER = {
    "batch": "The per-epoch Python work of building the graph (IMU compensation and preintegration "
             "from Python, pseudorange rows) and the QR eliminations. Two eliminations remain "
             "(the small-step test). Cholesky is refused whatever the units: GTSAM refuses a "
             "frontal block of equilibrated condition above about 6.7e7, and the stiff inertial "
             "chain's root clique has 2e11 (sgps; dev-cholesky.json: with the clock in metres "
             "the same); the sequential Cholesky passes (cpgps since its ambiguity links were "
             "loosened to 1e-4 cycles) but gives no tree for the covariances, so since 2026-12-24 "
             "it takes the first of the two steps only (probe-batch-cholesky.json: sgps 0.937, "
             "dgps 0.919, sgps 3,700 s 0.922; probe-batch-cholesky-carrier.json: cpgps 0.900 / "
             "0.956 at 1,200 / 3,700 s; the converged step stays QR's). Next: the builder in compiled code (GTSAM's wheel ships no C++ headers, so it "
             "needs GTSAM built from source). imu_block_samples 10 for the batch alone: 0.88 of "
             "the time on sgps (a development run, 2026-12-22; 0.76 on 2026-12-17 before the "
             "sample path got faster), answers moved by 6.5 mm (targets 2.4 cm): not adopted. "
             "The covariance sweep visits the needed cliques only since 2026-12-22 "
             "(probe-marginal-subtree.json: 0.87 / 0.90). Since 2026-12-24 the outer relinearization "
             "moves the IMU factors by their gravity and Earth rate instead of preintegrating "
             "120,000 samples again (probe-imu-fold.json: 0.94 / 0.79 / 0.83 on sgps / dgps / cpgps); "
             "the first build's 120,000 integrateMeasurement calls remain. The time inside GTSAM's calls "
             "was 1.52 s on sgps before it (probe-cpp-floor.json: eliminations 0.50, the 240,000 "
             "integrateMeasurement calls 0.42), so this goal needs fewer GTSAM calls, not only cheaper Python. "
             "On this VM the same batch code met both times on 2026-12-24 at 16:09 UTC (1.39 / 3.90 s, "
             "calibration 21.6 ms) and missed them at 19:07 (2.09 / 6.24 s, calibration 43.9 ms): the hour "
             "moves the figure by more than the goal's margin.",
    "memory": "At 3,700 s the process's peak through the batch holds the imports (117 MiB; the "
              "simulation peaks at 250 MiB with them) and the batch's QR Bayes tree (+200 MiB), as "
              "measured by stage in probe-batch-memory.json's notes. Next: the tree, the largest "
              "part of the batch's own; not measured further.",
    "isam2": "GTSAM's per-update cost (the relinearization check every 10th update, target "
             "refreshes, the collection epochs) and the builder's Python work an epoch. Next: the "
             "builder in compiled code. The same code's sgps median was 1.7 ms at 16:09 UTC on "
             "2026-12-24 and 3.1 ms at 19:07 (the VM's hour, benchmarks/dev_isam2_same_hour.py); "
             "reading each variable's mean and covariance from one marginal did not pay "
             "(probe-online-marginals.json: 1.056 / 0.952 on sgps / cpgps; reverted).",
    "fixed-lag": "The same builder as iSAM2, GTSAM's update with its marginalization every 10 s, and "
                 "reads through calculateEstimate over the window. On sgps the smoother's time "
                 "inside GTSAM alone (3.54 s: update 1.9, marginalCovariance 0.7) is above the "
                 "batch's whole time (3.25 s; probe-cpp-floor.json), so no Python work meets this "
                 "goal there; on cpgps at most 0.85 s of room. Marginalizing in 30 s blocks failed "
                 "its pre-registered rule twice (probe-lag-blocks.json on cpgps, 0.956; "
                 "probe-lag-blocks-fresh.json, a fresh seed, on dgps, 1.052, with sgps 0.921 and "
                 "cpgps 0.836); the pose and velocity "
                 "covariances from one joint marginal (failed its first rule on sgps, 0.986 / 0.882, "
                 "probe-lag-joint-reads.json) are in since its confirmation on a fresh seed "
                 "(probe-lag-joint-reads-cpgps.json: 0.898 / 0.944): a few per cent, not the goal. "
                 "The block marginalization itself (GTSAM re-orders the whole window) is 63 % of the "
                 "update time and cannot be steered from the smoother's Python API (design notes); "
                 "marginalizing the old variables with ISAM2.marginalizeLeaves without that re-ordering "
                 "fails at the first block (2026-12-24: 'variables ... not unused', GTSAM issue 1101's "
                 "clique-ordering assumption), and the block's marginalization in an update of its own "
                 "failed its pre-registered rule (probe-lag-split.json: sgps 1.028, dgps 1.033, cpgps 0.969). "
                 "Its marginalizing update re-eliminates most of the window (332-429 of ~700 variables "
                 "on a 300 s look, 2026-12-24): the range errors held for out-of-view satellites and "
                 "the block's newer clique-mates sit at the bottom of the tree. In a study run with "
                 "iSAM2 the builder is shared since 2026-12-24 (probe-online-pair.json), which this "
                 "figure, the smoother run alone, does not show. Later on 2026-12-24: 60 s blocks took "
                 "0.67-0.92 of the smoother's time on every receiver (probe-lag-block-length.json, "
                 "probe-lag-block-length-fresh.json) but raised dgps's p99 epoch to 39 ms against the "
                 "rules' 30 ms, so they are an option, not the default; a smoother of our own on ISAM2 "
                 "keeping the window in time order (a development look) was slower (7.2-8.2 against "
                 "5.6-6.0 s at 1,200 s: the kept variables in the root make every update dearer, and "
                 "ISAM2.marginalizeLeaves drops a non-leaf's subtree without an error in the release "
                 "wheel, so each block needs a tree check from ISAM2.dot(); docs/upstream.md). The "
                 "remaining lever is GTSAM's (createOrderingConstraints, docs/upstream.md).",
    "study": "The sum of the four estimators' run times plus the simulation (see the per-run "
             "breakdown). Each estimator alone takes 2.6-7.2 s of a 1,200 s run on one core "
             "(2026-12-20 and 22); together they do not fit in 6 s, and no Python work can make "
             "them: the time inside GTSAM's C++ alone is 7.8 s (sgps) and "
             "9.7 s (cpgps) for the four (probe-cpp-floor.json, 2026-12-22). Next: fewer GTSAM "
             "operations per run (fewer estimators per run, or the online answers read at fewer "
             "epochs); GTSAM's Cholesky is refused on the stiff inertial chain whatever the units "
             "(dev-cholesky.json). Since 2026-12-24 iSAM2 and the fixed-lag smoother share one "
             "builder in a study run (probe-online-pair.json: the four-estimator run 0.90 / 0.73 / "
             "0.88 on sgps / dgps / cpgps); the four-estimator run measured 9.7-14.6 s on that day's "
             "runs, the VM's hour moving it by half. What the "
             "study offers instead: --estimators ekf,batch, 300 runs projected at 14.9 min on 2 "
             "workers (probe-study-subsets.json; with iSAM2 30.4, with the four 49.8 min).",
}


def _goal(name, figure, goal, unit, lever=None, note=""):
    met = figure is not None and figure <= goal
    out = {"goal": name, "figure": None if figure is None else round(float(figure), 4), "limit": goal,
           "unit": unit, "met": bool(met)}
    if note:
        out["note"] = note
    if not met and lever:
        out["next_lever"] = NEXT_LEVER[lever]
    return out


def _find(cases, prefix):
    for c in cases:
        if c["case"].startswith(prefix):
            return c
    return None


def assess_graph(cases):
    """Issue 20's goals on the graph benchmark's cases (``bench_graph.run``)."""
    s12, s37 = _find(cases, "sgps, 1200 s (1201 epochs, 4"), _find(cases, "sgps, 3700 s")
    s148, cp12 = _find(cases, "sgps, 14800 s"), _find(cases, "cpgps, 1200 s")
    per_epoch = _find(cases, "sgps batch time per epoch")

    def get(case, *path):
        for p in path:
            if case is None:
                return None
            case = case.get(p)
        return case

    gib = lambda mib: None if mib is None else mib / 1024  # noqa: E731
    return [
        _goal("batch, sgps 1,200 s", get(s12, "batch_s"), 1.5, "s", "batch"),
        _goal("batch, sgps 3,700 s", get(s37, "batch_s"), 5.0, "s", "batch"),
        _goal("batch per epoch, 14,800 s over 1,200 s", get(per_epoch, "slope"), 1.2, "ratio", "batch"),
        _goal("batch peak memory, sgps 3,700 s", gib(get(s37, "batch_peak_rss_mib")), 0.6, "GiB", "memory",
              "the case's process through its first batch: imports, simulation, EKF, batch"),
        _goal("batch peak memory, sgps 14,800 s", gib(get(s148, "batch_peak_rss_mib")), 2.0, "GiB", "memory",
              "the case's process through its first batch: imports, simulation, EKF, batch"),
        _goal("iSAM2 epoch, cpgps 1,200 s, median", get(cp12, "isam2_epoch_ms", "median"), 5.0, "ms", "isam2"),
        _goal("iSAM2 epoch, cpgps 1,200 s, p99", get(cp12, "isam2_epoch_ms", "p99"), 30.0, "ms", "isam2"),
        _goal("iSAM2 epoch, sgps 1,200 s, median", get(s12, "isam2_epoch_ms", "median"), 3.0, "ms", "isam2"),
        _goal("iSAM2 epoch, sgps 1,200 s, p99", get(s12, "isam2_epoch_ms", "p99"), 30.0, "ms", "isam2"),
        _goal("fixed-lag total over batch total, sgps 1,200 s",
              None if s12 is None else s12["fixed_lag_s"] / s12["batch_s"], 1.0, "ratio", "fixed-lag",
              "the batch's total without the EKF it starts from"),
    ]


def assess_study(cases):
    """Issue 20's goals on the study benchmark's cases (``bench_study.run``)."""
    one = _find(cases, "3 runs")
    proj = _find(cases, "projected 300-run study with EKF blocks")
    acc = _find(cases, "acceptance command")
    return [
        _goal("four-estimator 1,200 s run, one core", None if one is None else 60.0 / one["runs_per_minute"], 6.0,
              "s", "study", "from the 1-worker rate"),
        _goal("300-run study, 2 workers (projected, EKF blocks)", None if proj is None else proj["projected_minutes"],
              15.0, "min", "study"),
        _goal("the acceptance command", None if acc is None else acc["median_s"], 18.0, "s", "study",
              "fgsar study ... --runs 2 --duration 1200 --estimators ekf,batch,isam2,fixed-lag --workers 2, "
              "its report included"),
    ]


def _name(key):
    file, line, func = key
    return f"{file.rsplit('/', 1)[-1]}:{line}:{func}" if file != "~" else func.removeprefix("<built-in method ").rstrip(">")


def _callees(st, key, total, min_share):
    rows = []
    for callee, (_cc, _nc, _tt, _ct, callers) in st.stats.items():
        if key in callers and callers[key][3] / total >= min_share:
            rows.append((callers[key][3], callee))
    return sorted(rows, reverse=True)


def _children(st, key, total, depth, min_share):
    """The functions ``key`` calls, with the time spent in them from ``key`` (cProfile's
    per-caller cumulative time), largest first, ``depth`` levels; a callee that spends 85 % or
    more of its time in one function of its own is followed into it (named ``a > b``)."""
    out = []
    for ct, callee in _callees(st, key, total, min_share):
        names = [_name(callee)]
        while True:
            sub = _callees(st, callee, total, min_share)
            if not sub or sub[0][0] < 0.85 * ct:
                break
            callee = sub[0][1]
            names.append(_name(callee))
        row = {"function": " > ".join(names), "share": round(ct / total, 3)}
        if depth > 1:
            sub = _children(st, callee, total, depth - 1, min_share)
            if sub:
                row["calls"] = sub
        out.append(row)
    return out


def compiled_time(st):
    """Of a profile (``pstats.Stats``), the time inside built-in (compiled) functions, cProfile's
    own time of each (fgsar's graph has no Python ``CustomFactor``, so GTSAM never calls back
    into Python): ``(gtsam_s, other_s)``, GTSAM's C++ and the other built-ins cProfile sees
    (numpy's ``einsum``, ``array``, ``cumsum``, ...; not its ufuncs, whose time counts as their
    Python caller's). ``gtsam_s`` is what an estimator would still take were its Python free."""
    gtsam_s = other_s = 0.0
    for (file, _line, func), (_cc, _nc, tt, _ct, _callers) in st.stats.items():
        if file == "~":
            if "gtsam." in func:
                gtsam_s += tt
            else:
                other_s += tt
    return gtsam_s, other_s


def where_time_goes(receiver="sgps", duration_s=1200.0, seed=6000, min_share=0.03):
    """One profiled run of each of the study's four estimators on one mission (the graph
    benchmark's): the unprofiled and profiled totals and, from each estimator's entry function,
    the shares of what it calls (two levels, at least ``min_share`` of the profiled total)."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    t0 = time.perf_counter()
    m, _, _ = simulate(_scenario(duration_s), receiver, seed)
    out = {"mission": f"{receiver}, {duration_s:.0f} s, seed {seed}", "simulate_s": round(time.perf_counter() - t0, 3)}
    (e,) = estimate(m, "ekf")
    calls = {"ekf": lambda: estimate(m, "ekf"), "batch": lambda: estimate(m, "batch", init=e),
             "isam2": lambda: estimate(m, "isam2", GraphOptions(), smoothed=False),
             "fixed-lag": lambda: estimate(m, "fixed-lag")}
    for name, call in calls.items():
        t0 = time.perf_counter()
        call()
        plain = time.perf_counter() - t0
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.runcall(call)
        profiled = time.perf_counter() - t0
        st = pstats.Stats(prof)
        key = next(k for k in st.stats if k[2] == "estimate" and k[0].endswith("estimators/__init__.py"))
        total = st.stats[key][3]
        path = []
        while True:  # through the wrappers: down while one callee holds 85 % of the time or more
            top = _callees(st, key, total, 0.85)
            if not top:
                break
            key = top[0][1]
            path.append(_name(key))
        gtsam_s, other_s = compiled_time(st)
        out[name] = {"unprofiled_s": round(plain, 3), "profiled_s": round(profiled, 3),
                     "gtsam_cpp_s": round(gtsam_s, 3), "other_builtin_s": round(other_s, 3), "through": " > ".join(path),
                     "share_of_through": round(st.stats[key][3] / total, 3),
                     "calls": _children(st, key, total, 3, min_share)}
    return out
