"""Probe (issue 18): does our reduced-order filter (``ekf-paper``) show the anomaly the paper
reports for its own SGPS filter, "a slope in the SGPS true error not reflected by the filter
covariance"?

A measurement, not a decision; its protocol and its reading rule were committed before its run.
Why: ``ekf-paper`` is the one estimator whose target NEES after set 2 stays outside its 95 % band
(``targeting-current.json``, seeds 90001-90100: sgps 4.13, over-confident; dgps 2.49), and its
retune found no white-noise scale that makes it consistent on both the aircraft and the target
(``tune_ekf_target_nees``). The paper's authors saw their SGPS filter's true error drift away
from what its covariance said (``../shared/reference/paper.md``, "Anomalies"). If ours does the
same, the miss is the paper's baseline reproduced, not a defect of ours; the owner decides what
the issue asks of it.

- runs: seeds 4000-4099 (100 per receiver; disjoint from the evaluation seeds 90001-90100, the
  tuning seeds 1000-1029 and 2000-2059 and the suite's), ``scenarios/u2_racetrack.toml`` over the
  paper's analysed window, 1,200 s; estimators ``ekf-paper`` and the full-order ``ekf`` on the same
  missions; every receiver;
- figures per receiver and estimator, per 100 s bin of the window: the Monte Carlo mean error per
  axis (N, E, D; the paper's statistic, ``M_e``) with its standard error, the RMS true error per
  axis, the RMS filter sigma per axis, the mean position NEES; and over 200-1,200 s (after the
  alignment's transient) the least-squares slope (ft per 1,000 s) of the 3-D RMS true error and
  of the 3-D RMS sigma, with a bootstrap standard error over runs (1,000 resamples, seed 0);
- reading rule, stated before the run: the paper's anomaly is reproduced for a receiver and
  estimator if the RMS true error's slope is positive and more than twice its standard error and
  the ratio of the RMS true error to the RMS sigma in the last bin exceeds the first bin's
  (200-300 s) by more than 20 %; otherwise not. Reported for every receiver and both EKFs.

Outcome (2026-12-17, thirteenth session, 8 min; ``benchmarks/results/probe-paper-error-growth.json``):
by the rule, reproduced for ``ekf-paper`` on sgps only, and only just: its 3-D RMS error grows by
3.7 +- 1.7 ft per 1,000 s (2.2 standard errors) while its sigma falls by 3.6, and the error over
sigma goes from 0.90 (200-300 s) to 1.08 in the last bin (+20.2 %, the rule's 20 %). The growth
is vertical: the RMS down error rises from 13-16 ft to 18-20 ft after 800 s against a flat 13 ft
sigma, and the position NEES from 2.4-2.8 to 3.7-3.9. The paper's own statistic, the Monte Carlo
mean error, does not grow (within 2.2 standard errors of zero on every axis, the largest, down,
in the first 300 s), so the paper's "slope" is matched in the RMS error, not in the mean. The full-order ``ekf`` does not show it (sgps error over sigma
1.06 -> 0.97, NEES 2.7-3.2 throughout). Not reproduced elsewhere by the rule, though
``ekf-paper`` on cpgps also turns over-confident (NEES 2.9 -> 4.1 from 300 s, its vertical sigma
falling faster than its error) with a falling error (slope -0.8 +- 0.4).

``python -m benchmarks.probe_paper_error_growth`` writes
``benchmarks/results/probe-paper-error-growth.json``.
"""

from __future__ import annotations

import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 1200.0
SEEDS = tuple(range(4000, 4100))
RECEIVERS = ("sgps", "dgps", "cpgps")
ESTIMATORS = ("ekf-paper", "ekf")
BIN_S = 100.0
FIT_FROM_S = 200.0
BLOCK = 10


def _block(args):
    """Per-epoch NED position errors, sigmas and NEES of one block of seeds, per estimator."""
    receiver, seeds = args
    from analysis.metrics import run_errors
    from fgsar.estimators import default_options, ekf
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(SCENARIO).truncated(DURATION_S)
    sims = [simulate(scen, receiver, s)[:2] for s in seeds]
    out = {}
    for name in ESTIMATORS:
        errs = [run_errors(e, tr) for (_, tr), e in zip(sims, ekf.run([m for m, _ in sims], default_options(name, receiver)))]
        err = np.stack([r.position_n_m for r in errs])
        cov = np.stack([r.position_cov_n_m2 for r in errs])
        nees = np.einsum("rni,rni->rn", err, np.linalg.solve(cov, err[..., None])[..., 0])
        out[name] = (errs[0].time_s, err, np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1)), nees)
    return receiver, out


def _slope(t, y):
    """Least-squares slope of y(t)."""
    A = np.stack([t, np.ones_like(t)], axis=1)
    return float(np.linalg.lstsq(A, y, rcond=None)[0][0])


def _figures(t, err, sig, nees):
    from fgsar.units import FT_M

    bins = np.maximum(np.ceil((t - t[0]) / BIN_S - 1e-9).astype(int) - 1, 0)  # (0, 100], (100, 200], ...
    per_bin = []
    for b in np.unique(bins):
        sel = bins == b
        e, s = err[:, sel], sig[:, sel]
        mean = e.mean(axis=(0,)).mean(axis=0)  # the Monte Carlo mean error, averaged over the bin
        se = e.mean(axis=1).std(axis=0, ddof=1) / np.sqrt(e.shape[0])
        per_bin.append({"from_s": float(b * BIN_S), "mean_error_ned_ft": (mean / FT_M).round(3).tolist(),
                        "mean_error_se_ned_ft": (se / FT_M).round(3).tolist(),
                        "rms_error_ned_ft": (np.sqrt((e**2).mean(axis=(0, 1))) / FT_M).round(3).tolist(),
                        "rms_sigma_ned_ft": (np.sqrt((s**2).mean(axis=(0, 1))) / FT_M).round(3).tolist(),
                        "position_nees": round(float(nees[:, sel].mean()), 3)})
    fit = (t - t[0]) >= FIT_FROM_S
    tf = (t[fit] - t[0]) / 1000.0

    def slopes(idx):
        e2 = (err[idx][:, fit] ** 2).sum(-1).mean(0)
        s2 = (sig[idx][:, fit] ** 2).sum(-1).mean(0)
        return _slope(tf, np.sqrt(e2) / FT_M), _slope(tf, np.sqrt(s2) / FT_M)

    runs = err.shape[0]
    se, ss = slopes(np.arange(runs))
    rng = np.random.default_rng(0)
    boot = np.array([slopes(rng.integers(0, runs, runs)) for _ in range(1000)])
    first = [b for b in per_bin if b["from_s"] >= FIT_FROM_S][0]
    last = per_bin[-1]
    ratio = lambda b: float(np.linalg.norm(b["rms_error_ned_ft"]) / np.linalg.norm(b["rms_sigma_ned_ft"]))  # noqa: E731
    reproduced = se > 0 and se > 2.0 * boot[:, 0].std(ddof=1) and ratio(last) > 1.2 * ratio(first)
    return {"runs": runs, "bins": per_bin,
            "rms_error_slope_ft_per_1000s": round(se, 3), "rms_error_slope_se": round(float(boot[:, 0].std(ddof=1)), 3),
            "rms_sigma_slope_ft_per_1000s": round(ss, 3), "rms_sigma_slope_se": round(float(boot[:, 1].std(ddof=1)), 3),
            "error_over_sigma_first_bin": round(ratio(first), 3), "error_over_sigma_last_bin": round(ratio(last), 3),
            "anomaly_reproduced": bool(reproduced)}


def run():
    t0 = time.perf_counter()
    tasks = [(rx, SEEDS[i:i + BLOCK]) for rx in RECEIVERS for i in range(0, len(SEEDS), BLOCK)]
    with get_context("spawn").Pool(2) as pool:
        parts = pool.map(_block, tasks)
    cases = []
    for rx in RECEIVERS:
        for name in ESTIMATORS:
            got = [p[name] for r, p in parts if r == rx]
            t = got[0][0]
            err, sig, nees = (np.concatenate([g[i] for g in got]) for i in (1, 2, 3))
            cases.append({"case": f"{rx}/{name}", "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan")}
                         | _figures(t, err, sig, nees))
    seconds = time.perf_counter() - t0
    cases.append({"case": "wall time", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("probe-paper-error-growth", cases, notes=__doc__.split("A measurement, not a decision; ")[1])


if __name__ == "__main__":
    print(run().read_text())
