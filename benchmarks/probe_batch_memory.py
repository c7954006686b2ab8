"""Probe (issue 20): the batch smoother's peak memory, with one elimination alive at a time and
the IMU factors compensated a block of intervals at a time.

Pre-registered: this protocol was committed before its runs. Why: issue 20's goal is a batch
peak of 0.6 GiB at 3,700 s and 2 GiB at 14,800 s; ``graph.json`` (2026-12-20) had 1.11 and
2.84 GiB, but its 3,700 s figure is the process's peak with iSAM2 run after the batch. Measured
in development (2026-12-20, sgps 3,700 s, seed 6000, ``/proc/self/status`` between the stages):
imports 117 MiB, simulation 250 MiB peak, EKF no more; the batch then peaked at 737 MiB: the
first QR elimination +200 MiB, the rebuild of the IMU factors at the new trajectory +180 MiB of
transient arrays (every interval's samples compensated in one vectorized pass; released, as
``malloc_trim`` showed), and the second elimination made while the first was still referenced.
The change: the Gauss-Newton loops drop their last elimination before making the next
(``batch._relinearizing_gauss_newton``, ``solve._gauss_newton``), and the IMU factors are
compensated ``PREPARE_INTERVALS`` (256) intervals at a time (``ImuRows.prepare_block``), at the
build and at each rebuild. The arithmetic per sample is the same; the within-interval sums are
taken within a block, so the answers may move by rounding.

- code: ``BASE_COMMIT`` and the working tree, each in its own fresh process, alternated; missions:
  ``benchmarks.bench_graph``'s, seed 6000, sgps 3,700 s (REPEAT 3 repetitions) and sgps
  14,800 s (REPEAT_LONG 2);
- figures: the process's peak RSS (``ru_maxrss``) after the EKF and after the batch (imports,
  simulation, EKF and batch), the batch's time, the per-repetition ratios new over base and
  their medians; the answers' largest differences (positions, targets, position sigmas);
- decision rule: the change stays if the peak after the batch is at most 0.85 of the base's at
  both lengths, the batch's time ratio is below 1.03 at both, every position and target
  difference below 1e-6 m and the position sigmas within 1e-6 relative; otherwise it is
  reverted. Reported either way. Issue 20's goal is then judged on ``graph.json`` rerun, whose
  3,700 s case will report the peak through the batch beside the whole process's.

Outcome (2026-12-20, fifteenth session, 7.1 min; ``benchmarks/results/probe-batch-memory.json``):
the rule was met and the change stays. Peak through the batch, sgps 3,700 s 737 -> 530 MiB (ratio
0.718), 14,800 s 2,487 -> 1,651 MiB (0.664); batch time 8.29 -> 7.34 s (ratio 0.825) and 42.1 ->
35.0 s (0.831), faster too (not predicted; smaller transient arrays, not profiled); answers within
2.4e-8 m (targets 1.7e-8 m), position sigmas within 1.2e-10 relative.

``python -m benchmarks.probe_batch_memory`` writes ``benchmarks/results/probe-batch-memory.json``.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks.probe_coarse_preintegration import alternated, write_decision

BASE_COMMIT = "a9892d6"
SEED, REPEAT, REPEAT_LONG = 6000, 3, 2
CASES = ("sgps:3700", "sgps:14800")
MEMORY_LIMIT, TIME_LIMIT, ANSWER_TOL_M, SIGMA_TOL_REL = 0.85, 1.03, 1e-6, 1e-6


def _one(case, out_path):
    """In a fresh process on the code on ``sys.path``: simulate ``case`` (receiver:duration), run
    the EKF and the batch; the peak RSS after each, the batch's time and its answers."""
    import resource

    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    from benchmarks.bench_graph import _scenario
    from fgsar.estimators import estimate
    from fgsar.simulation.simulate import simulate

    receiver, duration = case.split(":")
    m, _, _ = simulate(_scenario(float(duration)), receiver, SEED)
    (e,) = estimate(m, "ekf")
    peak_ekf = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    (b,) = estimate(m, "batch", init=e)
    t_batch = time.perf_counter() - t0
    peak_batch = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    np.savez(out_path, peak_ekf_mib=peak_ekf, peak_batch_mib=peak_batch, batch_s=t_batch,
             position_e_m=b.position_e_m, target_position_e_m=b.target_position_e_m,
             position_cov_n_m2=b.position_cov_n_m2)


def _differences(new, base):
    sig_n = np.sqrt(np.trace(new["position_cov_n_m2"], axis1=1, axis2=2))
    sig_b = np.sqrt(np.trace(base["position_cov_n_m2"], axis1=1, axis2=2))
    return {"position_max_m": float(np.max(np.linalg.norm(new["position_e_m"] - base["position_e_m"], axis=-1))),
            "target_max_m": float(np.max(np.abs(new["target_position_e_m"] - base["target_position_e_m"]), initial=0.0)),
            "position_sigma_rel_max": float(np.max(np.abs(sig_n / sig_b - 1.0)))}


def run(quick=False):
    t0 = time.perf_counter()
    cases, keep = [], True
    runs = {}
    for case in CASES:
        reps = 1 if quick else (REPEAT if case == CASES[0] else REPEAT_LONG)
        runs.update(alternated(_one, {"SEED": SEED}, (case,), reps, BASE_COMMIT))
    for case, res in runs.items():
        get = lambda lab, key, res=res: np.array([float(d[key]) for d in res[lab]])  # noqa: E731
        mem = get("new", "peak_batch_mib") / get("base", "peak_batch_mib")
        tim = get("new", "batch_s") / get("base", "batch_s")
        diff = _differences(res["new"][-1], res["base"][-1])
        out = {"case": f"{case.replace(':', ', ')} s batch", "median_s": float(np.median(get("new", "batch_s"))),
               "min_s": float(get("new", "batch_s").min()), "max_s": float(get("new", "batch_s").max()),
               "base_median_s": float(np.median(get("base", "batch_s"))),
               "times_s": {lab: get(lab, "batch_s").tolist() for lab in res},
               "time_ratio_new_over_base": float(np.median(tim)),
               "peak_after_ekf_mib": {lab: get(lab, "peak_ekf_mib").tolist() for lab in res},
               "peak_after_batch_mib": {lab: get(lab, "peak_batch_mib").tolist() for lab in res},
               "memory_ratio_new_over_base": float(np.median(mem)),
               "limits": {"memory": MEMORY_LIMIT, "time": TIME_LIMIT, "answer_m": ANSWER_TOL_M,
                          "sigma_rel": SIGMA_TOL_REL},
               "max_difference": diff}
        if (out["memory_ratio_new_over_base"] > MEMORY_LIMIT or out["time_ratio_new_over_base"] >= TIME_LIMIT
                or diff["position_max_m"] >= ANSWER_TOL_M or diff["target_max_m"] >= ANSWER_TOL_M
                or diff["position_sigma_rel_max"] >= SIGMA_TOL_REL):
            keep = False
        cases.append(out)
    return write_decision("probe-batch-memory", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
