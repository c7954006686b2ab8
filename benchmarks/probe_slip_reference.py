"""Probe (trust; issue 18's baseline): the EKF's slip test, measured against the INS's motion alone.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: the
EKF's cycle-slip test (``GnssUpdates._cycle_slips``) compares each channel's change of
single-difference carrier phase with the change of range over "the antenna motion the INS
predicts", less the median over the channels, against 0.1 m. Its reference for the previous
epoch is that epoch's corrected antenna; the antenna at this epoch is the one after every update
since, so the baro updates (at this epoch's own instant, before the GNSS update) and the SAR
updates between are counted as motion. For the paper's reduced filter (``ekf-paper``), whose
height and position corrections are larger, this is what its false restarts on clean missions
were (design notes, "ekf-paper restarts ambiguities on clean data": 38 / 27 / 1 / 6 / 5 on five of
eight tuning missions). Development look (tuning seeds 1001-1008, the study's cpgps mission cut at
700 s, ekf-paper, with a truth decomposition of the statistic on 1002): at its flagged epochs past
the first ten the measurement side of the statistic was below 0.035 m and the prediction side
0.06-0.13 m with a velocity error of 0.01-0.02 m/s, i.e. position corrections, not motion. With
the reference moved by every feedback correction since (the change, "fed-back") ekf-paper's
restarts fell to 23 / 1 / 0 / 6 / 1 (the remaining ones in its first eleven epochs, where its
velocity is 0.1-0.2 m/s off: the prediction itself), pooled RMS 3-D position 1.72 -> 1.59 m,
mean position NEES 2.78 -> 2.27 (detection off: 1.53 m, 1.83); the full EKF (its two restarts in
the first two epochs) equal to 1 mm. A second candidate adds a threshold scaled by the
prediction's sigma ("fed-back-gate4": the larger of 0.1 m and 4 sigma, sigma^2 = dt^2 g' P_v g +
2 sigma_sd^2, P_v the velocity covariance before the GNSS update, g the channel's line of sight
less the mean over the continuing channels (a CHOICE: the mean standing in for the median), sigma_sd
the single-difference phase sigma); on the same look ekf-paper 1.55 m, NEES 1.90, restarts 4 / 0 /
0 / 0 / 1; its cost: a slip smaller than the gate goes undetected while the velocity is uncertain
(the first epochs, after an outage). Gate values 3, 4, 5 were looked at; 4 is the candidate.

- code: the working tree; ``EkfOptions.slip_reference`` "corrected" (today) against "fed-back",
  and "fed-back" with ``slip_gate_sigma=4.0``; estimators ``ekf-paper`` and ``ekf`` judged,
  ``ekf-white-bias`` reported; one process, the same missions for every arm;
- receivers: cpgps only (the only receiver with a slip test); seeds 7601-7625 (not used
  before), none of the tuning seeds;
- A, clean missions: the U-2 scenario cut at 700 s as shipped (the targeting study's mission),
  seeds 7601-7620: RMS 3-D position, mean position NEES, final target 3-D error, channels
  restarted (every one false: the simulation has no slips);
- B, independent true slips: the RTK scenario cut at 300 s, 0.003 slips per second per
  satellite, seeds 7621-7625: the true slips found (epoch, channel), RMS;
- C, true slips by hand on the outage tests' 600 s mission (no SAR), seeds 7601-7610: one
  channel +1 cycle at epoch 5 (the gate's cost: the filter not yet settled), one channel +1
  cycle at epoch 300, two channels (1, -2) and all four (1, -2, 3, 5) cycles at epoch 300:
  RMS, whether each slipped channel restarted within two epochs (the full EKF's deferred
  majority verdict restarts one epoch later);
- E, the README's missions (700 s, seeds 90001-90100, cpgps): ekf and ekf-paper with the arm the
  rule picks against "corrected": the number of missions whose answers differ and the largest
  position difference (reported; a difference means the README's figures need the targeting
  rerun);
- decision rule, for each of ekf-paper and ekf, against "corrected": A1 pooled RMS at most 1.02
  times plus 0.01 m, A2 the mean of the runs' mean NEES at most 1.05 times, A3 channels restarted
  (summed) at most as many; B every true slip "corrected" finds found, each run's RMS at most 1.05
  times plus 0.02 m; C pooled RMS over the 40 runs at most 1.05 times plus 0.02 m. "fed-back"
  becomes the default for every EKF flavour if it holds all. "fed-back-gate4" becomes the default
  instead if it holds all of them too, finds in B and C every slip "fed-back" finds, has C's
  pooled RMS at most 1.05 times "fed-back"'s plus 0.02 m, and on ekf-paper A's pooled RMS at most
  0.98 times "fed-back"'s (the gate's extra mechanism earns its place by 2 %). Otherwise the
  reference stays "corrected". Reported either way.

Outcome (2026-12-25, 16.4 min on 2 cores, commit 38dd1a5; ``benchmarks/results/probe-slip-reference.json``):
**the rule missed; the reference stays "corrected"** (both candidates rejected). "fed-back" held every
rule on ekf-paper (A, 20 clean missions: pooled RMS 3-D position 2.138 -> 2.121 m, mean NEES 3.23 ->
3.24, false restarts 61 -> 24; B: every true slip found, RMS equal; C: pooled 1.989 -> 2.057 m,
within 1.05 x + 0.02 = 2.109) and every rule but A3 on the full EKF: one false restart more (5
against 4; seed 7613, a third channel-0 restart at epoch 3, RMS 0.8965 -> 0.8963 m); its pooled
RMS equal within 0.01 mm. "fed-back-gate4": every false restart gone (A: 0
for both), but it hid the one-cycle slip at epoch 5 on 4 of 10 ekf-paper missions (C) and missed
its 2 % on ekf-paper (A 2.148 m against 2.121). What it teaches: on fresh seeds the false restarts
are rarer than on the tuning seeds of the development look (61 over 20 missions, 51 of them on two,
against 77 over eight), and removing them is mixed per run for the reduced filter (A: 7613 2.19 ->
1.72 m, 7610 1.79 -> 1.42, but 7612 1.99 -> 2.21, 7614 1.04 -> 1.28; C seed 7605 1.15-1.34 -> 2.0-2.2
m): a restart also resets an ambiguity that has absorbed the correlated range errors the reduced
filter takes as white. So they are not a large part of the graph's cpgps aircraft gain over it
(ratio 0.21): about 1 % of its pooled aircraft RMS here. E not run (no arm picked).

``python -m benchmarks.probe_slip_reference`` writes ``benchmarks/results/probe-slip-reference.json``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_slip_majority import _figures, rtk_slip_mission
from benchmarks.probe_slip_step import _slipped

BASE_COMMIT = "02944f8"
SEEDS = tuple(range(7601, 7626))
A_SEEDS, B_SEEDS, C_SEEDS = SEEDS[:20], SEEDS[20:], SEEDS[:10]
E_SEEDS = tuple(range(90001, 90101))
ARMS = {"corrected": dict(slip_reference="corrected"),
        "fed-back": dict(slip_reference="fed-back"),
        "fed-back-gate4": dict(slip_reference="fed-back", slip_gate_sigma=4.0)}
FLAVOURS = ("ekf-paper", "ekf", "ekf-white-bias")
JUDGED = ("ekf-paper", "ekf")
#: (label, epoch, channels, cycles)
SLIPS = (("one channel, 1 cycle, epoch 5", 5, (0,), (1,)), ("one channel, 1 cycle, epoch 300", 300, (1,), (1,)),
         ("two channels, epoch 300", 300, (0, 1), (1, -2)), ("four channels, epoch 300", 300, (0, 1, 2, 3), (1, -2, 3, 5)))
ROOT = Path(__file__).resolve().parents[1]


def _options(name, arm):
    from fgsar.estimators import default_options

    return dataclasses.replace(default_options(name, "cpgps"), **ARMS[arm])


def _arms(m, truth):
    from fgsar.estimators.ekf.filter import _Filter

    out = {}
    for name in FLAVOURS:
        out[name] = {}
        for arm in ARMS:
            filt = _Filter([m], _options(name, arm))
            out[name][arm] = _figures(filt.run()[0], truth) | {"slips": [[int(k), int(j)] for k, j, _ in filt.slips]}
    return out


def _pooled(rows, name, arm):
    return float(np.sqrt(np.mean([r[name][arm]["rms_m"] ** 2 for r in rows])))


def _found(row, name, arm, true):
    return {tuple(s) for s in row[name][arm]["slips"]} & set(true)


def _holds(groups, name, arm, ref="corrected"):
    A, B, C = groups["A"], groups["B"], groups["C"]
    mean_nees = lambda a: float(np.mean([r[name][a]["nees"] for r in A]))  # noqa: E731
    restarts = lambda a: sum(len(r[name][a]["slips"]) for r in A)  # noqa: E731
    return {"A1": _pooled(A, name, arm) <= 1.02 * _pooled(A, name, ref) + 0.01,
            "A2": mean_nees(arm) <= 1.05 * mean_nees(ref),
            "A3": restarts(arm) <= restarts(ref),
            "B": all(_found(r, name, arm, r["true"]) >= _found(r, name, ref, r["true"])
                     and r[name][arm]["rms_m"] <= 1.05 * r[name][ref]["rms_m"] + 0.02 for r in B),
            "C": _pooled(C, name, arm) <= 1.05 * _pooled(C, name, ref) + 0.02}


def run(quick=False):
    from fgsar.estimators import ekf
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate
    from tests.test_faults import _outage_scenario

    t_start = time.perf_counter()
    cases = []
    groups = {"A": [], "B": [], "C": []}

    def add(group, label, m, truth, true=()):
        row = {"case": f"{group} {label}", **_arms(m, truth), "true": sorted(true)}
        groups[group].append(row)
        cases.append(row)
        print(row["case"], {n: {a: (round(row[n][a]["rms_m"], 3), len(row[n][a]["slips"])) for a in ARMS} for n in JUDGED},
              flush=True)

    u2 = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml")
    for seed in A_SEEDS[:2] if quick else A_SEEDS:
        m, truth, _ = simulate(u2.truncated(700.0), "cpgps", seed)
        add("A", f"clean seed {seed}", m, truth)
    for seed in B_SEEDS[:1] if quick else B_SEEDS:
        m, truth, true = rtk_slip_mission(seed)
        add("B", f"cycle slips seed {seed}", m, truth, true)
    for seed in C_SEEDS[:1] if quick else C_SEEDS:
        clean, truth, _ = simulate(_outage_scenario(), "cpgps", seed)
        for label, epoch, chans, cycles in SLIPS:
            add("C", f"{label} seed {seed}", _slipped(clean, chans, cycles, epoch), truth)
            row = groups["C"][-1]
            # restarted within two epochs of the slip, per channel
            row["found"] = {n: {a: [any(k in (epoch, epoch + 1) and j == c for k, j in row[n][a]["slips"]) for c in chans]
                                for a in ARMS} for n in FLAVOURS}
    A, B, C = groups["A"], groups["B"], groups["C"]
    rules = {n: {arm: _holds(groups, n, arm) for arm in ("fed-back", "fed-back-gate4")} for n in JUDGED}
    fb = all(all(rules[n]["fed-back"].values()) for n in JUDGED)
    gate_extra = {
        "B and C: every slip fed-back finds": all(
            _found(r, n, "fed-back-gate4", r["true"]) >= _found(r, n, "fed-back", r["true"]) for r in B for n in JUDGED)
            and all(all(g or not f for f, g in zip(r["found"][n]["fed-back"], r["found"][n]["fed-back-gate4"]))
                    for r in C for n in JUDGED),
        "C pooled at most 1.05 x fed-back + 0.02 m": all(
            _pooled(C, n, "fed-back-gate4") <= 1.05 * _pooled(C, n, "fed-back") + 0.02 for n in JUDGED),
        "ekf-paper A pooled at most 0.98 x fed-back": _pooled(A, "ekf-paper", "fed-back-gate4")
        <= 0.98 * _pooled(A, "ekf-paper", "fed-back")}
    gate = all(all(rules[n]["fed-back-gate4"].values()) for n in JUDGED) and all(gate_extra.values())
    pick = "fed-back-gate4" if gate else "fed-back" if fb else "corrected"
    summary = {g: {n: {a: {"pooled_rms_m": _pooled(groups[g], n, a),
                           "mean_nees": float(np.mean([r[n][a]["nees"] for r in groups[g]])),
                           "restarts": sum(len(r[n][a]["slips"]) for r in groups[g])} for a in ARMS} for n in FLAVOURS}
               for g in "ABC"}
    summary["A"]["target_rms_m"] = {n: {a: float(np.sqrt(np.mean([r[n][a]["target_m"] ** 2 for r in A]))) for a in ARMS}
                                    for n in FLAVOURS}
    cases.append({"case": "pooled figures per group, flavour and arm", "summary": summary})
    # E: the README's missions, the picked arm against "corrected"
    differ, largest = {n: 0 for n in JUDGED}, {n: 0.0 for n in JUDGED}
    if pick != "corrected":
        for seed in E_SEEDS[:2] if quick else E_SEEDS:
            m, _, _ = simulate(u2.truncated(700.0), "cpgps", seed)
            for n in JUDGED:
                a, b = (ekf.run(m, _options(n, arm)) for arm in (pick, "corrected"))
                d = float(np.max(np.abs(a.position_e_m - b.position_e_m)))
                differ[n] += d > 0.0
                largest[n] = max(largest[n], d)
    cases.append({"case": f"E the README's cpgps missions (700 s, seeds 90001-90100): {pick} against corrected",
                  "missions_that_differ": differ, "largest_position_difference_m": largest})
    cases.append({"case": "decision", "rules": rules, "gate_extra": gate_extra, "pick": pick,
                  "minutes": (time.perf_counter() - t_start) / 60.0})
    return cases


if __name__ == "__main__":
    write("probe-slip-reference", run(), notes=__doc__.split("\n\n")[0])
