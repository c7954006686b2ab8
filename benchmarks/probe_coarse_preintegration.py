"""Probe (issue 20): two equivalent samples per block of ten IMU increments, against every sample.

Pre-registered: this protocol was committed before its runs. Why: the preintegration is the
largest Python cost the graph estimators share (cProfile, sgps 1,200 s, 2026-12-17: 240,000
``integrateMeasurement`` calls in the batch, 2.5 s of a 14.7 s profiled run on a busy machine;
iSAM2 preintegrates every epoch online). ``factors.imu.coarse_samples`` hands GTSAM two samples
per block of ``GraphOptions.imu_block_samples`` increments that reproduce the block's rotation,
velocity and position increments (tested to 1e-8); only the noise propagation's discretisation
changes (under 2 % of the preintegrated covariance's diagonal at blocks of ten, tested).

- missions: ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s;
- estimators: batch (from one shared EKF run), iSAM2 (online and smoothed), fixed-lag (60 s),
  each with ``imu_block_samples`` 1 (every sample, as before) and 10, alternated in one process,
  REPEAT repetitions; figures: the median time of each, the median of the per-repetition ratio
  (10 over 1), iSAM2's and fixed-lag's per-epoch median and p99, and the answers' largest
  differences (aircraft position and velocity over the epochs, final target position, the
  target's change over its own sigma, the position sigmas' relative change);
- decision rule: blocks of ten stay the default if the batch's median ratio is below 0.95, no
  estimator's median ratio exceeds 1.05, and every answer moves by less than 1 cm in position
  and 1 % of the target's sigma; otherwise the default goes back to 1. Reported either way.

``python -m benchmarks.probe_coarse_preintegration`` writes
``benchmarks/results/probe-coarse-preintegration.json``.
"""

from __future__ import annotations

import dataclasses
import time
from multiprocessing import get_context

import numpy as np

from benchmarks.harness import write

SEED, DURATION_S, REPEAT = 6000, 1200.0, 3
BLOCKS = (1, 10)
ESTIMATORS = ("batch", "isam2", "fixed-lag")


def _differences(a, b):
    """Largest differences between Estimates ``a`` and ``b`` (b the reference)."""
    sig_a = np.sqrt(np.diagonal(a.position_cov_n_m2, axis1=1, axis2=2))
    sig_b = np.sqrt(np.diagonal(b.position_cov_n_m2, axis1=1, axis2=2))
    dt = a.target_position_e_m[-1] - b.target_position_e_m[-1]
    tsig = np.sqrt(np.trace(b.target_cov_e_m2[-1], axis1=-2, axis2=-1))
    return {"position_max_mm": float(np.max(np.linalg.norm(a.position_e_m - b.position_e_m, axis=1)) * 1e3),
            "velocity_max_mmps": float(np.max(np.linalg.norm(a.velocity_e_mps - b.velocity_e_mps, axis=1)) * 1e3),
            "target_max_mm": float(np.max(np.linalg.norm(dt, axis=-1)) * 1e3),
            "target_over_sigma": float(np.max(np.linalg.norm(dt, axis=-1) / tsig)),
            "position_sigma_rel_max": float(np.nanmax(np.abs(sig_a / sig_b - 1.0)))}


def _case(receiver):
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    (e,) = estimate(m, "ekf")
    times = {(n, b): [] for n in ESTIMATORS for b in BLOCKS}
    epochs = {(n, b): [] for n in ESTIMATORS[1:] for b in BLOCKS}
    answers = {}
    for _ in range(REPEAT):
        for name in ESTIMATORS:
            for b in BLOCKS:
                opts = dataclasses.replace(GraphOptions(), imu_block_samples=b)
                t0 = time.perf_counter()
                out = estimate(m, name, opts, init=e) if name == "batch" else estimate(m, name, opts)
                times[name, b].append(time.perf_counter() - t0)
                if name != "batch":
                    ept = out[0].epoch_compute_time_s
                    epochs[name, b].append((float(np.median(ept)) * 1e3, float(np.percentile(ept, 99)) * 1e3))
                answers[name, b] = out
    cases = []
    for name in ESTIMATORS:
        ratio = float(np.median(np.array(times[name, 10]) / np.array(times[name, 1])))
        case = {"case": f"{receiver} 1,200 s {name}", "median_s": float(np.median(times[name, 10])),
                "min_s": float(min(times[name, 10])), "max_s": float(max(times[name, 10])),
                "every_sample_s": float(np.median(times[name, 1])), "times_s": {str(b): times[name, b] for b in BLOCKS},
                "ratio_10_over_1": ratio}
        if name != "batch":
            for b in BLOCKS:
                ep = np.array(epochs[name, b])
                case[f"epoch_ms_block{b}"] = {"median": float(np.median(ep[:, 0])), "p99": float(np.median(ep[:, 1]))}
        for i, (a, ref) in enumerate(zip(answers[name, 10], answers[name, 1])):
            label = ("online", "smoothed")[i] if name == "isam2" else "answer"
            case[f"differences_{label}"] = _differences(a, ref)
        cases.append(case)
    return cases


def run(quick=False):
    import platform

    t0 = time.perf_counter()
    with get_context("spawn").Pool(1) as pool:
        cases = [c for rx in ("sgps", "cpgps") for c in pool.apply(_case, (rx,))]
    keep = all(c["ratio_10_over_1"] <= 1.05 for c in cases) and all(
        c["ratio_10_over_1"] < 0.95 for c in cases if c["case"].endswith("batch"))
    for c in cases:
        for k, d in c.items():
            if k.startswith("differences_") and (d["position_max_mm"] >= 10.0 or d["target_over_sigma"] >= 0.01):
                keep = False
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "keep_blocks_of_ten": bool(keep), "machine_note": platform.processor() or platform.machine()})
    return write("probe-coarse-preintegration", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
