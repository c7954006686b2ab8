"""Probe (trust): the batch's code level screen for cpgps, judged again with each run's clean answer
in its bound.

Pre-registered: this protocol was committed before its runs; the change it judges is in the code
already (``code_level_screen=True`` for cpgps, 05adabf), off by default (BASE_COMMIT is the
protocol's parent). Why: ``probe_code_levels_held`` (seeds 7753-7760) found every cpgps step of
5-10 m (pooled 1.21 -> 0.60 m, NEES 23.1 -> 3.9; nothing clean, corrupt or IMU-faulty touched) but
missed its rule on one seed: 7755's +5 / +8 m runs went 0.92 / 0.98 -> 1.35 m, past "1.25 times its
now RMS plus 0.1 m". A look after that outcome (tuning seeds 1001-1003 and the diagnostic seed
7755): **seed 7755's clean answer is 1.40 m (NEES 9.8)**; the unscreened stepped runs were better
than clean by chance (the step pushed that solution toward the truth), and the screen returned
them to about their clean error. A bound against the stepped run alone counts a return to the
clean answer as harm. So the per-run bound here is against the larger of the run's "now" RMS and
its clean mission's RMS: the screen may not make a run worse than both. Nothing else changes. A
variant that keeps the code with a step variable of its own from the onset (instead of leaving
the code out) gave the same answers in that look (seed 7755 1.34 / 1.35 m; tuning seeds equal to
0.01 m), so it was not kept.

- code: the working tree at BASE_COMMIT; two arms in one process: "now" (cpgps default, no
  screen) and "new" (``code_level_screen=True``); every other option the default;
- estimator: the batch; receiver cpgps;
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the first satellite in view at epoch
  300 stepped by +2, +5, +8, +10 and -5 m from that epoch on (``probe_code_step_reach._step``),
  seeds 7761-7768 (not used before), none of the tuning seeds (40 runs), and each seed's clean
  mission (its "clean" RMS, both arms): per run and arm RMS 3-D position, mean position NEES from
  310 s, final target error, code steps, seconds;
- C1, the same mission with each of ``probe_gross_errors``'s corrupt records (every case but
  "clean"), seeds 7761-7762; C2, ``probe_ekf_imu_watch``'s six sub-floor IMU faults from epoch
  300, seeds 7761-7764 (24 runs): the same figures;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, seeds
  7761-7764: code steps of "new" (none expected) and its answers equal to the bit to "now";
- A2, the targeting study's cpgps missions (U-2 700 s), seeds 90001-90100, "new": code steps and
  the largest statistic;
- decision rule: the screen becomes cpgps's default (``CODE_LEVEL_SCREEN_BY_RECEIVER``) if, "new"
  against "now", in B pooled RMS at most 1.02 times plus 0.01 m, pooled target at most 1.05 times
  plus 0.05 m, mean NEES at most 1.05 times, and no run's RMS above 1.25 times the larger of its
  "now" RMS and its seed's clean RMS, plus 0.1 m; in C1 and C2 the same pooled three and no run's
  RMS above 1.25 times its "now" RMS plus 0.1 m; in A1 no code step and equal to the bit; in A2
  no code step. Otherwise it stays off. Reported either way.

Outcome (2026-12-25, 16:11-16:31 UTC, two processes on 2 cores; code 55f88ef;
``benchmarks/results/probe-code-levels-cpgps-*.json``; ``decision()`` True): **the rule held; the
screen is cpgps's default.** B, now / new over 40 stepped runs: pooled RMS 1.22 / 0.53 m, pooled
target 6.72 / 6.56 m, mean NEES 24.6 / 4.1; no run past its bound (nor past the earlier probe's
bound against "now" alone, on these seeds). Found: +5, +8, +10 m 8 of 8 each (+10 m 1.25-2.27 ->
0.27-0.72 m, NEES 27.7-68.6 -> 1.1-4.4), -5 m 7 of 8 (seed 7764 not: 1.11 m, NEES 25.3), +2 m 1 of
8. The seeds' clean answers 0.27-0.74 m. C1 (22 records), C2 (24 sub-floor IMU faults): no step,
every answer as now; A1 (8 clean): no step, equal to the bit; A2 (100 targeting missions): no
step, largest statistic 4.27, so no stored figure moves.

``python -m benchmarks.probe_code_levels_cpgps [B | C1 | C2 | clean | targeting]`` writes
``benchmarks/results/probe-code-levels-cpgps-{what}.json``.
"""

from __future__ import annotations

import json
import sys

from benchmarks import probe_code_levels_held as held
from benchmarks.harness import write

BASE_COMMIT = "9d685cf"
SEEDS = tuple(range(7761, 7769))
C1_SEEDS = SEEDS[:2]
C2_SEEDS = SEEDS[:4]
CLEAN_SEEDS = SEEDS[:4]
TARGETING_SEEDS = held.TARGETING_SEEDS
STEPS_M = held.STEPS_M
RX = "cpgps"
STEM = "probe-code-levels-cpgps"


def run_b(seeds=SEEDS):
    """B with each seed's clean run; the per-run bound against the larger of now and clean."""
    from benchmarks.probe_code_step_reach import _step
    from benchmarks.probe_ekf_fault_inflation import _sims

    missions, truths = _sims(held._gross(), RX, seeds)
    clean = [held._row(f"B {RX} clean seed {seed}", m, t) for m, t, seed in zip(missions, truths, seeds)]
    rows = [held._row(f"B {RX} step {size:+g} m seed {seed}", _step(m, size), t)
            for size in STEPS_M for m, t, seed in zip(missions, truths, seeds)]
    clean_rms = {seed: c["now"]["rms_m"] for c, seed in zip(clean, seeds)}
    summary = held._summary(rows, f"summary B {RX}")  # its own bound is against "now" alone: replaced
    worst = all(r["new"]["rms_m"] <= 1.25 * max(r["now"]["rms_m"], clean_rms[int(r["case"].rsplit(" ", 1)[1])]) + 0.1
                for r in rows)
    s = {a: summary[a] for a in held.ARMS}
    summary["no_run_past_its_bound"] = bool(worst)
    summary["pass"] = bool(worst and s["new"]["pooled_rms_m"] <= 1.02 * s["now"]["pooled_rms_m"] + 0.01
                           and s["new"]["pooled_target_m"] <= 1.05 * s["now"]["pooled_target_m"] + 0.05
                           and s["new"]["mean_nees"] <= 1.05 * s["now"]["mean_nees"])
    summary["bound"] = "1.25 x max(now, clean) + 0.1 m"
    print(summary, flush=True)
    return held._strip(clean) + held._strip(rows) + [summary]


RUNNERS = {"B": run_b, "C1": lambda: held.run_c1(RX, C1_SEEDS), "C2": lambda: held.run_c2(RX, C2_SEEDS),
           "clean": lambda: held.run_clean(RX, CLEAN_SEEDS), "targeting": lambda: held.run_targeting(RX, TARGETING_SEEDS)}


def decision(results_dir=held.ROOT / "benchmarks" / "results"):
    """Whether the rule adopts the screen for cpgps, from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    return bool(all(c["pass"] for what in ("B", "C1", "C2") for c in load(what) if c["case"].startswith("summary"))
                and all(c["pass"] for c in load("clean")) and all(c["pass"] for c in load("targeting")))


if __name__ == "__main__":
    for what in sys.argv[1:] or list(RUNNERS):
        write(f"{STEM}-{what}", RUNNERS[what](), notes=__doc__.split("\n\n")[0])
