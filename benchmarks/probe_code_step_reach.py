"""Probe (trust, a measurement: no change and no decision): how large a step of one satellite's
pseudoranges every estimator's screens catch, and what a smaller one costs.

Why: a development look (2026-12-25, tuning seeds 1001-1002, dgps, the U-2 600 s mission, SAR
thinned by 5): one satellite's pseudoranges +5 m from 300 s on gave the batch 3.45 / 4.71 m RMS
(clean 0.41 / 1.56 m) with mean position NEES 34-53, iSAM2 and the full EKF alike; +10 m, 6.3-8.0
m RMS and NEES 143-179 for the batch and iSAM2 (the full EKF's gate held it out: 0.88 / 3.02 m); +20 m, each estimator
its clean answer (the code screen held the satellite out). With four channels a step of one row
is not told at an epoch from the position and clock it would move; the graph's range-error jump
test (``gnss_rows._range_jumps``: the change of each satellite's residual over one epoch less the
median of the four, against 5 sqrt(2) white code sigmas, 8.3 m on dgps) gave 4.75 on the +10 m
step of seed 1001, the median of four changes carrying part of the step. So there is a band of
steps, a few metres to about ten on dgps, that no screen takes and that moves the answer by
metres while its sigmas stay at decimetres.

- code: the checkout as it is, every estimator's default options;
- estimators: ``ekf``, ``ekf-paper``, ``batch``, ``isam2`` (online answer; its smoothed one is the
  batch's to 1 cm); receivers sgps, dgps, cpgps;
- the gross-error mission (U-2 600 s, SAR thinned by 5), the first satellite in view at epoch 300
  stepped by 0 (clean), 2, 5, 10, 20 and 50 m from that epoch on (``_step``), seeds 7733-7736 (not
  used before), none of the tuning seeds;
- per run: RMS 3-D position, mean position NEES from 310 s, final target error, the Estimate's
  rejections by kind, time; per (estimator, receiver, step): pooled RMS, mean NEES, pooled target.

Outcome (2026-12-25, 13:02-13:09 UTC, two processes on 2 cores; code 98d7e41;
``benchmarks/results/probe-code-step-reach-*.json``), pooled RMS (m) / mean position NEES over 4
runs, steps 0 / 2 / 5 / 10 / 20 / 50 m:

- dgps: batch 0.75 / 3.1, 1.67 / 9.6, 3.55 / 42.8, 4.61 / 77.0, 0.74 / 3.4, 0.74 / 3.4; iSAM2 1.31 /
  2.7, 1.86 / 9.6, 3.44 / 42.2, 4.59 / 77.3, 1.30 / 2.9, 1.30 / 2.9; the full EKF 1.32 / 2.7, 1.86 /
  9.3, 3.41 / 40.5, 3.42 / 39.8, 1.31 / 2.9, 1.31 / 2.9; ``ekf-paper`` 1.61 / 2.4, 1.66 / 3.7, 2.02 /
  10.6, 2.99 / 35.1, 1.61 / 2.4, 1.61 / 2.4;
- cpgps: batch 0.60 / 2.7, 0.68 / 4.9, 1.06 / 16.0, 1.85 / 53.5, 0.60 / 2.8, 0.60 / 2.8; iSAM2 1.02
  / 2.3 to 1.89 / 52.8 at 10 m; the full EKF 1.02 / 2.4, 1.28 / 14.9 at 5 m, 1.05 / 3.5 at 10 m;
  ``ekf-paper`` (carrier only) 2.75 / 4.2 at every step;
- sgps: every estimator within 1 m of its clean answer at every step (batch 7.42 -> 8.20 m at 5
  m), NEES 7-10 clean and stepped alike, except ``ekf-paper`` at 50 m (11.2 -> 16.3 m, NEES 3.1 ->
  12.2: it has no range-error states, and no jump test).

So on dgps a one-satellite step of 5-10 m is taken by every estimator, at errors of metres and
mean NEES of 11-77 (2 m: NEES up to 9.6), and on cpgps by the batch and iSAM2 (NEES 15-54; the full
EKF's gate held out the 10 m one); from 20 m it is caught. The lever: a test over several
epochs (the step persists; one epoch's change is under the jump test's 5 sqrt(2) sigmas, a few
epochs' level is not), giving the step to the satellite's range error where it is found.

``python -m benchmarks.probe_code_step_reach [RECEIVER ...]`` writes
``benchmarks/results/probe-code-step-reach-{RECEIVER}.json``.
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SEEDS = tuple(range(7733, 7737))
STEPS_M = (0.0, 2.0, 5.0, 10.0, 20.0, 50.0)
ESTIMATORS = ("ekf", "ekf-paper", "batch", "isam2")
STEP_EPOCH = 300
ROOT = Path(__file__).resolve().parents[1]


def _step(mission, size_m, k=STEP_EPOCH):
    """The first satellite in view at epoch ``k``: its pseudoranges ``size_m`` more from k on."""
    m = copy.deepcopy(mission)
    g = m.gnss
    j = int(np.flatnonzero(g.sv_id[k] > 0)[0])
    g.rover.pseudorange_m[(g.sv_id == g.sv_id[k, j]) & (np.arange(g.time_s.size) >= k)[:, None]] += size_m
    return m


def run_receiver(rx, seeds=SEEDS):
    from benchmarks.probe_ekf_fault_inflation import _figures, _sims
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario

    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    missions, truths = _sims(scen, rx, seeds)
    cases, pooled = [], {}
    for size in STEPS_M:
        for m, t, seed in zip(missions, truths, seeds):
            bad = _step(m, size) if size else m
            row = {"case": f"{rx} step {size:g} m seed {seed}"}
            for name in ESTIMATORS:
                t0 = time.perf_counter()
                est = estimate(bad, name, None, **({"smoothed": False} if name == "isam2" else {}))[0]
                dt = time.perf_counter() - t0
                f = _figures(est, t)
                row[name] = {"rms_m": f["pos_sq_m2"] ** 0.5, "nees_window": f["nees_window"],
                             "target_m": f["target_sq_m2"] ** 0.5, "rejected": est.rejected_by_kind, "seconds": dt}
                pooled.setdefault((name, size), []).append(f)
            cases.append(row)
            print(row["case"], {n: (round(row[n]["rms_m"], 2), round(row[n]["nees_window"], 1)) for n in ESTIMATORS},
                  flush=True)
    for (name, size), fs in pooled.items():
        cases.append({"case": f"summary {rx} {name} step {size:g} m", "runs": len(fs),
                      "pooled_rms_m": float(np.sqrt(np.mean([f["pos_sq_m2"] for f in fs]))),
                      "mean_nees": float(np.mean([f["nees_window"] for f in fs])),
                      "pooled_target_m": float(np.sqrt(np.mean([f["target_sq_m2"] for f in fs])))})
    return cases


if __name__ == "__main__":
    for rx in sys.argv[1:] or ["sgps", "dgps", "cpgps"]:
        write(f"probe-code-step-reach-{rx}", run_receiver(rx), notes=__doc__.split("\n\n")[0])
