"""Probe (issue 20): the study's iSAM2 and fixed-lag smoother on one builder.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was written beyond a development prototype. Why: the four-estimator study run builds every
epoch's factors three times (batch, iSAM2, fixed-lag), and the per-epoch builder is 45-53 % of
the online estimators' time (``graph.json``'s cProfile on b4da215). iSAM2's and the fixed-lag
smoother's online answers are the same filtered answer (marginalizing keeps the information; the
study's table gives them equal to its last digit), so their builders make the same factors from
the same predictions to rounding. The change (``fgsar.estimators.graph.isam2_and_fixed_lag``,
called by ``fgsar.study.montecarlo.compute_run`` when a study asks for both): where the two
builders would make the same factors (a mission no longer than the fixed-lag smoother's
range-error link horizon, 5,400 s on the U-2 scenario, and no ambiguity fixing), iSAM2 runs first
on one builder, keeping each epoch's factors, and the fixed-lag smoother then takes those factors
(linearized and screened at iSAM2's online answer instead of its own). Each estimator's
``compute_time_s`` still counts the builder in full. Development look on the tuning seed 1001
(1,200 s, one process, two passes each): iSAM2 and fixed-lag together 0.76-0.80 of their time
run one after the other (0.87 interleaved epoch by epoch: the two trees and the builder share
the caches); iSAM2's answers equal to the bit, the fixed-lag smoother's within 3.7e-7 m (target),
2.0e-8 m (position), sigmas within 3.3e-9 m^2.

- code: ``BASE_COMMIT`` (the protocol's parent) and the working tree, each in its own fresh
  process, alternated, REPEAT (3) repetitions per receiver; the run: the study's own
  ``compute_run`` on ``scenarios/u2_racetrack.toml``, seed 7421 (not used before), 1,200 s,
  estimators ekf, batch, isam2 and fixed-lag (the goal's four-estimator run), sgps, dgps and cpgps;
- figures: the run's wall time per repetition (simulation, the four estimators and their
  scoring), the median of the per-repetition ratio (new over base), each estimator's
  ``compute_time_s``, and the answers' largest differences (the stored errors against the same
  truth: position, velocity, target, and the position and target sigmas);
- decision rule: the change stays if the run's median ratio is below 0.92 on every receiver, the
  EKF's, the batch's and iSAM2's answers are equal to the bit (their code and inputs do not
  change), and the fixed-lag smoother's are within 1e-5 m in position and target, 1e-6 m/s in
  velocity and 1e-5 relative in the position and target sigmas; otherwise it is reverted.
  Reported either way.

Outcome (2026-12-24, 242 s, calibration 26.6 / 13.6 / 6.0 ms, a slow VM hour;
``benchmarks/results/probe-online-pair.json``): **the rule was met and the change kept.** The
four-estimator run's median per-repetition ratio: sgps 0.899 (12.27 -> 11.03 s), dgps 0.732
(16.37 -> 13.21 s; one base repetition slow at 18.0 s, so the machine's noise is in this one),
cpgps 0.883 (11.77 -> 10.32 s). The EKF's, the batch's and iSAM2's answers equal to the bit on
every receiver; the fixed-lag smoother's within 1.9e-8 m in position, 3.2e-7 m in the target,
4.2e-9 m/s, position sigmas 5.5e-11 and target covariances 5.9e-10 relative. Its own
``compute_time_s`` (the builder counted in full) moved by -5 % to +8 %, the machine's noise.

``python -m benchmarks.probe_online_pair`` writes ``benchmarks/results/probe-online-pair.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision

BASE_COMMIT = "5f79d71"
SEED, REPEAT, DURATION_S = 7421, 3, 1200.0
RECEIVERS = ("sgps", "dgps", "cpgps")
ESTIMATORS = ("ekf", "batch", "isam2", "fixed-lag")
LIMIT = 0.92
#: The stored errors compared, and the fixed-lag smoother's limit on each (absolute, or relative
#: for the sigmas).
FIELDS = {"position_n_m": 1e-5, "target_n_m": 1e-5, "velocity_n_mps": 1e-6}
SIGMAS = {"position_sigma_m": 1e-5, "target_cov_n_m2": 1e-5}


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the study's run; its time and answers."""
    from analysis.metrics import run_errors
    from fgsar.study.montecarlo import compute_run

    t0 = time.perf_counter()
    results, _meta = compute_run("scenarios/u2_racetrack.toml", receiver, SEED, ESTIMATORS, DURATION_S,
                                 score=run_errors)
    out = {"run/time_s": np.array(time.perf_counter() - t0)}
    for name, r in results.items():
        out[f"{name}/time_s"] = np.asarray(r["compute_time_s"])
        for key in ("position_n_m", "velocity_n_mps", "target_n_m", "position_sigma_m", "target_cov_n_m2"):
            out[f"{name}/{key}"] = np.asarray(r[key])
    np.savez(out_path, **out)


def _differences(new, old, name):
    """Largest differences of estimator ``name``'s answers: absolute, and relative for the sigmas."""
    d = {}
    for key in FIELDS:
        a, b = new[f"{name}/{key}"], old[f"{name}/{key}"]
        d[f"{key}_max"] = float(np.nanmax(np.abs(a - b))) if a.size else 0.0
    for key in SIGMAS:  # per epoch, relative to the epoch's largest entry (a covariance's off-diagonal may be ~0)
        a, b = new[f"{name}/{key}"], old[f"{name}/{key}"]
        if not a.size:
            d[f"{key}_rel_max"] = 0.0
            continue
        axes = tuple(range(1, a.ndim))
        scale = np.nanmax(np.abs(b), axis=axes, keepdims=True) if axes else np.abs(b)
        d[f"{key}_rel_max"] = float(np.nanmax(np.abs(a - b) / np.maximum(scale, 1e-300)))
    d["bit_identical"] = all(np.array_equal(new[f"{name}/{k}"], old[f"{name}/{k}"], equal_nan=True)
                             for k in list(FIELDS) + list(SIGMAS))
    return d


def run(quick=False):
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = alternated(_one, {"SEED": SEED, "DURATION_S": DURATION_S, "ESTIMATORS": ESTIMATORS}, RECEIVERS,
                      1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        tb = np.array([float(d["run/time_s"]) for d in res["base"]])
        tn = np.array([float(d["run/time_s"]) for d in res["new"]])
        ratio = float(np.median(tn / tb))
        case = {"case": f"{rx} 1,200 s four-estimator run", "median_s": float(np.median(tn)), "min_s": float(tn.min()),
                "max_s": float(tn.max()), "base_median_s": float(np.median(tb)),
                "times_s": {"base": tb.tolist(), "new": tn.tolist()}, "ratio_new_over_base": ratio,
                "estimator_median_s": {label: {name: float(np.median([float(d[f"{name}/time_s"]) for d in reps]))
                                               for name in ESTIMATORS} for label, reps in res.items()}}
        keep &= ratio < LIMIT
        for name in ESTIMATORS:
            d = _differences(res["new"][-1], res["base"][-1], name)
            case[f"differences_{name}"] = d
            if name == "fixed-lag":
                keep &= all(d[f"{k}_max"] < lim for k, lim in FIELDS.items())
                keep &= all(d[f"{k}_rel_max"] < lim for k, lim in SIGMAS.items())
            else:
                keep &= d["bit_identical"]
        cases.append(case)
    return write_decision("probe-online-pair", __doc__, cases, t0, bool(keep), BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
