"""Targeting with the graph estimators on the default U-2 scenario (issue 18's open acceptance
items). A pre-registered comparison: this protocol was committed before its first run
(2026-12-17); the code that computes its figures is the study report's (``analysis.report
.summarize``, ``analysis.verdict``), so the figures are the ones a user's ``fgsar report`` shows.

- mission: ``scenarios/u2_racetrack.toml`` as shipped (two 10 Hz collections, 375-435 s and
  570-630 s, the terrain-height constraint on), cut at 700 s; all three receivers;
- seeds: 90001-90100, the targeting study's evaluation seeds (its EKF / ekf-paper figures on the
  same seeds are in ``targeting.json``; nothing was tuned on them);
- estimators: ``ekf``, ``ekf-paper``, ``batch``, ``isam2`` (online answer and smoothed), all on
  every run, through ``fgsar study`` (one run file per receiver and seed);
- order and stopping: the runs go in blocks of 10 seeds, each block all three receivers; the
  figures use every complete block when the analysis is run. The number of blocks is set by the
  session's time (2 cores), not by the results; the run count is reported with every figure;
- figures per receiver and estimator: RMS target error per NED axis and 3-D after set 1 and set 2
  (first epoch at or after each collection's last sample; the smoothers after set 2 only), mean
  target NEES after set 2 with its 95 % band, aircraft RMS 3-D position over the window and its
  NEES; per graph estimator against each EKF on the same runs: the RMS ratio with its paired
  95 % BCa interval (``analysis.metrics.paired_rms_ratio``), aircraft and target after each set;
- decision rules, written before the runs:
  (a) graph vs ``ekf-paper``: "better" where the interval lies below 1, "worse" above, "tie"
      where it holds 1, per figure; the brief expects better for the target and the aircraft;
  (b) batch vs the full ``ekf``, target after set 2: the linear-Gaussian expectation is a tie
      (for a static target the full-order filter's final estimate holds the smoother's
      information); a ratio whose interval excludes 1 is reported as a difference between the two
      estimators' models or linearizations, with the sigma ratio of the two on the same runs;
  (c) issue 18's acceptance for these estimators: target NEES after set 2 inside its band;
  a miss is reported as a miss.
- added 2026-12-20, after the runs of afc8e64, descriptive only (no rule reads it): per cell the
  variance of the runs' target NEES after set 2 (6 for chi-square(3)) and a BCa 95 % interval of
  their mean (``analysis.metrics.mean_interval``), to show whether a mean outside the band comes
  with a spread wider than the band assumes, and per NED axis the mean squared target error over
  the mean variance after set 2 (1 where the sigmas are right), and the same ratio for the
  aircraft position and velocity during each collection. Rule (c) stays the band.
  ``analyse(out_dir)`` recomputes every figure from a study directory's run files.

``--quick``: one block of 2 seeds into a temporary directory; its figures mean nothing.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 700.0
SEED0 = 90001
SEEDS = 100
BLOCK = 10
#: When this ran (2026-12-17, the stored ``targeting-graph.json``) "ekf" was the EKF without IMU-bias
#: states, ``ekf-white-bias`` since; run today, "ekf" is the full-order EKF.
ESTIMATORS = "ekf,ekf-paper,batch,isam2"


def run_blocks(out_dir, seeds=SEEDS, block=BLOCK, workers=2):
    """Run the study in blocks of ``block`` seeds (every receiver per block), resuming."""
    for s0 in range(SEED0, SEED0 + seeds, block):
        cmd = [sys.executable, "-m", "fgsar", "study", str(SCENARIO), "--estimators", ESTIMATORS,
               "--runs", str(min(block, SEED0 + seeds - s0)), "--seed0", str(s0), "--duration", str(DURATION_S),
               "--workers", str(workers), "--out", str(out_dir)]
        print(" ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, check=True)


def complete_seeds(out_dir, block=BLOCK):
    """Seeds of the complete blocks: every receiver has a run file for every seed of the block."""
    runs = Path(out_dir) / "runs"
    have = [{int(p.stem.split("-")[1]) for p in (runs / r).glob("run-*.h5")} for r in ("sgps", "dgps", "cpgps")]
    both = set.intersection(*have) if all(have) else set()
    out = []
    for s0 in range(SEED0, SEED0 + SEEDS, block):
        blk = set(range(s0, s0 + block))
        if not blk <= both:
            break
        out.extend(sorted(blk))
    return out


def _f(x):
    return None if x is None else [round(float(v), 4) for v in x]


@contextlib.contextmanager
def _view(out_dir, seeds):
    """A temporary study directory holding only the run files of ``seeds`` (symbolic links)."""
    import shutil

    with tempfile.TemporaryDirectory() as tmp:
        view = Path(tmp)
        (view / "runs").mkdir()
        shutil.copy(Path(out_dir) / "study.json", view / "study.json")
        for r in ("sgps", "dgps", "cpgps"):
            (view / "runs" / r).mkdir()
            for s in seeds:
                (view / "runs" / r / f"run-{s:05d}.h5").symlink_to(Path(out_dir).resolve() / "runs" / r / f"run-{s:05d}.h5")
        yield view


def collection_navigation(view):
    """Per receiver and estimator, for each SAR collection of the scenario (its samples' span): the
    mean squared aircraft position and velocity error over the mean variance per NED axis (1 where
    the sigmas are right; descriptive, added 2026-12-20)."""
    from analysis.report import _errors
    from fgsar.scenario import load_scenario
    from fgsar.study.montecarlo import load_study

    spans = [(lk.time_s, lk.time_s + (lk.count - 1) * lk.interval_s) for lk in load_scenario(SCENARIO).sar.looks]
    runs, _ = load_study(view)
    cases = []
    for rcv, items in runs.items():
        for name in [n for n in items[0][0] if n in ESTIMATORS.split(",")]:
            errs = [_errors(res[name]) for res, _ in items if name in res]
            t = errs[0].time_s
            out = {}
            for i, (a, b) in enumerate(spans):
                w = (t >= a) & (t <= b)
                def ratio(e, s, w=w):
                    return _f(np.mean(np.stack([x[w] for x in e]) ** 2, axis=(0, 1))
                              / np.mean(np.stack([x[w] for x in s]) ** 2, axis=(0, 1)))

                out[f"collection_{i + 1}"] = {
                    "position_sq_over_var_ned": ratio([r.position_n_m for r in errs], [r.position_sigma_m for r in errs]),
                    "velocity_sq_over_var_ned": ratio([r.velocity_n_mps for r in errs], [r.velocity_sigma_mps for r in errs])}
            cases.append({"case": f"{rcv}/{name} navigation during the collections", "median_s": 0.0, "min_s": 0.0,
                          "max_s": 0.0, "runs": len(errs), **out})
    return cases


def figures(out_dir, seeds):
    """The protocol's figures from the study directory, using only ``seeds``."""
    from analysis.metrics import mean_interval
    from analysis.report import summarize
    from analysis.verdict import PAIRED_KEYS, verdict

    with _view(out_dir, seeds) as view:  # only the complete blocks
        rows, meta, _, _ = summarize(view)
        nav = collection_navigation(view)
    cases = []
    for rcv, ests in rows.items():
        for name, r in ests.items():
            case = {"case": f"{rcv}/{name}", "median_s": r["compute_time_s"], "min_s": r["compute_time_s"],
                    "max_s": r["compute_time_s"], "runs": r["runs"],
                    "aircraft_rms_3d_ft": round(float(r["rms_position_ft"]), 3),
                    "position_nees": round(float(r["position_nees"]), 3), "nees_band": _f(r["nees_band"])}
            for k in ("rms_initial_ft", "rms_final_ft", "initial_ft", "final_ft", "improvement_pct", "target_nees"):
                if k in r:
                    case[k] = np.round(np.asarray(r[k], dtype=float), 3).tolist()
            if "target_nees_runs" in r:  # descriptive (added 2026-12-20): the runs' own spread
                x = np.asarray(r["target_nees_runs"], dtype=float)
                case["target_nees_run_variance"] = round(float(np.var(x, ddof=1)), 3)  # chi-square(3): 6
                case["target_nees_bootstrap95"] = _f(mean_interval(x)[1:])
                case["target_sq_over_var_ned"] = _f(r["target_sq_over_var_ned"])
            for base, key in PAIRED_KEYS.items():
                if key in r:
                    case[f"over_{base}"] = {k: _f(v) if isinstance(v, tuple) else v for k, v in r[key].items()}
            cases.append(case)
    records, sentences = verdict(rows, True)  # the protocol's scenario is the paper's racetrack
    cases.append({"case": "verdict", "median_s": 0.0, "min_s": 0.0, "max_s": 0.0, "seeds": [seeds[0], seeds[-1]],
                  "runs_per_receiver": len(seeds), "sentences": sentences,
                  "records": json.loads(json.dumps(records, default=lambda o: _f(o) if isinstance(o, tuple) else float(o)))})
    return cases + nav


def run(quick=False, out_dir=None):
    if quick:
        with tempfile.TemporaryDirectory() as tmp:
            run_blocks(Path(tmp) / "study", seeds=2, block=2, workers=2)
            cases = figures(Path(tmp) / "study", [SEED0, SEED0 + 1])
        return write("targeting-graph-quick", cases, notes=__doc__)
    out_dir = Path(out_dir or Path(tempfile.gettempdir()) / "fgsar-targeting-graph")
    run_blocks(out_dir)
    return analyse(out_dir)


def analyse(out_dir):
    """Figures from the complete blocks so far (the stopping rule above)."""
    return write("targeting-graph", figures(out_dir, complete_seeds(out_dir)), notes=__doc__)
