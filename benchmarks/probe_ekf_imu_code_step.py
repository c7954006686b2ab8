"""Probe (trust): the EKF IMU watch judging a failure a code step or the IMU's before it repairs.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why
(``probe_ekf_imu_screened``'s outcome, design notes): one satellite's pseudoranges stepped +30 m
make the watch repair falsely, because a chain of four rows with the clock unknown (the U-2's
four-channel receiver) turns any one row's step into a displacement, and the test has no
redundancy at an epoch; ``ekf-paper`` on sgps (on by default since ``probe_ekf_imu_attitude``) lost
13-41 % RMS on that record (tuning seeds 1001-1004). The time history tells them apart: a code
step's displacement is a constant from the step on, the IMU's velocity error moves the antenna
from the start of an interval on at a rate of at least the jump per interval. The change
(``EkfOptions.imu_watch_code_steps``, ``imu_watch.IMU_WATCH_CODE_STEP_EPOCHS`` = 4,
``dead_reckoning.jump_or_ramp``): a failing chain's displacements since its anchor are fitted as
a constant (the anchor's own noise) plus a jump from an epoch on, and as a constant plus a ramp
from an interval's start on (six parameters each, every onset tried); the jump fitting better
(smaller weighted residual sum of squares) anchors the chain again with no repair; while the
jump's fit has no more than four tested epochs from its onset on, the failure is held (at most
four epochs), then judged. Where the ramp fits better the repair is made as today. The judgement
only withholds repairs (the chains do not feed the filter), so a run without a failing chain is
equal to the bit either way.

Development look (tuning seeds 1001-1002, 600 s, off / now / judged, pooled RMS): ``ekf-paper``
sgps, one satellite +30 m: 11.26 / 12.44 / 11.26 m (no repair, off's answer); +10 m: one false
repair left of two; IMU faults (12 runs): equal but for two runs (gyro axis 2 11.06 -> 9.75 m,
accel axis 0 8.68 -> 8.18 m, the repair held a few epochs); the full EKF sgps, ``ekf-paper`` dgps:
every IMU fault judged the IMU's, answers equal or within 0.1 m; ``ekf-paper`` cpgps +30 m: the
false repair made RMS lower there (1.48 -> 1.15 m, 2.54 -> 2.25 m; its carrier-only filter takes
no code, so the step harms nothing the repair could mend) and the judged arm gives off's answer.
A first prototype, a constant from the anchor's next epoch on allowed as a jump, judged three IMU
faults code steps (the full EKF sgps, a 1 m/s step, 6.3 -> 30.9 m): the anchor's own code noise
is a constant in every later displacement, hence the common constant in both fits.

- code: the working tree after the change; two arms in one process: "now"
  (``imu_watch_code_steps`` False, today's) and "judged" (True); every other option the
  filter's default (the watch as by default);
- the cells where the watch is on by default: (ekf, sgps), (ekf, dgps), (ekf-paper, sgps / dgps /
  cpgps); seeds 7725-7732 (not used before), none of the tuning seeds;
- A1, clean missions: the U-2 scenario cut at 1,200 s and ``fighter_targeting``, every receiver,
  both flavours, seeds 7725-7728: "judged"'s repairs, its answers against "now" (equal to the bit
  where neither made one). No A2 (the targeting study's runs): the last three probes found no
  failing chain there (largest statistic 16.4-19.6 against the gate's 31.8), and without a failure
  the judgement does nothing;
- B, the gross-error mission (U-2 600 s, SAR thinned by 5), the six sub-floor IMU faults of
  ``probe_ekf_imu_watch`` from epoch 300, seeds 7725-7732 (48 runs per cell): per run and arm RMS
  3-D position, mean position NEES from 310 s, final target error, repairs, time;
- C, the same mission with each of ``probe_gross_errors``'s corrupt records that is not the IMU's
  (as ``probe_ekf_imu_screened``'s C) and one more, one satellite +10 m from epoch 300 on (a
  third of that probe's step), seeds 7725-7728 (40 runs per cell): per run and arm RMS, NEES,
  final target, repairs and code steps;
- decision rule, per cell: "judged" becomes the cell's default (``IMU_WATCH_CODE_STEPS_BY_RECEIVER``)
  if B "judged" against "now" pooled RMS at most 1.02 times plus 0.01 m, pooled target at most 1.05
  times plus 0.05 m, mean NEES at most 1.05 times, no run's RMS above 1.25 times its "now" RMS plus
  0.1 m; C no run's RMS above 1.25 times its "now" RMS plus 0.1 m, pooled RMS at most 1.02 times
  plus 0.01 m and pooled target at most 1.05 times plus 0.05 m; and A1 no repair or code step in
  the cell, equal to the bit. Otherwise the cell stays as it is. Reported either way, with C's
  repairs and code steps per record.

Outcome (2026-12-25, 12:28-12:49 UTC, two processes on 2 cores, a development look beside them
part of the time; code 12fd473; ``benchmarks/results/probe-ekf-imu-code-step-*.json``;
``decision()``): **adopted for (ekf-paper, sgps) and (ekf-paper, cpgps)**, not for the other three
cells. B, now / judged, pooled RMS, target, mean NEES over 48 faulty runs: (ekf-paper, sgps) 8.957 /
8.952 m, 16.53 / 16.55 m, 2.33 / 2.32; (ekf-paper, cpgps) 2.608 / 2.629 m, 5.17 / 5.25 m, 13.9 /
14.6 (inside 1.05 times, 14.64); (ekf, sgps) 5.673 / 5.677 m but target 8.44 / 9.41 m, past 1.05
times plus 0.05 (a pitch burst, seed 7730: the failure held, a third repair, its target 15.5 -> 31.7
m); (ekf, dgps) 1.585 / 1.601 m, target 4.03 / 4.86 m, NEES 9.15 / 9.39, and one run past its bound
(the same pitch burst, 1.21 -> 1.96 m); (ekf-paper, dgps) 1.669 / 1.772 m, NEES 6.63 / 8.09, one run
past its bound (a 2 m/s step, seed 7730, 1.10 -> 4.16 m: jump and ramp fitted within 0.1 of each
other four epochs after, 2.6 / 2.7, the failure held, then the chain left untested and anchored
again with the hold dropped, so no repair). C (40 records per cell), now / judged: (ekf-paper,
sgps) pooled 8.18 / 7.69 m, target 14.32 / 14.25 m, false repairs 4 / 0 (the +30 m step's four runs
13.2 / 9.8 m); (ekf-paper, cpgps) 2.23 / 2.06 m, target 5.14 / 5.18 m, repairs 24 / 4 (left: the
+1e6 m pseudorange, one per run: a chain anchored at that epoch took the row as its reference, the
carrier-only filter screening no code, and failed at its first test, too few epochs to judge;
seed 7725 looked at after the outcome); (ekf-paper, dgps) 1.555 / 1.550 m, repairs 3 / 0; the
full EKF made no false repair on any record, so C is equal there. A1: 48 clean missions per flavour,
no repair or code step, equal to the bit. Median run time on B 2.29 / 2.32 s (sgps), no cost to
speak of. What this leaves: the judgement cannot tell a velocity step of about 2 m/s from a code
step within four epochs at the raw code's noise (2.7 m per axis), and a held failure whose chain
re-anchors before it is judged is dropped.

``python -m benchmarks.probe_ekf_imu_code_step [RECEIVER ... | records | clean]`` writes
``benchmarks/results/probe-ekf-imu-code-step-{RECEIVER,records,clean}.json``.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import probe_ekf_imu_onset as onset
from benchmarks import probe_ekf_imu_screened as screened
from benchmarks.harness import write

BASE_COMMIT = "71ed11b"
SEEDS = tuple(range(7725, 7733))
CLEAN_SEEDS = SEEDS[:4]
ARMS = {"now": False, "judged": True}
CELLS = screened.CELLS
STEM = "probe-ekf-imu-code-step"
ROOT = Path(__file__).resolve().parents[1]


def _run(missions, flavour, arm):
    """The EKF on ``missions`` (one or a batch), its defaults, with the arm's judgement."""
    from fgsar.estimators import default_options, ekf

    one = not isinstance(missions, list)
    opt = default_options(flavour, (missions if one else missions[0]).receiver)
    opt = dataclasses.replace(opt, imu_watch_code_steps=ARMS[arm])
    t = time.perf_counter()
    est = ekf.run(missions, opt)
    return est, time.perf_counter() - t


def _step_10m(mission, k=300):
    """One satellite's pseudoranges +10 m from epoch ``k`` on (the satellite of
    ``probe_gross_errors``'s +30 m step: the first in view at k)."""
    m = copy.deepcopy(mission)
    g = m.gnss
    j = int(np.flatnonzero(g.sv_id[k] > 0)[0])
    g.rover.pseudorange_m[(g.sv_id == g.sv_id[k, j]) & (np.arange(g.time_s.size) >= k)[:, None]] += 10.0
    return m


def run_receiver(rx, quick=False):
    flavours = tuple(fl for fl, r in CELLS if r == rx)
    return onset.run_receiver(rx, quick, SEEDS, _run, ARMS, "judged", "now", "now", flavours)


def run_records(seeds=CLEAN_SEEDS):
    """C: the non-IMU corrupt records and the +10 m step, every cell, both arms."""
    return screened.run_records(seeds, _run, tuple(ARMS), "judged", "now", CELLS,
                                (("one satellite +10 m from the epoch on", _step_10m),), target=True)


def run_clean(seeds=CLEAN_SEEDS):
    """A1: "judged"'s repairs and code steps on clean missions, its answers against "now"."""
    from benchmarks.probe_ekf_fault_inflation import _equal, clean_missions

    cases = []
    for name, rx, ms, _truths in clean_missions(("sgps", "dgps", "cpgps"), seeds):
        for fl in ("ekf", "ekf-paper"):
            ests = {a: [_run(m, fl, a)[0] for m in ms] for a in ARMS}
            acted = sum(("imu watch" in e.rejected_by_kind) for e in ests["judged"])
            eq = _equal(ests["now"], ests["judged"])
            cases.append({"case": f"A1 {name} {rx} {fl}", "runs": len(ms), "runs_with_repairs_or_code_steps": int(acted),
                          "equal_to_the_bit": bool(eq), "pass": bool(acted == 0 and eq)})
            print(cases[-1], flush=True)
    return cases


def decision(results_dir=ROOT / "benchmarks" / "results"):
    """{(flavour, receiver): adopted} by the rule, from the stored files."""
    load = lambda what: json.loads((results_dir / f"{STEM}-{what}.json").read_text())["cases"]  # noqa: E731
    b, recs = screened.cell_verdicts(load, CELLS, "judged_vs_now_pass")
    a1 = {}
    for c in load("clean"):
        _, _, rx, fl = c["case"].split()
        a1[fl, rx] = a1.get((fl, rx), True) and c["pass"]
    return {cell: bool(b[cell] and recs[cell] and a1[cell]) for cell in CELLS}


if __name__ == "__main__":
    for what in sys.argv[1:] or ["sgps", "dgps", "cpgps", "records", "clean"]:
        runner = {"clean": run_clean, "records": run_records}.get(what, lambda w=what: run_receiver(w))
        write(f"{STEM}-{what}", runner(), notes=__doc__.split("\n\n")[0])
