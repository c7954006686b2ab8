"""Probe (trust): the batch's IMU screen, the interval that explains the fault rather than the
largest residual.

Pre-registered: this protocol was committed before its runs, and before the change it measures was
committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why (design
notes, 2026-12-25): after a sub-floor pitch burst on dgps (ten gyro-y increments +0.008 rad at
300 s, tuning seed 1001) the batch was 6.64 m RMS with position NEES 367 (EKF 1.57 m, iSAM2 1.14 m,
clean batch 0.41 m): its screen (``batch._imu_fault``) leaves out the IMU interval with the
largest chi-square after the solve, and the solution had smeared the fault so that the largest
residual was at 315 s (the faulty interval 301 s fifth); with 315 left out the next solve passed
the screen 10-27 m off. The change (``GraphOptions.imu_fault_candidates``, 1 today): when the
screen fires, the intervals with the n largest chi-squares are each left out in turn (built and
solved again) and the one whose solution has the least total error is kept. Development
prototype on that mission, n = 5: errors 3,649 / 4,429 / 3,068 / 5,377 for 315 / 316 / 314 / 317
and 1,395 for 301, kept; batch 0.39 m RMS, NEES 2.5. Clean missions never reach it (the screen
does not fire on them), so their answers cannot change.

- code: the working tree; the batch with ``imu_fault_candidates`` 1 against 5, started from the
  default EKF, in one process per receiver;
- receivers sgps, dgps, cpgps; seeds 7656-7659 (not used before), none of the tuning seeds;
- A, clean: the gross-error mission (U-2 600 s, SAR thinned by 5), each receiver and seed: the
  two arms' answers equal to the bit;
- B, the five sub-floor bursts (gyro x / y / z ten increments +0.008 rad, accelerometer-x twenty
  +0.25 m/s, accelerometer-x ten +0.2 m/s) from epoch 300 of the same mission: per run RMS 3-D
  position, mean position NEES from 310 s, final target error, batch time;
- decision rule: n = 5 becomes the default if all hold: A equal to the bit everywhere; B, per
  receiver over its 20 faulty runs, pooled position RMS at most 1.02 times n = 1's plus 0.01 m,
  pooled target RMS at most 1.05 times plus 0.05 m, the mean of the runs' NEES at most 1.05
  times; and no faulty run's RMS above 1.25 times its n = 1 RMS plus 0.1 m. Otherwise n = 1
  stays. The batch's time on faulty runs reported (n extra solves per fault found).

Outcome (2026-12-25, 13 min on 2 cores, commit a9e84e3; ``benchmarks/results/probe-batch-imu-candidates-*.json``):
**the rule missed on one figure; n = 1 stays the default.** A: every clean run equal to the bit. B,
pooled over 20 faulty runs, n = 1 / n = 5: sgps RMS 12.73 / 12.17 m, target 48.1 / 47.9 m, mean NEES
20.3 / 18.1 (held); **dgps RMS 2.27 / 0.58 m, target 7.74 / 6.70 m, mean NEES 51.9 / 1.65** (held;
the pitch bursts 4.7-5.5 -> 0.34-0.67 m); cpgps RMS 0.539 / 0.412 m, target 5.98 / 6.03 m (held),
**mean NEES 2.32 / 3.48 (missed: the rule allowed 1.05 times; 3.48 is nearer the 3 of a consistent
3-D error, 2.32 conservative, but the rule as written is what counts)**. No faulty run past 1.25
times its n = 1 RMS plus 0.1 m (largest ratios 1.05, 1.21, 1.27 on runs under 1 m). Time on faulty
runs, median n = 1 / n = 5: 3.7 / 9.6 s sgps, 4.3 / 12.0 dgps, 6.0 / 18.4 cpgps (clean runs
unchanged: the screen does not fire).

``python -m benchmarks.probe_batch_imu_candidates [RECEIVER ...]`` writes
``benchmarks/results/probe-batch-imu-candidates[-RECEIVER].json``; the decision reads every receiver's file.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_ekf_fault_inflation import _figures, _sims
from benchmarks.probe_fault_inflation_differential import _faults, _pooled

BASE_COMMIT = "b7eac57"
SEEDS = tuple(range(7656, 7660))
RECEIVERS = ("sgps", "dgps", "cpgps")
ARMS = (1, 5)
ROOT = Path(__file__).resolve().parents[1]


def _batch(mission, option, value):
    from fgsar.estimators import default_options, estimate

    opt = dataclasses.replace(default_options("batch", mission.receiver), **{option: value})
    t = time.perf_counter()
    est = estimate(mission, "batch", opt)[0]
    return est, time.perf_counter() - t


def compare_arms(rx, seeds, option, arms, names, a_case="A", extra_faults=None, rejected=False):
    """The batch on the gross-error mission (U-2 600 s, SAR thinned by 5) of receiver ``rx`` and
    ``seeds``, with ``GraphOptions.<option>`` at each of ``arms`` (the baseline first; labelled
    ``names``): A, the clean runs equal to the bit; B, the sub-floor bursts (``_faults``, and
    ``extra_faults(missions)``'s {label: missions}) with per-run RMS, NEES, target and time (and
    ``rejected_by_kind`` with ``rejected``); the summary with the candidates probes' rule (pooled RMS
    at most 1.02 x + 0.01 m, target 1.05 x + 0.05 m, mean NEES 1.05 x, no run past 1.25 x + 0.1 m)."""
    from fgsar.scenario import load_scenario

    gross = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    missions, truths = _sims(gross, rx, seeds)
    base, new = names
    cases, equal = [], True
    for m, seed in zip(missions, seeds):
        a, b = (_batch(m, option, v)[0] for v in arms)
        same = bool(np.array_equal(a.position_e_m, b.position_e_m) and np.array_equal(a.position_cov_n_m2, b.position_cov_n_m2))
        equal &= same
        cases.append({"case": f"{a_case} clean {rx} seed {seed}", "equal_to_the_bit": same})
    faulty = {**_faults(missions), **(extra_faults(missions) if extra_faults else {})}
    rows = {name: [] for name in names}
    for label, ms in faulty.items():
        for m, t, seed in zip(ms, truths, seeds):
            row = {"case": f"B {rx} {label} seed {seed}"}
            for v, name in zip(arms, names):
                est, dt = _batch(m, option, v)
                f = _figures(est, t)
                rows[name].append(f)
                row[name] = {"rms_m": f["pos_sq_m2"] ** 0.5, "nees_window": f["nees_window"],
                             "target_m": f["target_sq_m2"] ** 0.5, "seconds": dt}
                if rejected:
                    row[name]["rejected"] = est.rejected_by_kind
            cases.append(row)
            print(row["case"], {k: round(row[k]["rms_m"], 3) for k in names}, flush=True)
    summary = {name: {"pooled_rms_m": _pooled(rows[name], "pos_sq_m2"), "pooled_target_m": _pooled(rows[name], "target_sq_m2"),
                      "mean_nees": float(np.mean([x["nees_window"] for x in rows[name]]))} for name in names}
    s, c = summary[base], summary[new]
    worst = all(r[new]["rms_m"] <= 1.25 * r[base]["rms_m"] + 0.1 for r in cases if r["case"].startswith("B"))
    ok = bool(equal and c["pooled_rms_m"] <= 1.02 * s["pooled_rms_m"] + 0.01
              and c["pooled_target_m"] <= 1.05 * s["pooled_target_m"] + 0.05
              and c["mean_nees"] <= 1.05 * s["mean_nees"] and worst)
    cases.append({"case": f"summary {rx}", "summary": summary, f"{a_case}_equal": bool(equal),
                  "no_run_past_its_bound": bool(worst), "pass": ok})
    return cases


def run_receiver(rx, quick=False, seeds=SEEDS):
    return compare_arms(rx, seeds[:1] if quick else seeds, "imu_fault_candidates", ARMS, tuple(f"n={n}" for n in ARMS))


def last_passes(results_dir, stem, receivers, clean=False):
    """{receiver: the last case's pass} of ``results_dir/<stem>-<receiver>.json``; with ``clean``,
    and that receiver's case ("A2 <receiver>") of ``<stem>-clean.json``."""
    read = lambda name: json.loads((Path(results_dir) / f"{stem}-{name}.json").read_text())["cases"]  # noqa: E731
    got = {rx: bool(read(rx)[-1]["pass"]) for rx in receivers}
    if clean:
        ok = {c["case"].split()[1]: bool(c["pass"]) for c in read("clean")}
        got = {rx: v and ok[rx] for rx, v in got.items()}
    return got


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """Every receiver's file read: {receiver: pass} and the verdict."""
    got = last_passes(results_dir, "probe-batch-imu-candidates", RECEIVERS)
    return got, all(got.values())


if __name__ == "__main__":
    for rx in sys.argv[1:] or RECEIVERS:
        write(f"probe-batch-imu-candidates-{rx}", run_receiver(rx), notes=__doc__.split("\n\n")[0])
