"""Probe (trust): the batch's code level screen, one satellite's code step under the jump test's
reach found at the solution and given to its range error at the onset.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why
(``probe_code_step_reach``, seeds 7733-7736): on dgps a one-satellite step of 5-10 m is taken by
the batch at 3.55 / 4.61 m pooled RMS with mean position NEES 42.8 / 77.0 (clean 0.75 m, 3.1).
The level test while the graph is built (``GraphOptions.range_level_test``, off) tests the
residuals at the guess, where a sub-floor IMU fault's position error looks like one satellite's
step (the suite's pitch burst, dgps seed 43: a false jump, 0.93 -> 4.24 m). The change
(``fgsar.estimators.graph.code_levels``, ``GraphOptions.code_level_screen``): after the batch's
IMU screens, each satellite's code residual at the solution less the median of the others' at
the epoch, the mean over ``CODE_LEVEL_WINDOW`` = 10 epochs from each epoch on against as many
before, scanned over the mission; the largest beyond ``gate_sigma`` is a step at that onset, the
satellite's range-error link there freed, built and solved again with the IMU screens (at most
``MAX_CODE_STEPS`` = 3; a step already let through, by the build's jump test or given, is taken
out of its satellite's residuals from its epoch on, and no satellite's window straddles its epoch:
amended before any evaluation result was read, after tuning seed 1003 showed a given +5 m sgps
step leave the others' medians moved, a second "step" of -5.33 m at the same epoch; the first
runs, started on 5e93a0f, were stopped unread). Development look (tuning seeds 1001-1003 and the suite's seed 43, U-2
600 s, SAR thinned by 5), off / on: dgps +5 m 3.45 / 0.40, 4.71 / 1.66, 3.24 / 0.52 m (clean 0.41,
1.56, 0.53), NEES 33.7 / 2.8, 52.6 / 4.5, 34.4 / 1.3; +10 m 6.73 / 0.44, 7.98 / 1.64-1.78 m; +2 m
not found (largest statistic 4.2-4.8); clean 2.8-4.0 (W 10 / 20); the six sub-floor IMU faults
on seeds 1001-1002 and the gyro bursts of seed 43: no step, every answer equal; a clean run's
screen 4-7 ms (1,200 s). sgps: a false step on a clean mission (seed 1001, statistic 5.15, 2.91
-> 3.27 m) and +5 m worse (seed 1002, 2.88 -> 5.31 m with the amendment), so sgps is not judged here (off); cpgps:
its double-difference code has no range-error chain to free (off).

- code: the working tree after the change; two arms in one process: "now"
  (``code_level_screen`` False, today's) and "screen" (True); every other option the default;
- estimator: the batch (the screen is the batch's); receiver dgps;
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the first satellite in view at epoch
  300 stepped by +2, +5, +10 and -5 m from that epoch on (``probe_code_step_reach._step``), seeds
  7745-7752 (not used before), none of the tuning seeds (32 runs): per run and arm RMS 3-D
  position, mean position NEES from 310 s, final target error, code steps given, seconds;
- C1, the same mission with each of ``probe_gross_errors``'s corrupt records (every case but
  "clean"), seeds 7745-7746; C2, the same mission with ``probe_ekf_imu_watch``'s six sub-floor
  IMU faults from epoch 300, seeds 7745-7748 (24 runs): the same figures;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, seeds
  7745-7748: code steps (none expected) and the answers against "now" (equal to the bit where it
  gave none), with each arm's median time;
- A2, the targeting study's dgps missions (U-2 700 s), seeds 90001-90100: code steps and the
  largest statistic;
- decision rule: the screen becomes dgps's default (``CODE_LEVEL_SCREEN_BY_RECEIVER``) if, "screen"
  against "now", in B pooled RMS at most 1.02 times plus 0.01 m, pooled target at most 1.05 times
  plus 0.05 m, mean NEES at most 1.05 times, and no run's RMS above 1.25 times its "now" RMS plus
  0.1 m; in C1 and C2 each the same four; in A1 no code step and equal to the bit; in A2 no code
  step. Otherwise it stays off. Reported either way.

Outcome (2026-12-25, 14:47-15:06 UTC, two processes on 2 cores; code 9fa755e;
``benchmarks/results/probe-code-levels-*.json``; ``decision()`` True): **the rule held; the screen
is dgps's default.** B, now / screen over 32 stepped runs: pooled RMS 3.03 / 1.64 m, pooled target
4.18 / 4.06 m, mean NEES 35.2 / 10.6, no run past its bound. By step: +5 m and -5 m found in 8 of
8 runs each (+5 m: 2.40-4.32 m -> 0.49-1.23 m, NEES 36.6-64.5 -> 1.1-6.7); +10 m: 6 of 8 the jump
test had caught already, of the two it had not one was found (seed 7749, 5.65 -> 1.25 m, NEES 149
-> 4.1) and one was not (seed 7751, 7.16 m, NEES 187: the jump test held the stepped satellite
out at the step's first epoch, and the screen's windows did not straddle a pseudorange held out,
so no window held the step); +2 m found in 1 of 8 (seed 7746, 2.39 -> 1.07 m; the others' 0.67-2.05
m with NEES 6.5-17 stay). C1 (22 corrupt records) and C2 (24 sub-floor IMU faults, the pitch
bursts among them): no step, every answer as now. A1 (4 U-2 1,200 s and 4 ``fighter_targeting``
missions): no step, equal to the bit (median batch 7.49 / 8.10 s and 5.41 / 4.93 s beside the
other process: the screen's own cost is 4-9 ms). A2 (100 targeting missions): no step, largest
statistic 4.36. Next: a held-out pseudorange skipped inside a window instead of ending it (seed
7751's miss), judged on fresh seeds; the same screen for cpgps (its code rows left out from the
onset).

``python -m benchmarks.probe_code_levels [B | C1 | C2 | clean | targeting]`` writes
``benchmarks/results/probe-code-levels-{B,C1,C2,clean,targeting}.json``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

BASE_COMMIT = "cf8b517"
SEEDS = tuple(range(7745, 7753))
C1_SEEDS = SEEDS[:2]
C2_SEEDS = SEEDS[:4]
CLEAN_SEEDS = SEEDS[:4]
TARGETING_SEEDS = tuple(range(90001, 90101))
STEPS_M = (2.0, 5.0, 10.0, -5.0)
ARMS = {"now": False, "screen": True}
RX = "dgps"
STEM = "probe-code-levels"
ROOT = Path(__file__).resolve().parents[1]


def _steps(est):
    from benchmarks.probe_ekf_imu_watch import kind_count

    return kind_count(est, "code steps by level")


def _run(mission, arm):
    from fgsar.estimators.graph.batch import batch
    from fgsar.estimators.graph.options import GraphOptions

    t = time.perf_counter()
    est = batch(mission, GraphOptions(code_level_screen=ARMS[arm]))
    return est, time.perf_counter() - t


def _row(label, mission, truth, run=_run, arms=tuple(ARMS)):
    """One case's figures in each arm (``run(mission, arm) -> (Estimate, seconds)``; also
    ``probe_code_levels_held``'s)."""
    from benchmarks.probe_ekf_fault_inflation import _figures

    row = {"case": label}
    for arm in arms:
        est, dt = run(mission, arm)
        f = _figures(est, truth)
        row[arm] = {"rms_m": f["pos_sq_m2"] ** 0.5, "nees_window": f["nees_window"],
                    "target_m": f.get("target_sq_m2", 0.0) ** 0.5, "code_steps": _steps(est),
                    "rejected": est.rejected_by_kind, "seconds": dt, "figures": f}
    print(label, {a: (round(row[a]["rms_m"], 2), round(row[a]["nees_window"], 1), row[a]["code_steps"]) for a in arms},
          flush=True)
    return row


def _summary(rows, label, arms=tuple(ARMS)):
    """The rule's four figures of ``arms[1]`` against ``arms[0]`` over ``rows``."""
    now, new = arms
    f = {a: [r[a]["figures"] for r in rows] for a in arms}
    s = {a: {"pooled_rms_m": float(np.sqrt(np.mean([x["pos_sq_m2"] for x in f[a]]))),
             "pooled_target_m": float(np.sqrt(np.mean([x.get("target_sq_m2", 0.0) for x in f[a]]))),
             "mean_nees": float(np.mean([x["nees_window"] for x in f[a]]))} for a in arms}
    worst = all(r[new]["rms_m"] <= 1.25 * r[now]["rms_m"] + 0.1 for r in rows)
    good = bool(worst and s[new]["pooled_rms_m"] <= 1.02 * s[now]["pooled_rms_m"] + 0.01
                and s[new]["pooled_target_m"] <= 1.05 * s[now]["pooled_target_m"] + 0.05
                and s[new]["mean_nees"] <= 1.05 * s[now]["mean_nees"])
    out = {"case": label, **s, "runs": len(rows), "no_run_past_its_bound": bool(worst), "pass": good}
    print(out, flush=True)
    return out


def _strip(rows):
    for r in rows:
        for k in r:
            if k != "case":
                del r[k]["figures"]
    return rows


def _gross():
    from fgsar.scenario import load_scenario

    return load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)


def run_b(seeds=SEEDS):
    from benchmarks.probe_code_step_reach import _step
    from benchmarks.probe_ekf_fault_inflation import _sims

    missions, truths = _sims(_gross(), RX, seeds)
    rows = [_row(f"B step {size:+g} m seed {seed}", _step(m, size), t)
            for size in STEPS_M for m, t, seed in zip(missions, truths, seeds)]
    summary = _summary(rows, "summary B")
    return _strip(rows) + [summary]


def run_c1(seeds=C1_SEEDS):
    from benchmarks.probe_ekf_fault_inflation import _sims
    from benchmarks.probe_gross_errors import CASES, PREDICTION_CASES, SAR_CASES, corrupt

    missions, truths = _sims(_gross(), RX, seeds)
    kinds = [c for c in (*CASES, *SAR_CASES, *PREDICTION_CASES) if c != "clean"]
    rows = [_row(f"C1 {kind} seed {seed}", corrupt(m, kind), t)
            for kind in kinds for m, t, seed in zip(missions, truths, seeds)]
    summary = _summary(rows, "summary C1")
    return _strip(rows) + [summary]


def run_c2(seeds=C2_SEEDS):
    from benchmarks.probe_ekf_imu_watch import faulty_missions

    faulty, truths = faulty_missions(RX, seeds)
    rows = [_row(f"C2 {fault} seed {seed}", m, t)
            for fault, ms in faulty.items() for m, t, seed in zip(ms, truths, seeds)]
    summary = _summary(rows, "summary C2")
    return _strip(rows) + [summary]


def run_clean(seeds=CLEAN_SEEDS, rx=RX, run=_run, arms=tuple(ARMS), prefix="A1"):
    """A1: code steps of ``arms[1]`` on clean missions (the U-2 1,200 s and ``fighter_targeting``)
    and its answers against ``arms[0]`` (also ``probe_code_levels_held``'s, with its ``run``)."""
    from benchmarks.probe_ekf_fault_inflation import _sims
    from fgsar.scenario import load_scenario

    now, new = arms
    cases = []
    for name, dur in (("u2_racetrack", 1200.0), ("fighter_targeting", None)):
        scen = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        missions, _ = _sims(scen.truncated(dur) if dur else scen, rx, seeds)
        steps, equal, secs = 0, True, {a: [] for a in arms}
        for m in missions:
            got = {a: run(m, a) for a in arms}
            for a in arms:
                secs[a].append(got[a][1])
            a, b = got[now][0], got[new][0]
            steps += _steps(b)
            equal &= bool(np.array_equal(a.position_e_m, b.position_e_m)
                          and np.array_equal(a.position_cov_n_m2, b.position_cov_n_m2)
                          and np.array_equal(a.target_position_e_m, b.target_position_e_m))
        cases.append({"case": f"{prefix} {name}", "runs": len(missions), "code_steps": int(steps),
                      "equal_to_the_bit": bool(equal), "median_s": {a: float(np.median(v)) for a, v in secs.items()},
                      "pass": bool(steps == 0 and equal)})
        print(cases[-1], flush=True)
    return cases


def _screened(mission):
    from fgsar.estimators.graph.batch import batch
    from fgsar.estimators.graph.options import GraphOptions

    return batch(mission, GraphOptions(code_level_screen=True))


def run_targeting(seeds=TARGETING_SEEDS, rx=RX, estimate=_screened, label="A2"):
    """A2: the batch with the screen (``estimate(mission) -> Estimate``) on the targeting study's
    missions of ``rx``: code steps, and the largest statistic (recorded from the screen's calls)."""
    import importlib

    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    bm = importlib.import_module("fgsar.estimators.graph.batch")
    made, step = [], bm.code_level_step

    def recorded(*a, **k):
        got = step(*a, **k)
        made.append(got[1])
        return got

    bm.code_level_step = recorded
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(700.0)
    try:
        steps = sum(_steps(estimate(simulate(scen, rx, s)[0])) for s in seeds)
    finally:
        bm.code_level_step = step
    case = {"case": label, "missions": len(seeds), "code_steps": int(steps), "largest_statistic": float(max(made)),
            "pass": bool(steps == 0)}
    print(case, flush=True)
    return [case]


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """Whether the rule adopts the screen for dgps, from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    return bool(all(c["pass"] for what in ("B", "C1", "C2") for c in load(what) if c["case"].startswith("summary"))
                and all(c["pass"] for c in load("clean")) and all(c["pass"] for c in load("targeting")))


RUNNERS = {"B": run_b, "C1": run_c1, "C2": run_c2, "clean": run_clean, "targeting": run_targeting}

if __name__ == "__main__":
    for what in sys.argv[1:] or list(RUNNERS):
        write(f"{STEM}-{what}", RUNNERS[what](), notes=__doc__.split("\n\n")[0])
