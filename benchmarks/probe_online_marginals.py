"""Probe (issue 20): the online estimators' pose, velocity and target reads, mean and covariance
from one marginal each.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why (development look, tuning seed 1001, sgps
1,200 s, iSAM2 and the fixed-lag smoother on one builder, wall clock of each GTSAM call): the
online answer at each epoch reads the keyframe's pose and velocity, their covariances and, at a
refresh, the targets'. iSAM2 reads each of the pose and velocity twice (``marginalFactor`` for the
delta, ``marginalCovariance`` for the covariance, which eliminates the same marginal again):
0.41 + 0.15 s; the fixed-lag smoother reads the covariances from ``jointMarginalCovariance`` and
the means through ``calculateEstimatePose3`` (which first back-substitutes every re-eliminated
clique of the window), and the targets through ``calculateBestEstimate`` (a whole-window solve)
and ``marginalCovariance``: 0.46 + 0.34 + 0.11 + 0.07 s. The change: both read the pose and
velocity from one ``joint`` of the two (eliminated by QR, as the marginals are; the mean and the
covariance from one QR of its whitened rows in numpy), and each target and the bias from one
``marginalFactor`` (its mean and its information's inverse). The mean of a marginal is the
exact delta of the current linear system, so the answers change by round-off only. In the
prototype: 0.20 + 0.15 s (iSAM2) and 0.47 + 0.06 s (fixed-lag), answers within 7e-9 m and
covariances within 2.1e-10 relative. (A ``joint`` with GTSAM's default elimination, Cholesky,
moved the covariances by 7e-6 relative: QR it is.) Earlier reads probes: ``probe_online_reads``
(one ``marginalFactor`` per variable; failed on fixed-lag sgps 1.057 with repetitions 0.80-1.22,
reverted) and ``probe_lag_joint_reads_cpgps`` (the joint covariance, kept); the order of reads
matters (a read leaves separator marginals cached for the next), so the rule judges whole runs.

- code: ``BASE_COMMIT`` (the protocol's parent) and the working tree, each in its own fresh
  process, alternated, REPEAT (4) repetitions per receiver; the mission: the U-2 scenario,
  seed 7431 (not used before), 1,200 s, sgps and cpgps; in each process, on the same mission:
  iSAM2 and the fixed-lag smoother on one builder (``isam2_and_fixed_lag``, the study's
  four-estimator path, without the smoothed answer), the fixed-lag smoother alone and iSAM2
  alone (online, as ``benchmarks.bench_graph`` runs them);
- figures: the pair's wall time and each estimator's ``compute_time_s``, per repetition; the
  median of the per-repetition ratio (new over base); the answers' largest differences (the
  errors against the same truth: position, velocity, target, and the position and target sigmas);
- decision rule: the change stays if, on both receivers, the pair's median ratio is below 0.97,
  the fixed-lag smoother alone's below 0.98 and iSAM2 alone's below 1.02, and every answer is
  within 1e-6 m in position and target, 1e-7 m/s in velocity and 1e-6 relative in the position
  and target sigmas; otherwise it is reverted. Reported either way.

Outcome (2026-12-24, 298 s on 2 cores, calibration 26.3 / 15.0 / 6.5 ms;
``benchmarks/results/probe-online-marginals.json``): **the rule failed and the change was
reverted** (it is commit 846da02). sgps: the pair 6.70 -> 6.74 s (median of the per-repetition
ratios 1.005), the fixed-lag smoother alone 4.27 -> 4.47 s (1.047), iSAM2 alone 3.68 -> 3.71 s
(1.056); cpgps: 0.970 (the rule: below 0.97), 0.984, 0.952. The answers within 3.8e-7 m (target),
1.9e-8 m (position), sigmas 6e-11 relative. The reads' own time, which the prototype's timing of
each GTSAM call showed falling by about 0.6 s a run, does not show in the runs. Likely causes,
not measured: the work ``calculateEstimate`` did moves into the next updates (GTSAM's
back-substitution before its relinearization check covers every clique replaced since the last
one), and the reads' order moves what the tree caches. A read's own time is not a run's cost;
the whole-run A/B is the measure.

``python -m benchmarks.probe_online_marginals`` writes ``benchmarks/results/probe-online-marginals.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision
from benchmarks.probe_online_pair import _differences

BASE_COMMIT = "2f30e57"
SEED, REPEAT, DURATION_S = 7431, 4, 1200.0
RECEIVERS = ("sgps", "cpgps")
LIMITS = {"pair": 0.97, "fixed-lag alone": 0.98, "isam2 alone": 1.02}
FIELDS = {"position_n_m": 1e-6, "target_n_m": 1e-6, "velocity_n_mps": 1e-7}
SIGMAS = {"position_sigma_m": 1e-6, "target_cov_n_m2": 1e-6}
ANSWERS = ("pair isam2", "pair fixed-lag", "fixed-lag alone", "isam2 alone")


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the three cases; their times and answers."""
    import importlib

    from analysis.metrics import run_errors
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.study.montecarlo import _simulate

    online = importlib.import_module("fgsar.estimators.graph.online")
    _scen, _duration, mission, truth, _report = _simulate("scenarios/u2_racetrack.toml", receiver, SEED, DURATION_S)
    opts = GraphOptions(lag_s=60.0)
    out = {}

    def keep(name, est):
        r = run_errors(est, truth)
        out[f"{name}/time_s"] = np.asarray(est.compute_time_s)
        for key in ("position_n_m", "velocity_n_mps", "target_n_m", "position_sigma_m", "target_cov_n_m2"):
            out[f"{name}/{key}"] = np.asarray(getattr(r, key))

    t0 = time.perf_counter()
    i2, _smoothed, fl = online.isam2_and_fixed_lag(mission, opts, smoothed=False)
    out["pair/time_s"] = np.asarray(time.perf_counter() - t0)
    keep("pair isam2", i2)
    keep("pair fixed-lag", fl)
    (fl_alone,) = estimate(mission, "fixed-lag", opts)
    keep("fixed-lag alone", fl_alone)
    i2_alone = estimate(mission, "isam2", opts, smoothed=False)[0]
    keep("isam2 alone", i2_alone)
    np.savez(out_path, **out)


def run(quick=False):
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"SEED": SEED, "DURATION_S": DURATION_S}, RECEIVERS, 1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        for label, key in (("pair", "pair"), ("fixed-lag alone", "fixed-lag alone"), ("isam2 alone", "isam2 alone")):
            tb = np.array([float(d[f"{key}/time_s"]) for d in res["base"]])
            tn = np.array([float(d[f"{key}/time_s"]) for d in res["new"]])
            ratio = float(np.median(tn / tb))
            case = {"case": f"{rx} 1,200 s {label}", "median_s": float(np.median(tn)), "min_s": float(tn.min()),
                    "max_s": float(tn.max()), "base_median_s": float(np.median(tb)),
                    "times_s": {"base": tb.tolist(), "new": tn.tolist()}, "ratio_new_over_base": ratio,
                    "limit": LIMITS[label]}
            if label == "pair":
                case["estimator_median_s"] = {
                    side: {name: float(np.median([float(d[f"pair {name}/time_s"]) for d in reps]))
                           for name in ("isam2", "fixed-lag")} for side, reps in res.items()}
            keep &= ratio < LIMITS[label]
            cases.append(case)
        diffs = {name: _differences(res["new"][-1], res["base"][-1], name) for name in ANSWERS}
        for d in diffs.values():
            keep &= all(d[f"{k}_max"] < lim for k, lim in FIELDS.items())
            keep &= all(d[f"{k}_rel_max"] < lim for k, lim in SIGMAS.items())
        cases.append({"case": f"{rx} answers, new against base (last repetition)", "median_s": float("nan"),
                      "min_s": float("nan"), "max_s": float("nan"), "differences": diffs})
    return write_decision("probe-online-marginals", __doc__, cases, t0, bool(keep), BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
