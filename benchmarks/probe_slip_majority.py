"""Probe (trust; beside issue 20's ledger): a majority of cycle slips at one epoch is the prediction's error.

Pre-registered: this protocol was committed before its runs, and before the change it measures
was committed beyond a development prototype (BASE_COMMIT is the protocol's parent). Why: the
cycle-slip test (``noise.slipped_channels``, used by the EKF and the graph alike) compares each
channel's change of single-difference carrier phase with the change of range over the antenna
motion the INS predicts, less the median over the channels. An IMU fault makes that prediction
wrong on every line of sight at once, so the test flags most channels as slipped, and their
ambiguities restart: the carrier phase, the measurement that would have corrected the fault,
is thrown away at every epoch while the fault's error grows. Found on a gyro burst under the
spike repair's floors (ten increments +0.008 rad, 0.8 rad/s for 100 ms: a 4.6 deg roll step;
tuning seed 1001, the gross-error probe's mission, cpgps): the full EKF flagged 4 of 4 channels
from 2 s after the burst, went 111 m off with a 1.0 m position sigma for 17 s, 175 m at 350 s,
then settled 3 m off with a 0.57 m sigma for the rest of the mission (RMS 34.7 m, mean position
NEES 6,500). The change: as the code screen's rule (``noise.minority``: a screen's verdict is
kept only while it leaves out fewer than half of the measurements, because a majority failing
says the reference is wrong), a slip test that flags half or more of the continuing channels
(three or more) restarts none; the epoch's carrier rows then meet the prediction's error in the
update's screen (the EKF's widening at a majority failure, the graph's IMU screens). With two
channels both still restart (no majority is possible). Development look (tuning seeds 1001-1002,
cpgps, EKF, roll / pitch / heading / accelerometer bursts): RMS 34.7 / 1.63 / 1.65 / 1.50 m ->
0.52 / 0.55 / 0.62 / 0.53 m on 1001 (clean 0.35), 42.5 / 2.52 / 2.70 / 2.61 -> 2.03 / 2.06 / 2.02 /
2.08 m on 1002 (clean 1.78), mean position NEES 74-6,500 -> 10-88 (clean 2.0 and 5.2: still
over-confident after a fault, less so); the graph on 1001: batch pitch 5.80 -> 0.44 m, iSAM2
online heading 4.19 -> 1.87 m, roll 1.14 -> 0.50 m; clean answers equal.

- code: the working tree; ``noise.SLIP_MAJORITY_RESTARTS_NONE`` True against False, in one
  process (every estimator reads it at each test);
- receivers: cpgps only (sgps and dgps have no carrier phase, so no slip test: unaffected);
- seeds: 7531-7540 (not used before), none of the tuning seeds;
- A1, clean missions: the U-2 scenario cut at 1,200 s, cpgps, seeds 7531-7535: EKF, ekf-paper,
  batch and iSAM2 online (with the fixed-lag smoother on one builder), on and off: the largest
  difference of position and target between the two, the number of slip tests that flagged a
  majority, the channels restarted (every one a false slip: the simulation has none) and RMS 3-D
  position and mean position NEES;
- A2, true cycle slips: the RTK scenario (``u2_racetrack_rtk``) cut at 300 s, slips at 0.003 per
  second per satellite (as ``test_cycle_slips_are_detected...``), seeds 7536-7540: the EKF's and
  the batch builder's detected slips (epoch, channel) and the truth's, on and off, and their RMS
  3-D position;
- B, IMU bursts under the floors: the gross-error probe's mission (U-2 600 s, SAR thinned by 5),
  cpgps, seeds 7531-7536, from epoch 300: ten gyro increments +0.008 rad on the x, y or z axis,
  twenty accelerometer-x increments +0.25 m/s, and the clean mission; EKF, ekf-paper, batch,
  iSAM2 online and the fixed-lag smoother, on and off: RMS 3-D position, the final target's 3-D
  error and the mean position NEES;
- decision rule (the fixed-lag smoother reported, not judged): the rule stays on if all hold:
  A1 (and B0, the clean missions of B), restarted channels on at most off, and for each of EKF,
  ekf-paper, batch and iSAM2 online the pooled RMS on at most 1.02 times off plus 0.01 m and the
  mean of the runs' mean NEES on at most 1.05 times off; A2, every true slip detected by each of
  the EKF and the batch builder with the rule on as with it off, and each run's RMS on at most
  1.05 times off plus 0.02 m; B1, for each of
  EKF, ekf-paper, batch and iSAM2 online, the pooled RMS (root mean square over the 24 faulty
  runs) on at most off; B2, no faulty run of those four with RMS on above 1.25 times off plus
  0.1 m; B3, the EKF's mean of the runs' mean position NEES on at most off. Otherwise it is set
  off. Reported either way.

Revised before any evaluation run (the first commit of this protocol asked A1 and B0 for answers
within 1 mm, expecting no majority on clean data): the runner's check on tuning seeds 1001-1010
(``quick``: one seed per case) found slip tests flagging a majority on a clean 1,200 s mission,
all in the first three epochs (the prediction before the filter has settled: statistics -0.10 /
+0.19 m against the 0.1 m threshold), false slips that today restart two to four ambiguities;
with the rule on, none (tuning seed 1001, EKF: RMS 0.588 against 0.591 m, NEES 3.61 both). So a
clean mission's answers can change, and A1 / B0 now judge them by their errors.

Outcome (2026-12-25, 20.5 min, calibration 47.2 / 28.3 / 15.2 ms, a slow hour; commit bcc53de;
``benchmarks/results/probe-slip-majority.json``): **B1 and B2 missed; the rule is set off**
(``SLIP_MAJORITY_RESTARTS_NONE = False``, the per-channel verdict as before). A1, A2, B0 and B3
held: on the clean 1,200 s missions one majority test in five missions (ekf-paper, seed 7535,
0.89 m apart: RMS 1.25 against 1.55 m), restarted channels 14 against 16, the other estimators'
answers equal; every true slip found with the rule as without (24 on five RTK missions), RMS equal;
the clean 600 s missions equal. Faulty runs, pooled RMS with / without: **EKF 1.49 / 18.1 m** (every
roll burst 24-43 m without, 1.1-1.8 m with; mean position NEES 45 / 997), **batch 0.48 / 2.71 m**
(every pitch burst 5.6-6.0 m without, 0.41-0.65 m with), iSAM2 online 1.58 / 2.98 m, but
**ekf-paper 3.72 / 3.69 m (B1: +0.7 %)**, and three runs worse than the rule's 1.25 x + 0.1 m (B2):
iSAM2 heading seed 7533 1.95 / 1.45 m, batch pitch seed 7534 0.48 / 0.25 m (clean 0.44), iSAM2
pitch seed 7535 1.80 / 1.34 m. So the rule is a large gain for the full EKF and the batch's pitch
bursts, mixed for the paper's reduced filter and for iSAM2 (whose IMU watch repairs these bursts
anyway). A follow-up with its own protocol and fresh seeds asks for the full-order EKFs only
(``benchmarks/probe_slip_majority_ekf.py``). Since that follow-up's change the EKF reads its own
option (``EkfOptions.slip_majority_restarts_none``), so this runner's switch reaches the graph
only; its figures are reproduced at bcc53de.

``python -m benchmarks.probe_slip_majority`` writes ``benchmarks/results/probe-slip-majority.json``.
"""

from __future__ import annotations

import dataclasses
import importlib
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_imu_watch_gyro import (
    _fault,  # the same bursts: ten gyro / twenty accelerometer increments at epoch 300
)

BASE_COMMIT = "0597745"
SEEDS = tuple(range(7531, 7541))
A1_SEEDS, A2_SEEDS, B_SEEDS = SEEDS[:5], SEEDS[5:], SEEDS[:6]
ROOT = Path(__file__).resolve().parents[1]
FAULTS = (("gyro", 0), ("gyro", 1), ("gyro", 2), ("accel", 0))
JUDGED = ("ekf", "ekf-paper", "batch", "isam2")


def rtk_slip_mission(seed):
    """The slip probes' true-slip mission: the RTK scenario cut at 300 s, slips at 0.003 per second
    per satellite (as ``test_cycle_slips_are_detected...``), cpgps; ``(mission, truth, true)``,
    ``true`` the set of (epoch, channel) slipped."""
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    rtk = load_scenario(ROOT / "scenarios" / "u2_racetrack_rtk.toml").truncated(300.0)
    errors = dataclasses.replace(rtk.gps.errors, cycle_slip_rate_per_s=0.003)
    m, truth, _ = simulate(dataclasses.replace(rtk, gps=dataclasses.replace(rtk.gps, errors=errors)), "cpgps", seed)
    true = {(int(k), int(np.flatnonzero(m.gnss.sv_id[k] == sv)[0])) for k, sv, _ in truth.gnss_cycle_slips}
    return m, truth, true


def _figures(est, truth):
    """RMS 3-D position (m), final target 3-D error (m), mean position NEES, and the arrays."""
    from analysis.metrics import run_errors

    r = run_errors(est, truth)
    e = r.position_n_m
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(est.position_cov_n_m2), e)
    return {"rms_m": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
            "target_m": float(np.linalg.norm(r.target_n_m[-1, 0])), "nees": float(np.mean(nees))}


def _answers(mission, opt):
    """{estimator: Estimate}: EKF, ekf-paper, batch, iSAM2 online and the fixed-lag smoother."""
    from fgsar.estimators import estimate

    online = importlib.import_module("fgsar.estimators.graph.online")
    out = {name: estimate(mission, name)[0] for name in ("ekf", "ekf-paper", "batch")}
    pair = online.isam2_and_fixed_lag(mission, opt, smoothed=False)  # (online, None, fixed-lag)
    out["isam2"], out["fixed-lag"] = pair[0], pair[2]
    return out


def _largest_difference_m(a, b):
    return float(max(np.max(np.abs(a.position_e_m - b.position_e_m)),
                     np.max(np.abs(a.target_position_e_m - b.target_position_e_m))))


def _counting(noise):
    """Wrap ``noise.slipped_channels`` to count the tests that flagged a majority (3+ channels)."""
    inner = noise.slipped_channels
    count = [0, 0]  # tests that flagged a majority, channels restarted

    def wrapped(d_m, threshold_m, *args, **kw):
        hit, d = inner(d_m, threshold_m, *args, **kw)
        count[0] += int(np.count_nonzero(noise.slip_majority(np.abs(d) > threshold_m)))
        count[1] += int(np.count_nonzero(hit))
        return hit, d

    noise.slipped_channels = wrapped
    return count, inner


def _on_off(row, run_one, count, noise):
    """``run_one()`` with the switch on and off, into ``row`` (figures, majority tests, channels
    restarted); returns ``{True: answers, False: answers}``."""
    got = {}
    for on in (True, False):
        noise.SLIP_MAJORITY_RESTARTS_NONE = on
        count[:] = [0, 0]
        got[on] = run_one()
        key = "on" if on else "off"
        row[key] = {n: e[1] for n, e in got[on].items()}
        row["majority_tests_" + key], row["restarted_" + key] = count
    return {on: {n: e[0] for n, e in g.items()} for on, g in got.items()}


def _clean_rules(rows):
    """A1 / B0 on clean runs: restarted channels on <= off; per judged estimator, pooled RMS on
    <= 1.02 off + 0.01 m and mean NEES on <= 1.05 off. Returns (held, summary)."""
    out = {"restarted_on": sum(r["restarted_on"] for r in rows), "restarted_off": sum(r["restarted_off"] for r in rows)}
    ok = out["restarted_on"] <= out["restarted_off"]
    for n in JUDGED:
        rms = {k: float(np.sqrt(np.mean([r[k][n]["rms_m"] ** 2 for r in rows]))) for k in ("on", "off")}
        nees = {k: float(np.mean([r[k][n]["nees"] for r in rows])) for k in ("on", "off")}
        out[n] = {"rms_m": rms, "nees": nees}
        ok &= rms["on"] <= 1.02 * rms["off"] + 0.01 and nees["on"] <= 1.05 * nees["off"]
    return bool(ok), out


def run(quick=False):
    from fgsar.estimators import ekf, graph
    from fgsar.estimators.ekf.filter import _Filter
    from fgsar.estimators.graph import GraphOptions
    from fgsar.models import noise
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    opt = GraphOptions()
    t_start = time.perf_counter()
    cases = []
    count, inner = _counting(noise)
    saved = noise.SLIP_MAJORITY_RESTARTS_NONE
    try:
        # A1: clean 1,200 s missions
        scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").truncated(1200.0)
        clean_runs = {"A1": [], "B0": []}  # (figures on, figures off, restarted on, restarted off)
        for seed in A1_SEEDS[:1] if quick else A1_SEEDS:
            m, truth, _ = simulate(scen, "cpgps", seed)
            row = {"case": f"A1 clean cpgps seed {seed}"}
            got = _on_off(row, lambda m=m, truth=truth: {n: (e, _figures(e, truth)) for n, e in _answers(m, opt).items()},
                          count, noise)
            row["largest_difference_m"] = {n: _largest_difference_m(got[True][n], got[False][n]) for n in got[True]}
            clean_runs["A1"].append(row)
            cases.append(row)
        # A2: true cycle slips on the RTK scenario
        a2_ok = True
        for seed in A2_SEEDS[:1] if quick else A2_SEEDS:
            m, truth, true = rtk_slip_mission(seed)
            row = {"case": f"A2 cycle slips seed {seed}", "true_slips": sorted(true)}
            for on in (True, False):
                noise.SLIP_MAJORITY_RESTARTS_NONE = on
                filt = _Filter([m], ekf.EkfOptions())
                e_ekf = filt.run()[0]
                init = ekf.run(m)
                builder = graph.build(m, init).builder
                e_batch = graph.batch(m, opt, init=init)
                row["on" if on else "off"] = {
                    "ekf_found": sorted({(int(k), int(j)) for k, j, _ in filt.slips} & true),
                    "batch_found": sorted({(int(k), int(j)) for k, j, _ in builder.slips} & true),
                    "ekf": _figures(e_ekf, truth), "batch": _figures(e_batch, truth)}
            on, off = row["on"], row["off"]
            a2_ok &= set(map(tuple, on["ekf_found"])) >= set(map(tuple, off["ekf_found"]))
            a2_ok &= set(map(tuple, on["batch_found"])) >= set(map(tuple, off["batch_found"]))
            a2_ok &= all(on[n]["rms_m"] <= 1.05 * off[n]["rms_m"] + 0.02 for n in ("ekf", "batch"))
            cases.append(row)
        # B: IMU bursts under the floors
        scen = load_scenario(ROOT / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
        b2_ok = True
        sq = {n: {True: [], False: []} for n in JUDGED}
        nees_ekf = {True: [], False: []}
        for seed in B_SEEDS[:1] if quick else B_SEEDS:
            clean, truth, _ = simulate(scen, "cpgps", seed)
            for fault in (None,) + FAULTS:
                m = clean if fault is None else _fault(clean, *fault)
                label = "clean" if fault is None else f"{fault[0]} axis {fault[1]}"
                row = {"case": f"B {label} cpgps seed {seed}"}
                got = _on_off(row, lambda m=m, truth=truth: {n: (e, _figures(e, truth)) for n, e in _answers(m, opt).items()},
                              count, noise)
                if fault is None:
                    row["largest_difference_m"] = {n: _largest_difference_m(got[True][n], got[False][n]) for n in got[True]}
                    clean_runs["B0"].append(row)
                else:
                    for n in JUDGED:
                        w, wo = row["on"][n]["rms_m"], row["off"][n]["rms_m"]
                        sq[n][True].append(w**2)
                        sq[n][False].append(wo**2)
                        b2_ok &= w <= 1.25 * wo + 0.1
                    for on in (True, False):
                        nees_ekf[on].append(row["on" if on else "off"]["ekf"]["nees"])
                cases.append(row)
                print(row["case"], {k: {n: round(v["rms_m"], 2) for n, v in row[k].items()} for k in ("on", "off")},
                      flush=True)
        pooled = {n: {"on": float(np.sqrt(np.mean(sq[n][True]))), "off": float(np.sqrt(np.mean(sq[n][False])))}
                  for n in JUDGED}
        b1_ok = all(p["on"] <= p["off"] for p in pooled.values())
        b3 = {"on": float(np.mean(nees_ekf[True])), "off": float(np.mean(nees_ekf[False]))}
        b3_ok = b3["on"] <= b3["off"]
        a1_ok, clean_summary = _clean_rules(clean_runs["A1"])
        b0_ok, summary_b0 = _clean_rules(clean_runs["B0"])
        clean_summary = {"A1": clean_summary, "B0": summary_b0}
    finally:
        noise.slipped_channels = inner
        noise.SLIP_MAJORITY_RESTARTS_NONE = saved
    verdict = {"A1": a1_ok, "A2": a2_ok, "B0": b0_ok, "B1": b1_ok, "B2": b2_ok, "B3": b3_ok}
    cases.append({"case": "clean missions: restarted channels, pooled RMS (m) and mean NEES", "clean": clean_summary})
    cases.append({"case": "pooled RMS 3-D position over the faulty runs (m)", "pooled": pooled})
    cases.append({"case": "EKF mean position NEES over the faulty runs", "nees": b3})
    cases.append({"case": "decision", "rules": verdict, "keep": all(verdict.values()),
                  "minutes": (time.perf_counter() - t_start) / 60.0})
    return cases


if __name__ == "__main__":
    write("probe-slip-majority", run(), notes=__doc__.split("\n\n")[0])
