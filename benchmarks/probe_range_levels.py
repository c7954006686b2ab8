"""Probe (trust): the graph's code level test, a step of one satellite's pseudoranges under the
range-error jump test's reach found by its level over several epochs.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why
(``probe_code_step_reach``, seeds 7733-7736): on dgps a one-satellite step of 5-10 m is taken by
every estimator, the batch at 3.55 / 4.61 m pooled RMS with mean position NEES 42.8 / 77.0 (clean
0.75 m, 3.1). The one-epoch jump test (``gnss_rows._range_jumps``) needs 5 sqrt(2) white code
sigmas, 8.3 m on dgps, and the median of four changes carries part of the step (4.75 on a +10 m
step, tuning seed 1001). The change (``GraphOptions.range_level_test``,
``gnss_rows.GnssRows._range_levels``, ``RANGE_LEVEL_WINDOW`` = 5): each satellite's code residual
less the median of the others' at the epoch (the clock taken out); its mean over the last five
epochs against the five before, over that difference's sigma (white code noise with the median's
share, sqrt(2 / 5) of one residual's); beyond ``gate_sigma`` for the largest, a jump of that size
at the epoch, given to the satellite's range error as the jump test's are. The measurements of
the epochs between the step and its finding stay as they were (a jump at the onset would need
their links made again). Development look (tuning seeds 1001-1003, now / level, pooled over
each seed's runs): dgps +5 m batch 3.45 / 0.51, 4.71 / 2.03, 3.24 / 0.82 m (clean 0.41, 1.56,
0.53), NEES 33.7 / 2.0, 52.6 / 6.4, 34.4 / 1.9; +10 m 6.73 / 0.49 and 7.98 / 2.05 m (seed 1003's the jump test
caught already); iSAM2 alike (+10 m 6.34 / 0.94 m, clean 0.86); +2 m not found (largest statistic
3.5-4.4); clean missions'
largest statistic 3.1-3.7 (dgps), 3.2-4.2 (sgps); sgps mixed (seed 1002 +5 m: 2.88 / 4.29 m, a
jump found where the step had not hurt; +10 m a jump found 30 s late on the wrong sign).

- code: the working tree after the change; two arms in one process: "now"
  (``range_level_test`` False, today's) and "level" (True); every other option the default;
- estimators: the batch, and iSAM2's online answer with the fixed-lag smoother on their shared
  builder (``online.isam2_and_fixed_lag``, smoothed False); receivers sgps and dgps (cpgps: its
  double-difference code has no jump test, and the level test does not run there);
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the first satellite in view at epoch
  300 stepped by 2, 5 and 10 m from that epoch on (``probe_code_step_reach._step``), seeds
  7737-7744 (not used before), none of the tuning seeds (24 runs per receiver): per run, arm and
  estimator RMS 3-D position, mean position NEES from 310 s, final target error, jumps found;
- C, the same mission with each of ``probe_gross_errors``'s corrupt records (every case but
  "clean": the gross GNSS, baro, SAR and IMU records and the prediction cases), seeds 7737-7738:
  the same figures;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, sgps and dgps,
  seeds 7737-7740: the level arm's jumps by level (none expected) and its answers against "now"
  (equal to the bit where it found none), batch and iSAM2;
- A2, the targeting study's missions (U-2 700 s), seeds 90001-90025, sgps and dgps, the batch with
  the level test: jumps by level and the largest statistic;
- decision rule, per receiver: the level test becomes the receiver's default
  (``RANGE_LEVEL_TEST_BY_RECEIVER``) if, for each of the three estimators, "level" against "now"
  in B has pooled RMS at most 1.02 times plus 0.01 m, pooled target at most 1.05 times plus 0.05
  m, mean NEES at most 1.05 times, and no run's RMS above 1.25 times its "now" RMS plus 0.1 m; in
  C pooled RMS at most 1.02 times plus 0.01 m and no run above 1.25 times plus 0.1 m; in A1 no jump
  by level and equal to the bit; in A2 no jump by level. Otherwise it stays off. Reported either
  way.

Outcome (2026-12-25, 13:21-13:44 UTC, two processes on 2 cores; code 3477422;
``benchmarks/results/probe-range-levels-*.json``; ``decision()``): **the rule adopted it for dgps,
not for sgps; the default was then turned off for dgps too** (a fresh clone's test suite, 13:56
UTC: the sub-floor pitch burst of
``test_the_batch_can_leave_out_the_interval_that_explains_a_smeared_imu_fault``, dgps seed 43, a
fault kind this protocol's C did not hold, made the test find a false jump, the batch 0.93 -> 4.24
m; an IMU fault's position error projects on each line of sight differently, and the level test
takes that for one satellite's step). A protocol that has the sub-floor IMU faults of
``probe_ekf_imu_watch`` in C, and a guard against a prediction in doubt, come before it is on. dgps, now / level over B's 24 runs: the batch pooled RMS 3.20 / 2.44 m, target 7.13 / 6.81
m, mean NEES 41.3 / 22.0; iSAM2 and fixed-lag (one builder) 3.39 / 2.85 m, target 7.46 / 7.44 m, NEES
41.8 / 28.3; no run past its bound. By step: +2 m never found (equal); +5 m found in 3 of 8 runs,
the batch 3.26 / 2.66 m, NEES 42.1 / 26.1; +10 m found in 4 of 8 (iSAM2 3), the batch 4.24 / 2.94 m,
NEES 72.9 / 31.1, iSAM2 4.64 / 3.86 m (one run found but still 5.16 m, seed 7742). Where found, the
run comes back to about its clean error (the batch 3.25 -> 0.64, 6.27 -> 0.34 m); about half the
steps stay under the test at 5 sigmas. C (24 corrupt records): no jump by level, equal. A1 (8
clean missions, three estimators each) and A2 (25 targeting missions): none (A2's largest
statistic 4.27; beside the rule, the study's other 75 dgps missions, 90026-90100, through the
batch with the test: none either, largest 4.30, so no stored targeting figure moves). sgps: B and C held (the batch 6.52 / 6.46 m, NEES 4.8 / 4.6) but false jumps on
clean missions, 3 over the three estimators' runs of ``fighter_targeting`` (A1, not equal to the
bit) and 2 on the targeting study's (A2, largest statistic 5.56): off. Next: the power (a longer window, or the onset's epochs' links made again so
a found step leaves nothing behind), and the same test for the EKFs (the full EKF on dgps: +5 m
3.41 m, NEES 40.5, ``probe_code_step_reach``).

``python -m benchmarks.probe_range_levels [RECEIVER ... | clean | targeting]`` writes
``benchmarks/results/probe-range-levels-{RECEIVER,clean,targeting}.json``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

BASE_COMMIT = "e6bdf2b"
SEEDS = tuple(range(7737, 7745))
C_SEEDS = SEEDS[:2]
CLEAN_SEEDS = SEEDS[:4]
TARGETING_SEEDS = tuple(range(90001, 90026))
STEPS_M = (2.0, 5.0, 10.0)
ARMS = {"now": False, "level": True}
RECEIVERS = ("sgps", "dgps")
ESTIMATORS = ("batch", "isam2", "fixed-lag")
STEM = "probe-range-levels"
ROOT = Path(__file__).resolve().parents[1]


def _kinds(est):
    """The level test's jumps in a run, from its Estimate's ``rejected_by_kind`` line."""
    from benchmarks.probe_ekf_imu_watch import kind_count

    return kind_count(est, "range-error jumps by level")


def _run(mission, arm):
    """{estimator: (Estimate, seconds)}: the batch, iSAM2 online and fixed-lag with the arm's test."""
    from fgsar.estimators.graph import online
    from fgsar.estimators.graph.batch import batch
    from fgsar.estimators.graph.options import GraphOptions

    opt = GraphOptions(range_level_test=ARMS[arm])
    t = time.perf_counter()
    b = batch(mission, opt)
    tb = time.perf_counter() - t
    t = time.perf_counter()
    i, _, f = online.isam2_and_fixed_lag(mission, opt, smoothed=False)
    return {"batch": (b, tb), "isam2": (i, time.perf_counter() - t), "fixed-lag": (f, 0.0)}


def _row(label, mission, truth):
    from benchmarks.probe_ekf_fault_inflation import _figures

    row = {"case": label}
    for arm in ARMS:
        for name, (est, dt) in _run(mission, arm).items():
            f = _figures(est, truth)
            row[f"{arm} {name}"] = {"rms_m": f["pos_sq_m2"] ** 0.5, "nees_window": f["nees_window"],
                                    "target_m": f["target_sq_m2"] ** 0.5, "level_jumps": _kinds(est),
                                    "rejected": est.rejected_by_kind, "seconds": dt, "figures": f}
    print(label, {k: (round(v["rms_m"], 2), v["level_jumps"]) for k, v in row.items() if k != "case"}, flush=True)
    return row


def _summary(rows, label, target=True):
    out, ok = {"case": label}, True
    for name in ESTIMATORS:
        f = {a: [r[f"{a} {name}"]["figures"] for r in rows] for a in ARMS}
        s = {a: {"pooled_rms_m": float(np.sqrt(np.mean([x["pos_sq_m2"] for x in f[a]]))),
                 "pooled_target_m": float(np.sqrt(np.mean([x["target_sq_m2"] for x in f[a]]))),
                 "mean_nees": float(np.mean([x["nees_window"] for x in f[a]]))} for a in ARMS}
        worst = all(r[f"level {name}"]["rms_m"] <= 1.25 * r[f"now {name}"]["rms_m"] + 0.1 for r in rows)
        good = bool(worst and s["level"]["pooled_rms_m"] <= 1.02 * s["now"]["pooled_rms_m"] + 0.01)
        if target:
            good &= bool(s["level"]["pooled_target_m"] <= 1.05 * s["now"]["pooled_target_m"] + 0.05
                         and s["level"]["mean_nees"] <= 1.05 * s["now"]["mean_nees"])
        out[name] = {**s, "no_run_past_its_bound": bool(worst), "pass": good}
        ok &= good
    out["pass"] = bool(ok)
    print(out, flush=True)
    return out


def run_receiver(rx, seeds=SEEDS, c_seeds=C_SEEDS):
    """B and C for receiver ``rx``."""
    from benchmarks.probe_code_step_reach import _step
    from benchmarks.probe_ekf_fault_inflation import _sims
    from benchmarks.probe_gross_errors import CASES, PREDICTION_CASES, SAR_CASES, corrupt
    from fgsar.scenario import load_scenario

    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    missions, truths = _sims(scen, rx, seeds)
    b_rows = [_row(f"B {rx} step {size:g} m seed {seed}", _step(m, size), t)
              for size in STEPS_M for m, t, seed in zip(missions, truths, seeds)]
    kinds = [c for c in (*CASES, *SAR_CASES, *PREDICTION_CASES) if c != "clean"]
    c_rows = [_row(f"C {rx} {kind} seed {seed}", corrupt(m, kind), t)
              for kind in kinds for m, t, seed in zip(missions[:len(c_seeds)], truths, c_seeds)]
    cases = [_summary(b_rows, f"summary B {rx}"), _summary(c_rows, f"summary C {rx}", target=False)]
    for r in b_rows + c_rows:
        for k in list(r):
            if k != "case":
                del r[k]["figures"]
    return b_rows + c_rows + cases


def run_clean(seeds=CLEAN_SEEDS):
    """A1: the level arm on clean missions, against "now" (batch and iSAM2 online)."""
    from benchmarks.probe_ekf_fault_inflation import _sims
    from fgsar.scenario import load_scenario

    cases = []
    for name, dur in (("u2_racetrack", 1200.0), ("fighter_targeting", None)):
        scen = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        scen = scen.truncated(dur) if dur else scen
        for rx in RECEIVERS:
            missions, _ = _sims(scen, rx, seeds)
            jumps, equal = 0, True
            for m in missions:
                got = {a: _run(m, a) for a in ARMS}
                for est_name in ESTIMATORS:
                    a, b = got["now"][est_name][0], got["level"][est_name][0]
                    jumps += _kinds(b)
                    equal &= bool(np.array_equal(a.position_e_m, b.position_e_m)
                                  and np.array_equal(a.position_cov_n_m2, b.position_cov_n_m2)
                                  and np.array_equal(a.target_position_e_m, b.target_position_e_m))
            cases.append({"case": f"A1 {name} {rx}", "runs": len(missions), "level_jumps": int(jumps),
                          "equal_to_the_bit": bool(equal), "pass": bool(jumps == 0 and equal)})
            print(cases[-1], flush=True)
    return cases


def run_targeting(seeds=TARGETING_SEEDS):
    """A2: the batch with the level test on the targeting study's missions: jumps by level, and
    the largest statistic (from the builders the batch made)."""
    from fgsar.estimators.graph import builder as bld
    from fgsar.estimators.graph.batch import batch
    from fgsar.estimators.graph.options import GraphOptions
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    made, init = [], bld.GraphBuilder.__init__

    def recorded(self, *a, **k):
        init(self, *a, **k)
        made.append(self)

    bld.GraphBuilder.__init__ = recorded
    scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(700.0)
    cases = []
    try:
        for rx in RECEIVERS:
            made.clear()
            jumps = 0
            for s in seeds:
                jumps += _kinds(batch(simulate(scen, rx, s)[0], GraphOptions(range_level_test=True)))
            big = max(b.range_level_stat for b in made)
            cases.append({"case": f"A2 {rx}", "missions": len(seeds), "level_jumps": int(jumps),
                          "largest_statistic": float(big), "pass": bool(jumps == 0)})
            print(cases[-1], flush=True)
    finally:
        bld.GraphBuilder.__init__ = init
    return cases


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """{receiver: adopted} by the rule, from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    a1 = {rx: all(c["pass"] for c in load("clean") if c["case"].endswith(rx)) for rx in RECEIVERS}
    a2 = {c["case"].split()[1]: c["pass"] for c in load("targeting")}
    out = {}
    for rx in RECEIVERS:
        s = {c["case"]: c["pass"] for c in load(rx) if c["case"].startswith("summary")}
        out[rx] = bool(s[f"summary B {rx}"] and s[f"summary C {rx}"] and a1[rx] and a2[rx])
    return out


if __name__ == "__main__":
    for what in sys.argv[1:] or [*RECEIVERS, "clean", "targeting"]:
        runner = {"clean": run_clean, "targeting": run_targeting}.get(what, lambda w=what: run_receiver(w))
        write(f"{STEM}-{what}", runner(), notes=__doc__.split("\n\n")[0])
