"""Probe (issue 20): the IMU factors' new preintegration against the previous code's.

Pre-registered: this protocol was committed before its runs. Amended before any run (2026-12-17):
the first version compared ``imu_block_samples`` 1 and 10 within the new code, but the block
compensation landed before the run (``factors.imu.raw_blocks``), so 1 there is no longer the
previous path; the comparison is now the previous code itself against the new.

Why: the preintegration is the largest Python cost the graph estimators share (cProfile, sgps
1,200 s, 2026-12-17: 240,000 ``integrateMeasurement`` calls in the batch, 2.5 s of a 14.7 s
profiled run on a busy machine; iSAM2 compensates and preintegrates every epoch online, 1-2 ms
an epoch). The new code hands GTSAM two samples per block of ten increments that reproduce the
block's rotation, velocity and position increments (tested to 1e-8), from blocks computed once
per Mission and compensated per guess at the block level (tested against the per-sample
compensation to 7e-9 rad, 4e-7 m, 1e-7 m/s in a turn); the noise propagation's discretisation
changes (0.07 % of the preintegrated covariance's diagonal).

- code: ``BASE_COMMIT`` (the session's start, every sample preintegrated) and the working tree,
  each in its own process, alternated, REPEAT repetitions;
- missions: ``benchmarks.bench_graph``'s, seed 6000, sgps and cpgps, 1,200 s;
- estimators: batch (from the EKF run in the same process), iSAM2 (online and smoothed),
  fixed-lag (60 s); figures: the median time of each, the median of the per-repetition ratio
  (new over base), iSAM2's and fixed-lag's per-epoch median and p99, and the answers' largest
  differences (aircraft position and velocity over the epochs, final target position, the
  target's change over its own sigma, the position sigmas' relative change);
- decision rule: the new preintegration stays if the batch's median ratio is below 0.95, no
  estimator's median ratio exceeds 1.05, and every answer moves by less than 1 cm in position
  and 1 % of the target's sigma; otherwise ``imu_block_samples`` and the block compensation are
  reverted. Reported either way.

Run 2026-12-17 (9 min; ``benchmarks/results/probe-coarse-preintegration.json``): batch 0.76
(sgps) and 0.91 (cpgps), iSAM2 1.10 and 1.08, fixed-lag 0.99 and 1.05; the rule failed on iSAM2
and the default went back to every sample. Blocks of ten were the new code's default then; since,
the new side asks for them explicitly (``imu_block_samples`` 10), so the probe still compares them.

``python -m benchmarks.probe_coarse_preintegration`` writes
``benchmarks/results/probe-coarse-preintegration.json``.
"""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

ROOT = Path(__file__).resolve().parents[1]
BASE_COMMIT = "6e2431d"
SEED, DURATION_S, REPEAT = 6000, 1200.0, 3
ESTIMATORS = ("batch", "isam2", "fixed-lag")
RECEIVERS = ("sgps", "cpgps")


def _differences(a, b):
    """Largest differences between answers ``a`` and ``b`` (dicts of arrays; b the reference)."""
    sig_a = np.sqrt(np.diagonal(a["position_cov_n_m2"], axis1=1, axis2=2))
    sig_b = np.sqrt(np.diagonal(b["position_cov_n_m2"], axis1=1, axis2=2))
    dt = a["target_position_e_m"][-1] - b["target_position_e_m"][-1]
    tsig = np.sqrt(np.trace(b["target_cov_e_m2"][-1], axis1=-2, axis2=-1))
    return {"position_max_mm": float(np.max(np.linalg.norm(a["position_e_m"] - b["position_e_m"], axis=1)) * 1e3),
            "velocity_max_mmps": float(np.max(np.linalg.norm(a["velocity_e_mps"] - b["velocity_e_mps"], axis=1)) * 1e3),
            "target_max_mm": float(np.max(np.linalg.norm(dt, axis=-1)) * 1e3),
            "target_over_sigma": float(np.max(np.linalg.norm(dt, axis=-1) / tsig)),
            "position_sigma_rel_max": float(np.nanmax(np.abs(sig_a / sig_b - 1.0)))}


def _one(receiver, out_path):
    """In a fresh process on the code on ``sys.path``: the three estimators on the mission; writes
    their times, per-epoch times and answers to ``out_path`` (npz)."""
    import dataclasses

    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(_scenario(DURATION_S), receiver, SEED)
    (e,) = estimate(m, "ekf")
    opts = GraphOptions()
    if hasattr(opts, "imu_block_samples"):  # the new code: blocks of ten (its default when the probe ran)
        opts = dataclasses.replace(opts, imu_block_samples=10)
    out = {}
    for name in ESTIMATORS:
        t0 = time.perf_counter()
        ests = estimate(m, name, opts, init=e) if name == "batch" else estimate(m, name, opts)
        out[f"{name}/time_s"] = np.array(time.perf_counter() - t0)
        for label, est in zip(("online", "smoothed") if name == "isam2" else ("answer",), ests):
            for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m", "target_cov_e_m2",
                        "epoch_compute_time_s"):
                out[f"{name}/{label}/{key}"] = np.asarray(getattr(est, key))
    np.savez(out_path, **out)


def _run_in(root, receiver, out_path, script):
    """Run a script in a fresh process with ``root``'s code first on the path."""
    env = dict(os.environ, PYTHONPATH=str(root))
    subprocess.run([sys.executable, str(script), receiver, str(out_path)], env=env, check=True, cwd=root)


def alternated(one, constants, receivers, repeat, base_commit):
    """``one(receiver, out_path)`` (a module-level function writing an npz) run in fresh processes
    on ``base_commit``'s code and on this tree's, alternated, ``repeat`` times per receiver, with
    ``constants`` (name -> value) defined for it. Returns ``{receiver: {"base": [npz dicts],
    "new": [...]}}``."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        script = Path(tmp) / "one.py"
        script.write_text("import sys, time\nimport numpy as np\n"
                          + "".join(f"{k} = {v!r}\n" for k, v in constants.items())
                          + inspect.getsource(one) + f"\n{one.__name__}(sys.argv[1], sys.argv[2])\n")
        subprocess.run(["git", "clone", "-q", str(ROOT), str(base)], check=True)
        subprocess.run(["git", "-C", str(base), "checkout", "-q", base_commit], check=True)
        for rx in receivers:
            res = out[rx] = {"base": [], "new": []}
            for r in range(repeat):
                for label, root in (("base", base), ("new", ROOT)):
                    path = Path(tmp) / f"{rx}-{label}-{r}.npz"
                    _run_in(root, rx, path, script)
                    res[label].append(dict(np.load(path)))
    return out


def write_decision(name, doc, cases, t0, keep, base_commit):
    """Append the A/B's decision case (its wall time since ``t0``, ``keep``, the base commit) to
    ``cases`` and write ``benchmarks/results/<name>.json`` with the protocol of ``doc`` (the
    module docstring's part after "Pre-registered: ") as its notes."""
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds, "keep": bool(keep),
                  "base_commit": base_commit})
    return write(name, cases, doc.split("Pre-registered: ")[1].split("``python -m")[0].strip())


def run(quick=False):
    t0 = time.perf_counter()
    cases = []
    keep = True
    runs = alternated(_one, {"DURATION_S": DURATION_S, "SEED": SEED, "ESTIMATORS": ESTIMATORS}, RECEIVERS,
                      1 if quick else REPEAT, BASE_COMMIT)
    for rx, res in runs.items():
        for name in ESTIMATORS:
            tb = np.array([d[f"{name}/time_s"] for d in res["base"]])
            tn = np.array([d[f"{name}/time_s"] for d in res["new"]])
            case = {"case": f"{rx} 1,200 s {name}", "median_s": float(np.median(tn)), "min_s": float(tn.min()),
                    "max_s": float(tn.max()), "base_median_s": float(np.median(tb)),
                    "times_s": {"base": tb.tolist(), "new": tn.tolist()},
                    "ratio_new_over_base": float(np.median(tn / tb))}
            labels = ("online", "smoothed") if name == "isam2" else ("answer",)
            for label in labels:
                new = {k.split("/")[-1]: v for k, v in res["new"][-1].items() if k.startswith(f"{name}/{label}/")}
                old = {k.split("/")[-1]: v for k, v in res["base"][-1].items() if k.startswith(f"{name}/{label}/")}
                d = _differences(new, old)
                case[f"differences_{label}"] = d
                if d["position_max_mm"] >= 10.0 or d["target_over_sigma"] >= 0.01:
                    keep = False
            if name != "batch":
                for label, reps in res.items():
                    ep = np.array([[np.median(x[f"{name}/{labels[0]}/epoch_compute_time_s"]),
                                    np.percentile(x[f"{name}/{labels[0]}/epoch_compute_time_s"], 99)] for x in reps]) * 1e3
                    case[f"epoch_ms_{label}"] = {"median": float(np.median(ep[:, 0])), "p99": float(np.median(ep[:, 1]))}
            if case["ratio_new_over_base"] > 1.05 or (name == "batch" and case["ratio_new_over_base"] >= 0.95):
                keep = False
            cases.append(case)
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "keep_new_preintegration": bool(keep), "base_commit": BASE_COMMIT})
    return write("probe-coarse-preintegration", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(json.dumps(json.loads(run().read_text())["cases"], indent=1))
