"""iSAM2 online against the EKF at each SAR look (issue 6): a pre-registered paired comparison.

The issue asks that iSAM2's online estimates be "at least as good as the EKF's at each SAR look".
After the two model fixes of 2026-12-16 the two estimators hold the same information at a
mission's last epoch (``tests/test_graph.py``), so the online target errors of the two differ by
the IMU-model difference only (bias variables over 60 s segments against the EKF's reduced-order
white noise) and a ranking of their RMS on a finite sample is a coin toss at the 1 % level.
What can be decided is non-inferiority. This protocol was fixed (and committed) before its runs
were computed:

- missions: ``scenarios/u2_racetrack.toml`` cut at 602 s (both SAR sets, 150 s and 600 s), all
  three receivers; seeds 60001-60300 (300 runs per receiver), not used by any earlier study;
- estimators: ``ekf`` and ``isam2`` (the online answer: at each epoch the estimate available then);
- statistic: RMS of the 3-D target error after each SAR set, iSAM2 online over the EKF on the same
  runs, with the 95 % paired BCa bootstrap interval of the comparison report
  (``analysis.metrics.paired_rms_ratio``: 4,000 resamples, seed 0);
- decision, per receiver and SAR set: **at least as good** when the upper bound is at most
  ``MARGIN`` = 1.05 (worse by at most 5 %, against the paper's smallest GPS effect of 13 %; the
  margin proposed in the 2026-12-16 note, before these runs); ``better`` when the upper bound is
  below 1, ``worse`` when the lower bound is above 1. The tighter 2 % margin is reported beside it.
  All six must pass.

``--quick``: 3 runs per receiver, a smoke run of the code path; its verdicts mean nothing.

The runs are kept in ``<temp>/fgsar-bench-online[-quick]`` (a study directory: a run that is
stopped resumes there, keeping the runs already computed); delete it to start afresh.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
SEED0 = 60001
RUNS = 300  # per receiver (a CHOICE: about 50 minutes on 2 cores; study E's 160 runs gave intervals 0.012-0.036 wide)
DURATION_S = 602.0  # just past the second SAR set at 600 s
MARGIN = 1.05
TIGHT_MARGIN = 1.02
RMS_KEYS = {"target_set1": "rms_initial_ft", "target_set2": "rms_final_ft"}  # analysis.paper_tables.targeting_table


def _verdict(lo, hi, margin):
    if hi < 1.0:
        return "better"
    if lo > 1.0:
        return "worse" + ("" if hi <= margin else ", beyond the margin")
    return "at least as good (tie)" if hi <= margin else "undecided"


def run(quick=False):
    from analysis.metrics import run_errors
    from analysis.report import summarize
    from fgsar.study import montecarlo

    runs, duration_s = 3 if quick else RUNS, DURATION_S
    seeds = tuple(range(SEED0, SEED0 + runs))
    out = Path(tempfile.gettempdir()) / ("fgsar-bench-online" + ("-quick" if quick else ""))
    st = montecarlo.Study(scenario=str(SCENARIO), out_dir=str(out), receivers=montecarlo.RECEIVERS,
                          estimators=("ekf", "isam2"), seeds=seeds, duration_s=duration_s)
    t0 = time.perf_counter()
    done, failed = montecarlo.run_study(st, score=run_errors)
    wall = time.perf_counter() - t0
    if failed:
        raise RuntimeError(f"online benchmark: {len(failed)} runs failed: {failed[:3]}")
    rows, _meta, _runs, _failures = summarize(out)
    cases, all_pass = [], True
    for receiver, ests in rows.items():
        paired = ests["isam2"]["paired"]
        for key in ("target_set1", "target_set2"):
            if key not in paired:
                continue
            ratio, lo, hi = (float(x) for x in paired[key])
            rms_key = RMS_KEYS[key]
            ok = hi <= MARGIN
            all_pass &= ok
            cases.append({"case": f"{receiver}: iSAM2 online / EKF, RMS 3-D target after {key[-4:]} "
                                  f"({paired['runs']} paired runs)",
                          "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                          "ratio": ratio, "ci95": [lo, hi], "margin": MARGIN, "pass": bool(ok),
                          "verdict": _verdict(lo, hi, MARGIN), "verdict_2pct": _verdict(lo, hi, TIGHT_MARGIN),
                          **{f"{name}_target_rms_ft": float(ests[name][rms_key]) for name in ("ekf", "isam2")}})
        pos = [float(x) for x in paired["position"]]
        cases.append({"case": f"{receiver}: iSAM2 online / EKF, RMS 3-D aircraft position over the window",
                      "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"),
                      "ratio": pos[0], "ci95": [pos[1], pos[2]], "verdict": _verdict(pos[1], pos[2], MARGIN)})
    cases.append({"case": f"study wall time ({len(done)} runs computed now, 2 estimators, {duration_s:.0f} s)", "median_s": wall,
                  "min_s": wall, "max_s": wall, "all_pass": bool(all_pass) if not quick else None})
    return write("online" + ("-quick" if quick else ""), cases,
                 f"Pre-registered (see the module docstring): seeds {seeds[0]}-{seeds[-1]}, {runs} runs per receiver, "
                 f"{duration_s:.0f} s, margin {MARGIN}. {'QUICK smoke run: verdicts mean nothing.' if quick else ''}")
