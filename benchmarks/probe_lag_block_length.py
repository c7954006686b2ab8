"""Probe (issue 20): the fixed-lag smoother's marginalization block, 10 s against 30 s and 60 s.

Pre-registered: this protocol was committed before its runs. Why: GTSAM's
IncrementalFixedLagSmoother re-orders and re-eliminates its whole window at every update that
marginalizes (``docs/upstream.md``), so the smoother's marginalization costs about the number of
blocks times the window's length: with blocks of ``b`` seconds and a 60 s lag, 1,200 / b blocks
over windows of 60 to 60 + b seconds. ``probe_lag_blocks`` (2026-12-17, seed 6000) measured 30 s
blocks at 0.847 (sgps) and 0.956 (cpgps) of the 10 s blocks' time, and its rule (below 0.95 on
both) failed on cpgps. A development look on the tuning seed 1001 (1,200 s, one process, the
three lengths alternated, two passes): the fixed-lag smoother sgps 4.25 / 4.81 s at 10 s, 4.00 /
4.52 at 30 s, 3.85 / 4.17 at 60 s; cpgps 5.04 / 4.70, 4.20 / 4.18, 3.75 / 4.93; p99 epoch 19-26
ms at 10 s and 30 s, 25-29 ms at 60 s (a block's marginalization is the smoother's longest
update, and it grows with the window); answers within 4.5e-7 m of the 10 s blocks'. The block is
an option (``GraphOptions.lag_marginalize_every_s``), so one code runs all three.

- code: the working tree (the protocol's commit), one fresh process per repetition and receiver,
  REPEAT (4) repetitions; the mission: the U-2 scenario, seed 7441 (not used before), 1,200 s,
  sgps and cpgps; in each process, on the same mission, for each block length (10, 30, 60 s; the
  order rotated from one repetition to the next): the fixed-lag smoother alone (as
  ``benchmarks.bench_graph`` runs it) and iSAM2 with the fixed-lag smoother on one builder
  (``isam2_and_fixed_lag`` without the smoothed answer, the study's path);
- figures: per length, the fixed-lag smoother's ``compute_time_s`` and p99 epoch, the pair's wall
  time, the medians of the per-repetition ratios to the 10 s blocks', and the answers' largest
  differences from the 10 s blocks' (errors against the same truth: position, velocity, target,
  position and target sigmas);
- decision rule: a length passes if, on both receivers, the fixed-lag smoother's median ratio is
  below 0.95, the pair's below 0.98, the median p99 epoch at most 30 ms (iSAM2's latency goal in
  issue 20), and every answer is within 1e-5 m in position and target, 1e-6 m/s in velocity and
  1e-5 relative in the sigmas. The default becomes the passing length with the lower fixed-lag
  ratio (the mean over the two receivers); if neither passes, 10 s stays. Reported either way.

Outcome (2026-12-24, 273 s on 2 cores, calibration 27.7 / 15.3 / 6.5 ms;
``benchmarks/results/probe-lag-block-length.json``): **60 s passes and became the default (96e9895); 30 s
fails.** Its confirmation on a fresh seed and all three receivers (``probe_lag_block_length_fresh``)
failed on dgps's p99 epoch (39 ms), and the default went back to 10 s. Blocks of 60 s against 10 s: the fixed-lag smoother sgps 0.858 (median 4.44 -> 3.54 s),
cpgps 0.814 (4.99 -> 4.04 s); the pair 0.830 and 0.813; p99 epoch 26.4 and 28.4 ms (10 s: 20.3
and 27.7); answers within 6.7e-9 / 1.3e-8 m (position), 2.7e-8 / 4.6e-7 m (target), sigmas
9e-11 relative. Blocks of 30 s: sgps 0.878 (pair 0.856), cpgps **1.097** (pair 0.963; the
rule: below 0.95 and 0.98), p99 23.1 and 28.3 ms. The window now holds 60 to 120 s.

``python -m benchmarks.probe_lag_block_length`` writes ``benchmarks/results/probe-lag-block-length.json``.
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_online_pair import _differences

SEED, REPEAT, DURATION_S = 7441, 4, 1200.0
RECEIVERS = ("sgps", "cpgps")
LENGTHS_S = (10.0, 30.0, 60.0)
LIMIT_FL, LIMIT_PAIR, LIMIT_P99_MS = 0.95, 0.98, 30.0
FIELDS = {"position_n_m": 1e-5, "target_n_m": 1e-5, "velocity_n_mps": 1e-6}
SIGMAS = {"position_sigma_m": 1e-5, "target_cov_n_m2": 1e-5}
ROOT = Path(__file__).resolve().parents[1]


def _one(receiver, rep, out_path):
    """In a fresh process: every length's two cases, in the rotated order of repetition ``rep``."""
    import importlib

    from analysis.metrics import run_errors
    from fgsar.estimators.graph import GraphOptions
    from fgsar.study.montecarlo import _simulate

    online = importlib.import_module("fgsar.estimators.graph.online")
    _scen, _duration, mission, truth, _report = _simulate("scenarios/u2_racetrack.toml", receiver, SEED, DURATION_S)
    out = {}
    order = [LENGTHS_S[(i + rep) % len(LENGTHS_S)] for i in range(len(LENGTHS_S))]
    for every in order:
        tag = f"{every:g}"
        opts = GraphOptions(lag_s=60.0, lag_marginalize_every_s=every)
        fl = online.fixed_lag(mission, opts)
        out[f"{tag}/fl/time_s"] = np.asarray(fl.compute_time_s)
        out[f"{tag}/fl/p99_ms"] = np.asarray(1e3 * np.percentile(fl.epoch_compute_time_s, 99))
        r = run_errors(fl, truth)
        for key in list(FIELDS) + list(SIGMAS):
            out[f"{tag}/fl/{key}"] = np.asarray(getattr(r, key))
        t0 = time.perf_counter()
        online.isam2_and_fixed_lag(mission, opts, smoothed=False)
        out[f"{tag}/pair/time_s"] = np.asarray(time.perf_counter() - t0)
    np.savez(out_path, **out)


def run(quick=False, seed=SEED, receivers=RECEIVERS, lengths=LENGTHS_S, name="probe-lag-block-length", doc=__doc__):
    """The protocol's runs and decision (``seed``, ``receivers``, ``lengths``: the first the
    reference) written to ``benchmarks/results/<name>.json`` with ``doc``'s protocol."""
    t0 = time.perf_counter()
    repeat = 1 if quick else REPEAT
    runs = {rx: [] for rx in receivers}
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "one.py"
        script.write_text("import sys, time\nimport numpy as np\n"
                          + "".join(f"{k} = {v!r}\n" for k, v in {"SEED": seed, "DURATION_S": DURATION_S,
                                                                   "LENGTHS_S": tuple(lengths), "FIELDS": FIELDS,
                                                                   "SIGMAS": SIGMAS}.items())
                          + inspect.getsource(_one)
                          + "\n_one(sys.argv[1], int(sys.argv[2]), sys.argv[3])\n")
        for rep in range(repeat):
            for rx in receivers:
                path = Path(tmp) / f"{rx}-{rep}.npz"
                subprocess.run([sys.executable, str(script), rx, str(rep), str(path)], cwd=ROOT, check=True,
                               env={**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"})
                runs[rx].append(dict(np.load(path)))
    cases, passing = [], {}
    ref = f"{lengths[0]:g}"
    for every in lengths[1:]:
        tag, ok, ratios = f"{every:g}", True, []
        for rx, reps in runs.items():
            fl = np.array([float(d[f"{tag}/fl/time_s"]) for d in reps])
            fl10 = np.array([float(d[f"{ref}/fl/time_s"]) for d in reps])
            pair = np.array([float(d[f"{tag}/pair/time_s"]) for d in reps])
            pair10 = np.array([float(d[f"{ref}/pair/time_s"]) for d in reps])
            p99 = float(np.median([float(d[f"{tag}/fl/p99_ms"]) for d in reps]))
            r_fl, r_pair = float(np.median(fl / fl10)), float(np.median(pair / pair10))
            last = reps[-1]
            keys = list(FIELDS) + list(SIGMAS)
            diff = _differences({f"fl/{k}": last[f"{tag}/fl/{k}"] for k in keys},
                                {f"fl/{k}": last[f"{ref}/fl/{k}"] for k in keys}, "fl")
            ans_ok = (all(diff[f"{k}_max"] < v for k, v in FIELDS.items())
                      and all(diff[f"{k}_rel_max"] < v for k, v in SIGMAS.items()))
            ok &= r_fl < LIMIT_FL and r_pair < LIMIT_PAIR and p99 <= LIMIT_P99_MS and ans_ok
            ratios.append(r_fl)
            cases.append({"case": f"{rx} 1,200 s, blocks of {tag} s against 10 s", "median_s": float(np.median(fl)),
                          "min_s": float(fl.min()), "max_s": float(fl.max()), "base_median_s": float(np.median(fl10)),
                          "times_s": {"fixed-lag 10 s": fl10.tolist(), f"fixed-lag {tag} s": fl.tolist(),
                                      "pair 10 s": pair10.tolist(), f"pair {tag} s": pair.tolist()},
                          "ratio_fixed_lag": r_fl, "ratio_pair": r_pair, "p99_epoch_ms": p99,
                          "p99_epoch_ms_10s": float(np.median([float(d[f"{ref}/fl/p99_ms"]) for d in reps])),
                          "differences_from_10s": diff})
        if ok:
            passing[every] = float(np.mean(ratios))
    choice = min(passing, key=passing.get) if passing else float(lengths[0])
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "passing_lengths_s": sorted(passing), "default_s": choice})
    return write(name, cases, doc.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
