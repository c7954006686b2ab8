"""Probe (trust): the batch's code level screen, second round: a held-out pseudorange skipped
inside a window (dgps), and the screen for cpgps (its code rows left out from the onset).

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why
(``probe_code_levels``, seeds 7745-7752, the screen dgps's default since afcd432): a +10 m step on
dgps whose first epoch the one-epoch jump test held out (a first failure, not confirmed at the
next epoch) was missed, seed 7751, 7.16 m RMS at NEES 187, because a value held out ended the
screen's window; and cpgps has no screen (``probe_code_step_reach``: the batch, one satellite's
code +10 m, 1.85 m at NEES 54 against 0.60 m and 2.7 clean). The changes
(``fgsar.estimators.graph.code_levels``): (1) ``SKIP_HELD``: a pseudorange held out, or an epoch
with fewer than four satellites taken, is a value skipped, and only a change of the satellites
in view, a step let through, or more than a window's epochs missing end a window (seed 7751's
step then found at 301, 8.5 m, statistic 13.0, read after that probe's outcome); (2) cpgps: the
single-difference code residuals at the solution, and a step given by leaving the satellite's
code rows out of the double-difference rows from its onset (``GnssRows._dd_rows``, the carrier
kept; ``GraphBuilder.code_steps_out``), on the rows' path only. Development look (tuning seeds
1001-1002, the gross-error mission), cpgps off / on: +5 m 0.94 / 0.41 and 1.17 / 0.41 m (clean
0.40, 0.42), NEES 7.6 / 4.9 and 13.4 / 0.4; +10 m 1.66 / 0.41 and 2.05 / 0.44 m, NEES 29.6 / 5.1,
51.9 / 0.5; +2 m not found (statistic 4.5-4.8); clean largest 2.8-3.4.

- code: the working tree after the change; two arms in one process per receiver: "now" (today's
  default: dgps the screen with ``SKIP_HELD`` False, as adopted; cpgps no screen) and "new" (dgps
  ``SKIP_HELD`` True; cpgps ``code_level_screen`` True with ``SKIP_HELD`` True); every other option
  the default (the committed default of ``SKIP_HELD`` stays False until the outcome; amended
  before any run: the first commit of the change had it True);
- estimator: the batch; receivers dgps and cpgps;
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the first satellite in view at epoch
  300 stepped by +2, +5, +8, +10 and -5 m from that epoch on (``probe_code_step_reach._step``),
  seeds 7753-7760 (not used before), none of the tuning seeds (40 runs per receiver): per run and
  arm RMS 3-D position, mean position NEES from 310 s, final target error, code steps, seconds;
- C1, the same mission with each of ``probe_gross_errors``'s corrupt records (every case but
  "clean"), seeds 7753-7754; C2, ``probe_ekf_imu_watch``'s six sub-floor IMU faults from epoch
  300, seeds 7753-7756 (24 runs): the same figures;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, seeds
  7753-7756: code steps of "new" (none expected) and its answers equal to the bit to "now";
- A2, the targeting study's missions of the receiver (U-2 700 s), seeds 90001-90100, "new": code
  steps and the largest statistic;
- decision rule, per receiver: "new" becomes the default (dgps ``SKIP_HELD`` True; cpgps in
  ``CODE_LEVEL_SCREEN_BY_RECEIVER``) if, against "now", in B pooled RMS at most 1.02 times plus
  0.01 m, pooled target at most 1.05 times plus 0.05 m, mean NEES at most 1.05 times, and no run's
  RMS above 1.25 times its "now" RMS plus 0.1 m; in C1 and C2 each the same four; in A1 no code
  step and equal to the bit; in A2 no code step. Otherwise "now" stays. Reported either way.

Outcome (2026-12-25, 15:17-15:54 UTC, two processes on 2 cores; code 05adabf;
``benchmarks/results/probe-code-levels-held-*.json``; ``decision()`` {dgps: True, cpgps: False}):
**dgps: held, ``SKIP_HELD`` True is the default; cpgps: missed on one seed, the screen stays off
there.** dgps, now (the screen as adopted) / new over B's 40 runs: pooled RMS 1.98 / 0.96 m, target
6.91 / 6.90 m, mean NEES 13.9 / 3.3; steps found 22 / 25 (+8 m 5 / 7, +10 m 1 / 2 of the ones the
jump test had not caught; the three: 5.23 -> 0.38, 6.17 -> 1.07, 7.50 -> 1.09 m, NEES 103-196 ->
0.9-3.2); +5 / -5 m 8 of 8 in both arms; +2 m none (0.54-2.33 m, NEES 2.6-17.7 stay). C1, C2: no
step, as now; A1 equal to the bit; A2 no step (largest statistic 4.36). cpgps, now (no screen) /
new: B pooled RMS 1.21 / 0.60 m, target 6.66 / 6.59 m, NEES 23.1 / 3.9; every +5 / +8 / +10 / -5 m
step found (32 of 32; +10 m 1.17-2.05 -> 0.22-1.35 m, NEES 23.9-64.4 -> 2.3-8.8), +2 m none; but two
runs past their bound, seed 7755 +5 m 0.92 -> 1.35 m and +8 m 0.98 -> 1.35 m: the answer with the
satellite's code left out from 300 s on is 1.35 m whatever the step (leaving one satellite's
code out for the rest of the mission costs that run more than the step did; the mechanism not
measured), so a small step that had cost little becomes a loss. C1 (22 records), C2 (24 IMU faults): no step, equal; A1 (8 clean): no step,
equal to the bit; A2 (100 targeting missions): no step, largest statistic 4.27. Next for cpgps: a
code-bias variable for the stepped satellite from the onset (the code kept, its level free)
instead of leaving its code out.

``python -m benchmarks.probe_code_levels_held RECEIVER [B | C1 | C2 | clean | targeting ...]``
writes ``benchmarks/results/probe-code-levels-held-{RECEIVER}-{what}.json``.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

from benchmarks import probe_code_levels as base
from benchmarks.harness import write

BASE_COMMIT = "afcd432"
SEEDS = tuple(range(7753, 7761))
C1_SEEDS = SEEDS[:2]
C2_SEEDS = SEEDS[:4]
CLEAN_SEEDS = SEEDS[:4]
TARGETING_SEEDS = tuple(range(90001, 90101))
STEPS_M = (2.0, 5.0, 8.0, 10.0, -5.0)
ARMS = ("now", "new")
RECEIVERS = ("dgps", "cpgps")
STEM = "probe-code-levels-held"
ROOT = Path(__file__).resolve().parents[1]


def _run(mission, arm):
    """The batch of ``mission`` in arm ``arm`` (the module's switch set and put back)."""
    from fgsar.estimators.graph.options import GraphOptions

    bm = importlib.import_module("fgsar.estimators.graph.batch")
    cl = importlib.import_module("fgsar.estimators.graph.code_levels")
    new = arm == "new"
    opt = GraphOptions(code_level_screen=new) if mission.receiver == "cpgps" else GraphOptions(code_level_screen=True)
    old = cl.SKIP_HELD
    cl.SKIP_HELD = new  # cpgps "now" has no screen; its "new" the screen with the held values skipped
    try:
        t = time.perf_counter()
        est = bm.batch(mission, opt)
        return est, time.perf_counter() - t
    finally:
        cl.SKIP_HELD = old


def _row(label, mission, truth):
    return base._row(label, mission, truth, _run, ARMS)


def _summary(rows, label):
    return base._summary(rows, label, ARMS)


_steps, _strip, _gross = base._steps, base._strip, base._gross


def run_b(rx, seeds=SEEDS):
    from benchmarks.probe_code_step_reach import _step
    from benchmarks.probe_ekf_fault_inflation import _sims

    missions, truths = _sims(_gross(), rx, seeds)
    rows = [_row(f"B {rx} step {size:+g} m seed {seed}", _step(m, size), t)
            for size in STEPS_M for m, t, seed in zip(missions, truths, seeds)]
    summary = _summary(rows, f"summary B {rx}")
    return _strip(rows) + [summary]


def run_c1(rx, seeds=C1_SEEDS):
    from benchmarks.probe_ekf_fault_inflation import _sims
    from benchmarks.probe_gross_errors import CASES, PREDICTION_CASES, SAR_CASES, corrupt

    missions, truths = _sims(_gross(), rx, seeds)
    kinds = [c for c in (*CASES, *SAR_CASES, *PREDICTION_CASES) if c != "clean"]
    rows = [_row(f"C1 {rx} {kind} seed {seed}", corrupt(m, kind), t)
            for kind in kinds for m, t, seed in zip(missions, truths, seeds)]
    summary = _summary(rows, f"summary C1 {rx}")
    return _strip(rows) + [summary]


def run_c2(rx, seeds=C2_SEEDS):
    from benchmarks.probe_ekf_imu_watch import faulty_missions

    faulty, truths = faulty_missions(rx, seeds)
    rows = [_row(f"C2 {rx} {fault} seed {seed}", m, t)
            for fault, ms in faulty.items() for m, t, seed in zip(ms, truths, seeds)]
    summary = _summary(rows, f"summary C2 {rx}")
    return _strip(rows) + [summary]


def run_clean(rx, seeds=CLEAN_SEEDS):
    return base.run_clean(seeds, rx, _run, ARMS, prefix=f"A1 {rx}")


def run_targeting(rx, seeds=TARGETING_SEEDS):
    """A2: "new" on the targeting study's missions: code steps and the largest statistic."""
    return base.run_targeting(seeds, rx, lambda m: _run(m, "new")[0], label=f"A2 {rx}")


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """{receiver: adopted} by the rule, from the stored files."""
    load = lambda rx, what: json.loads((results_dir / f"{STEM}-{rx}-{what}.json").read_text())["cases"]  # noqa: E731
    return {rx: bool(all(c["pass"] for what in ("B", "C1", "C2") for c in load(rx, what)
                         if c["case"].startswith("summary"))
                     and all(c["pass"] for c in load(rx, "clean")) and all(c["pass"] for c in load(rx, "targeting")))
            for rx in RECEIVERS}


RUNNERS = {"B": run_b, "C1": run_c1, "C2": run_c2, "clean": run_clean, "targeting": run_targeting}

if __name__ == "__main__":
    rx, whats = sys.argv[1], sys.argv[2:] or list(RUNNERS)
    for what in whats:
        write(f"{STEM}-{rx}-{what}", RUNNERS[what](rx), notes=__doc__.split("\n\n")[0])
