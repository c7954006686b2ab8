"""Probe (issue 20): does the study's EKF block (four missions in one vectorized pass) still pay?

Pre-registered: this protocol was committed before its runs. Why: a study of 16 or more runs a
receiver runs its EKFs on blocks of ``EKF_BLOCK_RUNS`` (4) missions (``fgsar.study.montecarlo``),
adopted in the eighth session on a measurement of the EKF of then (dgps 1,200 s, four missions in
one pass 10.8 s against 35.4 s one by one). The EKF has been made cheaper since (the strapdown
steps, ``probe-ekf-steps.json``) and the SAR collections came in (600 samples a collection, each
splitting a strapdown block), and the study benchmark of 2026-12-20 (``study.json``, one
repetition) ran its 12 blocked four-estimator runs at 0.89 of the run-by-run rate, the opposite
of the eighth session's 1.29.

- missions: the U-2 scenario cut at 1,200 s (``benchmarks.bench_graph``'s), seeds 6100-6103 (one
  block), sgps, dgps and cpgps; the study's ``ekf`` (default options);
- arms: the four missions one by one (``ekf.run(m)`` four times) and as one block
  (``ekf.run([m0, m1, m2, m3])``), each in its own fresh process (simulation not timed),
  alternated (A B, then B A, ...), REPEAT repetitions per receiver, one BLAS thread, the other
  core idle;
- figures: per receiver, the median of the per-repetition ratio block / one by one of the EKF
  time, the medians of both, and the largest difference of position, velocity and final target
  between the arms;
- decision rule: blocks stay the study's default if the ratio is below 0.90 on every receiver;
  if it is 0.95 or more on any receiver, the study stops blocking its EKFs by default; between,
  they stay and the ratio is reported as marginal. Any difference of 1e-6 m (m/s) or more is a
  defect of the block path whatever the time. Reported either way.
- limitation: a study's workers keep both cores busy; this probe leaves one idle.

``python -m benchmarks.probe_ekf_blocks`` writes ``benchmarks/results/probe-ekf-blocks.json``.
"""

from __future__ import annotations

import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SEEDS = (6100, 6101, 6102, 6103)
DURATION_S, REPEAT = 1200.0, 3
RECEIVERS = ("sgps", "dgps", "cpgps")
ARMS = ("one by one", "block")
KEEP_BELOW, DROP_FROM, ANSWER_TOL = 0.90, 0.95, 1e-6


def _arm(receiver, arm, out_path):
    """In a fresh process: simulate the block's missions, then time the EKF on them as ``arm``."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import default_options, ekf
    from fgsar.simulation.simulate import simulate

    missions = [simulate(_scenario(DURATION_S), receiver, s)[0] for s in SEEDS]
    opts = default_options("ekf", receiver)  # the study's
    t0 = time.perf_counter()
    ests = [ekf.run(m, opts) for m in missions] if arm == "one by one" else ekf.run(missions, opts)
    wall = time.perf_counter() - t0
    np.savez(out_path, time_s=wall, position_e_m=np.stack([e.position_e_m for e in ests]),
             velocity_e_mps=np.stack([e.velocity_e_mps for e in ests]),
             target_position_e_m=np.stack([e.target_position_e_m[-1] for e in ests]))


def _fresh(receiver, arm, tmp):
    path = os.path.join(tmp, f"{receiver}-{arm.replace(' ', '_')}.npz")
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        pool.submit(_arm, receiver, arm, path).result()
    return dict(np.load(path))


def run():
    t_start = time.perf_counter()
    cases, verdicts = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for rx in RECEIVERS:
            res = {a: [] for a in ARMS}
            for rep in range(REPEAT):
                for arm in (ARMS if rep % 2 == 0 else ARMS[::-1]):
                    res[arm].append(_fresh(rx, arm, tmp))
            t1 = np.array([float(d["time_s"]) for d in res["one by one"]])
            tb = np.array([float(d["time_s"]) for d in res["block"]])
            a, b = res["block"][-1], res["one by one"][-1]
            diff = {k: float(np.max(np.abs(a[k] - b[k]))) for k in ("position_e_m", "velocity_e_mps", "target_position_e_m")}
            ratio = float(np.median(tb / t1))
            verdicts.append((ratio, max(diff.values())))
            cases.append({"case": f"{rx} 1,200 s ekf, 4 missions", "median_s": float(np.median(tb)),
                          "min_s": float(tb.min()), "max_s": float(tb.max()),
                          "one_by_one_median_s": float(np.median(t1)),
                          "times_s": {"one by one": t1.tolist(), "block": tb.tolist()},
                          "ratio_block_over_one_by_one": ratio, "max_difference": diff})
    worst = max(r for r, _ in verdicts)
    defect = any(d >= ANSWER_TOL for _, d in verdicts)
    decision = ("keep blocks" if worst < KEEP_BELOW else "stop blocking" if worst >= DROP_FROM
                else "keep blocks (marginal)")
    wall = time.perf_counter() - t_start
    cases.append({"case": "decision", "median_s": wall, "min_s": wall, "max_s": wall, "decision": decision,
                  "worst_ratio": worst, "answers_defect": defect})
    return write("probe-ekf-blocks", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(Path(run()).read_text())
