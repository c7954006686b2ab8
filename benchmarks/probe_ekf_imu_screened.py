"""Probe (trust): the EKF IMU watch testing the rows the filter's code screen left out, guarded
against gross ones.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why (design
notes, "the EKF watch's blind spot with four satellites"; tuning seeds 1001-1004): after a 1 m/s
accelerometer step the filter's code screen left one of the four pseudoranges out at each of ~40
epochs, and the watch, which tests a chain with the rows the screen took (four needed, the clock
unknown), tested nothing for 40 s: no repair, 8.0 m RMS, NEES 14 (clean 3.5 m). Testing every row
the chain's anchor took made one false IMU repair on each gross pseudorange record (a displacement
test of four rows has no redundancy against one bad row). The change
(``imu_watch.IMU_WATCH_SCREENED_MAX_M``): a row the screen left out at the test epoch is tested too
when its residual change since the anchor is within 1,000 m of the median of the chain's rows'
(a CHOICE: four times the largest position error a fault under the spike floors makes within the
watch's reach, 5 m/s for 50 s; far under the gross records' 1e4-1e7 m); 0 restores today's form.
Development look (tuning seeds, the full EKF): sgps 24 faulty runs pooled 5.16 -> 4.77 m, NEES 2.92
-> 2.05 (that step 8.0 -> 3.5 m); dgps (unguarded form) 1.89 -> 1.68 m, NEES 10.5 -> 5.0; on the
gross records (seeds 1001-1002, sgps) no repair with the guard where the unguarded form made one
each; one satellite +30 m from 300 s on still makes one repair (2.63 -> 2.87 m and 6.69 -> 6.41 m).

- code: the working tree after the change; two arms in one process: "taken" (``IMU_WATCH_SCREENED_MAX_M``
  0, today's) and "screened" (1,000 m); every option the filter's default (the watch as by default);
- the cells where the watch is on by default: (ekf, sgps), (ekf, dgps), (ekf-paper, sgps / dgps /
  cpgps); seeds 7717-7724 (not used before), none of the tuning seeds;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, every receiver,
  both flavours, seeds 7717-7720: "screened"'s repairs, its answers against "taken" (equal to the
  bit where it made none);
- A2, the targeting study's missions (U-2 700 s, seeds 90001-90100, every receiver, both flavours,
  batches of 25): "screened"'s repairs and largest statistic;
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the six sub-floor IMU faults of
  ``probe_ekf_imu_watch`` from epoch 300, seeds 7717-7724 (48 runs per cell): per run and arm RMS
  3-D position, mean position NEES from 310 s, final target error, repairs, time;
- C, the same mission with each of ``probe_gross_errors``'s corrupt records that is not the IMU's
  (a pseudorange +1e6 m, a sign-flipped satellite position, ten epochs of one channel +1e4 m, the
  baro +5,000 m, a SAR range +1 km and range rate +50 m/s, a receiver clock +1 ms, one satellite
  +30 m from 300 s on, the baro +20 m from 300 s on), seeds 7717-7720 (36 runs per cell): per run
  and arm RMS, NEES, repairs;
- decision rule: ``IMU_WATCH_SCREENED_MAX_M`` becomes 1,000 m if, in every cell above: B
  "screened" against "taken" pooled RMS at most 1.02 times plus 0.01 m, pooled target at most 1.05
  times plus 0.05 m, mean NEES at most 1.05 times, no run's RMS above 1.25 times its "taken" RMS
  plus 0.1 m; C no run's RMS above 1.25 times its "taken" RMS plus 0.1 m and pooled RMS at most 1.02
  times plus 0.01 m; A1 no repair and equal to the bit; A2 no repair. Otherwise it stays 0.
  Reported either way, with C's repairs.

Outcome (2026-12-25, 11:21-11:40 UTC, two processes on 2 cores, calibration 58.7 ms at the end: a
slow hour; code f95f148; ``benchmarks/results/probe-ekf-imu-screened-*.json``; ``decision()``
False): **not adopted**, ``IMU_WATCH_SCREENED_MAX_M`` stays 0. It missed on C in the cell
(ekf-paper, dgps): one satellite +30 m from 300 s on made 2-4 false IMU repairs per run and 1.0-2.8
m became 7.5-8.1 m (pooled over the cell's 36 records 1.88 -> 3.18 m): a four-row displacement test
cannot tell one satellite's step from the IMU's, and the guard is for gross rows only. B held in
every cell, taken / screened: the full EKF sgps 5.75 / 5.25 m, target 8.73 / 7.65 m, NEES 4.14 /
3.01 (the 1 m/s steps 7.30 / 5.26 m, NEES 8.5 / 3.0); dgps 1.92 / 1.69 m, NEES 12.4 / 6.8 (the 1 m/s
steps 2.41 / 1.84 m, NEES 40.1 / 13.2); ``ekf-paper`` dgps 2.06 / 1.77 m, NEES 8.0 / 5.6; cpgps 2.41 /
2.24 m, NEES 12.0 / 7.3; sgps equal to the bit (its code screen leaves no row out on these faults).
C elsewhere: the full EKF sgps 5.057 / 5.067 m and dgps 1.645 / 1.658 m, one false repair on each
+30 m step run (at most 2.86 -> 3.11 m and 1.08 -> 1.34 m), none on the gross records (the guard
held them out). Found beside the rule, with today's form: ``ekf-paper``'s watch, on by default for
sgps and cpgps since ``probe_ekf_imu_attitude`` (which had no C records), makes false repairs there:
sgps one per +30 m step run (4 of 36 records), cpgps two per run on the +1e6 m pseudorange and the
ten epochs of +1e4 m (its carrier-only filter has no code screen, so the watch sees those rows) and
one per +30 m step run (20 of 36). A1: 48 clean missions, no repair, equal to the bit; A2: the
targeting study's EKF runs, no repair.

``python -m benchmarks.probe_ekf_imu_screened [RECEIVER ... | records | clean | targeting]`` writes
``benchmarks/results/probe-ekf-imu-screened-{RECEIVER,records,clean,targeting}.json``.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import probe_ekf_imu_onset as onset
from benchmarks import probe_ekf_imu_watch as first
from benchmarks.harness import write

BASE_COMMIT = "1e432a5"
SEEDS = tuple(range(7717, 7725))
CLEAN_SEEDS = SEEDS[:4]
ARMS = {"taken": 0.0, "screened": 1000.0}
CELLS = (("ekf", "sgps"), ("ekf", "dgps"), ("ekf-paper", "sgps"), ("ekf-paper", "dgps"), ("ekf-paper", "cpgps"))
STEM = "probe-ekf-imu-screened"
ROOT = Path(__file__).resolve().parents[1]


def _run(missions, flavour, arm):
    """The EKF on ``missions`` (one or a batch), its defaults, with the arm's guard."""
    from fgsar.estimators import default_options, ekf

    w = importlib.import_module("fgsar.estimators.ekf.imu_watch")
    keep = w.IMU_WATCH_SCREENED_MAX_M
    w.IMU_WATCH_SCREENED_MAX_M = ARMS[arm]
    try:
        one = not isinstance(missions, list)
        opt = default_options(flavour, (missions if one else missions[0]).receiver)
        t = time.perf_counter()
        est = ekf.run(missions, opt)
        return est, time.perf_counter() - t
    finally:
        w.IMU_WATCH_SCREENED_MAX_M = keep


def run_receiver(rx, quick=False):
    flavours = tuple(fl for fl, r in CELLS if r == rx)
    return onset.run_receiver(rx, quick, SEEDS, _run, ARMS, "screened", "taken", "taken", flavours)


def run_records(seeds=CLEAN_SEEDS, run=_run, arms=tuple(ARMS), new="screened", base="taken", cells=CELLS,
                extra=(), target=False):
    """C: the non-IMU corrupt records, every cell, arms ``arms`` (``run(mission, flavour, arm)``),
    ``new`` against ``base``; ``extra``: more records, ``(kind, corrupt(mission))``; ``target``: the
    rule bounds the pooled final target too (1.05 times plus 0.05 m)."""
    from benchmarks.probe_ekf_fault_inflation import _figures, _sims
    from benchmarks.probe_gross_errors import CASES, PREDICTION_CASES, SAR_CASES, corrupt
    from fgsar.scenario import load_scenario

    gross = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    kinds = [(c, lambda m, c=c: corrupt(m, c)) for c in (*CASES, *SAR_CASES, *PREDICTION_CASES)
             if c != "clean" and "IMU" not in c]
    kinds += list(extra)
    cases = []
    for rx in dict.fromkeys(r for _, r in cells):
        missions, truths = _sims(gross, rx, seeds)
        for fl in (f for f, r in cells if r == rx):
            rows = []
            for kind, make in kinds:
                for m, t, seed in zip(missions, truths, seeds):
                    bad = make(m)
                    row = {"case": f"C {rx} {fl} {kind} seed {seed}"}
                    for arm in arms:
                        est, dt = run(bad, fl, arm)
                        f = _figures(est, t)
                        row[arm] = {"rms_m": f["pos_sq_m2"] ** 0.5, "nees_window": f["nees_window"],
                                    "repairs": first._repairs(est), "seconds": dt, "pos_sq_m2": f["pos_sq_m2"],
                                    "target_sq_m2": f["target_sq_m2"], "kinds": est.rejected_by_kind}
                    rows.append(row)
                    print(row["case"], {a: (round(row[a]["rms_m"], 2), row[a]["repairs"]) for a in arms}, flush=True)
            pooled = {a: float(np.sqrt(np.mean([r[a]["pos_sq_m2"] for r in rows]))) for a in arms}
            tgt = {a: float(np.sqrt(np.mean([r[a]["target_sq_m2"] for r in rows]))) for a in arms}
            worst = all(r[new]["rms_m"] <= 1.25 * r[base]["rms_m"] + 0.1 for r in rows)
            ok = bool(worst and pooled[new] <= 1.02 * pooled[base] + 0.01
                      and (not target or tgt[new] <= 1.05 * tgt[base] + 0.05))
            cases.extend(rows)
            cases.append({"case": f"summary C {rx} {fl}", "pooled_rms_m": pooled, "pooled_target_m": tgt,
                          "no_run_past_its_bound": bool(worst),
                          "repairs": {a: int(sum(r[a]["repairs"] for r in rows)) for a in arms}, "C_pass": ok})
            print(cases[-1], flush=True)
    return cases


def cell_verdicts(load, cells, vs_key):
    """From a probe's stored files (``load(what)`` their cases): ({cell: B passed, with the arms'
    comparison ``vs_key``}, {cell: C passed}), cells as (flavour, receiver)."""
    b = {}
    for rx in dict.fromkeys(r for _, r in cells):
        for c in load(rx):
            if c["case"].startswith("summary"):
                b[c["case"].split()[2], rx] = bool(c["B_pass"] and c[vs_key])
    recs = {tuple(c["case"].split()[3:1:-1]): c["C_pass"] for c in load("records") if c["case"].startswith("summary")}
    return b, recs


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """True if the guard's 1,000 m is adopted by the rule, from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    b, recs = cell_verdicts(load, CELLS, "screened_vs_taken_pass")
    a1 = all(c["pass"] for c in load("clean"))
    a2 = all(c["pass"] for c in load("targeting"))
    return bool(all(b[cell] and recs[cell] for cell in CELLS) and a1 and a2)


if __name__ == "__main__":
    for what in sys.argv[1:] or ["sgps", "dgps", "cpgps", "records", "clean", "targeting"]:
        if what == "clean":
            cases = first.run_clean(CLEAN_SEEDS, _run, tuple(ARMS), "A1")
        elif what == "targeting":
            cases = onset.run_targeting(onset.TARGETING_SEEDS, _run, "screened")
        elif what == "records":
            cases = run_records()
        else:
            cases = run_receiver(what)
        write(f"{STEM}-{what}", cases, notes=__doc__.split("\n\n")[0])
