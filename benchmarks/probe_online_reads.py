"""Probe (issue 20): the online estimators' reads from one marginal each, against the previous code.

Pre-registered: this protocol was committed before its runs. Why (cProfile, 1,200 s, seed 1000,
2026-12-17, busy machine): the fixed-lag smoother read its pose, velocity, bias and target through
GTSAM's ``calculateEstimate`` / ``calculateBestEstimate``, which first bring every delta of the
window up to date (cpgps: ``calculateEstimatePose3`` 2.0 s of 15.8 s, 1.7 ms a call; every clique
whose separator holds an ambiguity is back-substituted), and both online estimators computed each
read variable's marginal twice (its mean for the delta, then ``marginalCovariance``). The change:
both estimators read each variable's delta and covariance from one ``marginalFactor`` (the mean of
the marginal is the exact delta of the current linear system, as iSAM2 already used for its
deltas). It changes the answers by round-off only.

- code: ``BASE_COMMIT`` and the working tree, each in its own fresh process, alternated, REPEAT
  repetitions; missions: ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s;
- figures: the fixed-lag smoother's total time and iSAM2's online time (``compute_time_s`` of the
  online answer: the epoch loop, without the smoothed solve), medians and the median of the
  per-repetition ratio (new over base); the largest differences of the online answers (aircraft
  position and velocity at every epoch, target at every epoch, position sigmas);
- decision rule: the change stays if the fixed-lag ratio is below 0.97 for both receivers, the
  iSAM2 online ratio is below 1.03 for both, and every position / target difference is below
  1e-6 m (velocity 1e-6 m/s, sigma 1e-6 relative); otherwise it is reverted. Reported either way.
- also recorded, not part of the rule: iSAM2's whole call with its smoothed solution (base) and
  without it (new, ``smoothed=False``, what a study now runs unless ``isam2-smoothed`` is listed).

Outcome (2026-12-17, busy machine; ``benchmarks/results/probe-online-reads.json``): the rule
failed, so the reads were reverted. Fixed-lag sgps 7.01 -> 7.80 s (ratio 1.057; the repetitions
ranged 0.80-1.22), cpgps 15.4 -> 13.0 s (0.798); iSAM2 online 0.935 and 0.923; the answers agreed
to 3e-7 m. iSAM2's whole call without its smoothed solution against the base's with it: 0.688
(sgps) and 0.738 (cpgps), which a study now saves unless ``isam2-smoothed`` is listed (kept: not
part of the rule). With the reads reverted, a rerun compares the base with itself on the reads.

``python -m benchmarks.probe_online_reads`` writes ``benchmarks/results/probe-online-reads.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision

BASE_COMMIT = "ceb7ca7"
SEED, DURATION_S, REPEAT = 6000, 1200.0, 3
RECEIVERS = ("sgps", "cpgps")


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: iSAM2 and the fixed-lag smoother on the
    mission; their times and online answers."""
    import inspect

    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    opts = GraphOptions()
    out = {}
    kw = {"smoothed": False} if "smoothed" in inspect.signature(estimate).parameters else {}
    for name in ("isam2", "fixed-lag"):
        t0 = time.perf_counter()
        est = estimate(m, name, opts, **(kw if name == "isam2" else {}))[0]
        out[f"{name}/call_s"] = np.array(time.perf_counter() - t0)
        out[f"{name}/time_s"] = np.array(est.compute_time_s)
        for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m"):
            out[f"{name}/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def _differences(a, b, name):
    """Largest differences of estimator ``name``'s answers in npz dicts ``a`` and ``b`` (the
    velocity where both hold it)."""
    sig_a = np.sqrt(np.diagonal(a[f"{name}/position_cov_n_m2"], axis1=1, axis2=2))
    sig_b = np.sqrt(np.diagonal(b[f"{name}/position_cov_n_m2"], axis1=1, axis2=2))
    out = {"position_max_m": float(np.max(np.abs(a[f"{name}/position_e_m"] - b[f"{name}/position_e_m"]))),
           "target_max_m": float(np.nanmax(np.abs(a[f"{name}/target_position_e_m"] - b[f"{name}/target_position_e_m"]))),
           "position_sigma_rel_max": float(np.nanmax(np.abs(sig_a / sig_b - 1.0)))}
    if f"{name}/velocity_e_mps" in a and f"{name}/velocity_e_mps" in b:
        out["velocity_max_mps"] = float(np.max(np.abs(a[f"{name}/velocity_e_mps"] - b[f"{name}/velocity_e_mps"])))
    return out


def timed_case(receiver, name, res, limit):
    """The case of estimator ``name`` from ``alternated``'s runs ``res`` of one receiver: its
    times, the median per-repetition ratio (new over base) against ``limit`` and the largest
    answer differences of the last repetition."""
    tb = np.array([float(d[f"{name}/time_s"]) for d in res["base"]])
    tn = np.array([float(d[f"{name}/time_s"]) for d in res["new"]])
    return {"case": f"{receiver} 1,200 s {name}" + (" online" if name == "isam2" else ""),
            "median_s": float(np.median(tn)), "min_s": float(tn.min()), "max_s": float(tn.max()),
            "base_median_s": float(np.median(tb)), "times_s": {"base": tb.tolist(), "new": tn.tolist()},
            "ratio_new_over_base": float(np.median(tn / tb)), "limit": limit,
            "max_difference": _differences(res["new"][-1], res["base"][-1], name)}


def run(quick=False):
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": SEED}, RECEIVERS, 1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        for name, limit in (("fixed-lag", 0.97), ("isam2", 1.03)):
            case = timed_case(rx, name, res, limit)
            if case["ratio_new_over_base"] >= limit or max(case["max_difference"].values()) >= 1e-6:
                keep = False
            if name == "isam2":
                cb = np.array([float(d["isam2/call_s"]) for d in res["base"]])
                cn = np.array([float(d["isam2/call_s"]) for d in res["new"]])
                case["whole_call_s"] = {"base_with_smoothed": cb.tolist(), "new_without_smoothed": cn.tolist(),
                                        "ratio_median": float(np.median(cn / cb))}
            cases.append(case)
    return write_decision("probe-online-reads", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
