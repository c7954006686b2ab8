"""Probe (issue 20): one ambiguity variable per 60 s span of an arc, against one per arc.

Pre-registered: this protocol was committed before its runs. Why: on cpgps, iSAM2's update and
the fixed-lag smoother's reads grow along the mission although each update re-eliminates the
same 52 variables (cpgps 1,200 s, seed 1000, 2026-12-17: median update 1.5 ms over the first 100
epochs, 6.5 ms over the last 100). Two of the causes scale with an ambiguity's factor count:
GTSAM gathers every factor of every re-eliminated variable as a candidate for relinearization
(``ISAM2::relinearizeAffectedFactors``, 2.6 % of the cpgps iSAM2 process under perf), and the
wildfire pass before each relinearization check and each estimate read back-substitutes every
clique whose separator holds a re-eliminated variable (``isDirty`` and the back-substitution, about
8 %; the fixed-lag smoother's ``calculateEstimatePose3`` 2.0 s of 15.8 s). A tracked arc's
ambiguity is re-eliminated at every epoch and was tied to every epoch of its arc (up to 1,200
factors). The change (``GraphOptions.ambiguity_span_s`` 60 s): a new variable per span, equated
with the previous one by a factor of 1e-6 cycles. A third cause, GTSAM's Bayes-tree destructor
walking the whole tree at every update, is untouched (``probe_isam2_tree_growth``). sgps and
dgps build no ambiguities: their graphs are the same as before.

- code: ``BASE_COMMIT`` and the working tree, each in its own fresh process, alternated, REPEAT
  repetitions; mission: ``benchmarks.bench_graph``'s, seed 6000, cpgps, 1,200 s;
- figures: iSAM2's online time (``smoothed=False``), its median and p99 epoch; the fixed-lag
  smoother's total; the batch smoother's total; medians and the median of the per-repetition
  ratio (new over base); the largest differences of the answers (aircraft position at every
  epoch, target at every epoch, position sigmas) of the three;
- decision rule: the spans stay the default if iSAM2's ratio and the fixed-lag ratio are both
  below 0.95, the batch's below 1.05, and every position and target difference is below 1 mm
  (sigmas 1e-3 relative); otherwise the default goes back to one variable per arc
  (``ambiguity_span_s`` None). Reported either way.

Outcome (2026-12-17, ``benchmarks/results/probe-ambiguity-spans.json``): the rule was met and the
spans stay the default. iSAM2 online 14.4 -> 11.7 s (ratio 0.793; median epoch 8.9 -> 8.1 ms,
p99 65 -> 37 ms), fixed-lag 17.2 -> 15.0 s (0.869), batch 7.31 -> 6.94 s (0.928); the answers
within 3.4e-7 m (aircraft and target), the sigmas within 1e-9 relative.

``python -m benchmarks.probe_ambiguity_spans`` writes ``benchmarks/results/probe-ambiguity-spans.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_reads import timed_case

BASE_COMMIT = "99a1034"
SEED, DURATION_S, REPEAT = 6000, 1200.0, 3
RECEIVERS = ("cpgps",)
LIMITS = {"isam2": 0.95, "fixed-lag": 0.95, "batch": 1.05}


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the three graph estimators on the mission;
    their times and answers."""
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    (e,) = estimate(m, "ekf")
    opts = GraphOptions()
    out = {}
    for name in ("isam2", "fixed-lag", "batch"):
        t0 = time.perf_counter()
        if name == "batch":
            (est,) = estimate(m, name, opts, init=e)
        elif name == "isam2":
            (est,) = estimate(m, name, opts, smoothed=False)
        else:
            (est,) = estimate(m, name, opts)
        out[f"{name}/call_s"] = np.array(time.perf_counter() - t0)
        out[f"{name}/time_s"] = np.array(est.compute_time_s)
        for key in ("position_e_m", "position_cov_n_m2", "target_position_e_m", "epoch_compute_time_s"):
            out[f"{name}/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def decide(name, doc, limits, base_commit, sigma_rel_limit=1e-3, quick=False, receivers=RECEIVERS,
           position_limit_m=1e-3, seed=SEED):
    """The graph estimators' A/B (``_one`` on ``base_commit`` and this tree, alternated, on each of
    ``receivers``): a case per receiver and estimator with its ratio against ``limits[name]``,
    the answers' largest differences against ``position_limit_m`` (position, target) and
    ``sigma_rel_limit`` (position sigmas), the online estimators' median and p99 epoch; the
    decision (every limit held) and the results file ``name``. A limit may be one ratio or a
    ratio per receiver (``{receiver: ratio}``); ``seed`` the missions' (default ``SEED``)."""
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": seed}, receivers, 1 if quick else REPEAT, base_commit)
    for rx, res in runs.items():
        for est, limit in limits.items():
            limit = limit[rx] if isinstance(limit, dict) else limit
            case = timed_case(rx, est, res, limit)
            diff = case["max_difference"]
            if (case["ratio_new_over_base"] >= limit or diff["position_max_m"] >= position_limit_m
                    or diff["target_max_m"] >= position_limit_m or diff["position_sigma_rel_max"] >= sigma_rel_limit):
                keep = False
            if est in ("isam2", "fixed-lag"):  # the online estimators' epochs
                key = f"{est}/epoch_compute_time_s"
                ep = {lab: [float(np.median(d[key][1:])) * 1e3 for d in res[lab]] for lab in res}
                p99 = {lab: [float(np.percentile(d[key][1:], 99)) * 1e3 for d in res[lab]] for lab in res}
                case["epoch_median_ms"] = {lab: float(np.median(v)) for lab, v in ep.items()}
                case["epoch_p99_ms"] = {lab: float(np.median(v)) for lab, v in p99.items()}
            cases.append(case)
    return write_decision(name, doc, cases, t0, keep, base_commit)


def run(quick=False):
    return decide("probe-ambiguity-spans", __doc__, LIMITS, BASE_COMMIT, quick=quick)

if __name__ == "__main__":
    print(run().read_text())
