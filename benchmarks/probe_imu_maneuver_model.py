"""Probe (issues 18 and 20): the estimators' IMU model corrected, measured on the evaluation seeds.

Post hoc, pre-registered before its evaluation run. Found on the tuning seeds 1-200 (dgps,
full-order EKF, default U-2 scenario at 700 s; ``docs/design-notes.md``, 2026-12-17): the
velocity was conservative in every estimator (e^2 / sigma^2 per axis 0.65-0.86), the aircraft
with a perfect IMU (truth and model) was not (0.93-0.99), and two terms of the shared IMU model
were larger than the truth they stand for:

- ``noise.maneuver_imu_psd`` measured the specific force "beyond level flight" against
  ``-g down_b`` with the roll in it, so in the coordinated turn of SAR set 1 (26 deg bank, where
  the y accelerometer reads nothing) it put the y scale factor times ``g sin(bank)`` into the
  velocity noise: 16 times the true change of the z axis in variance;
- the EKF drove its accel-bias states and its vertical-accel state at the level-flight sigma,
  scale factor times g included (a random constant, which does not drift): 17 times the z bias's
  drift in variance (the graph's bias chain already used the bias's own sigma).

On the tuning seeds (200 runs, dgps, full-order EKF) the two corrections moved the target NEES
after set 2 from 2.38 to 2.47 and its RMS 3-D from 14.0 to 11.9 ft, the velocity ratios to
0.84-0.89; the batch smoother on seeds 1-30: target NEES 2.90 both, RMS 14.6 -> 10.3 ft.

Protocol of the evaluation (written before it ran):

- mission: ``scenarios/u2_racetrack.toml`` as shipped, cut at 700 s; all three receivers;
- seeds: 90001-90100, the graph targeting study's (``bench_targeting_graph``), whose figures on
  the same seeds before the correction are in ``targeting-graph.json`` (ekf, ekf-paper, batch) and
  ``probe-ekf-bias-states-100-{dgps,cpgps}.json`` (the full-order EKF as ``ekf-imu-bias``);
- estimators: ``ekf``, ``ekf-full``, ``ekf-paper`` on the 100 runs of each receiver; ``batch``
  on the first ``BATCH_RUNS`` of them (a CHOICE of run time on 2 cores, set before the run);
- figures, as the graph study defines them: RMS 3-D target after set 1 and after set 2 (the first
  estimate at or after each collection's last sample; the smoother's after set 2 only), mean
  target NEES after set 2 with its 95 % band, aircraft RMS 3-D position over the window and its
  NEES; beside them the figures before the correction, and the ratio after / before of the RMS;
- decision rule: the corrections stay (they are model corrections, the truth's physics) unless on
  these runs a target NEES after set 2 that was inside its band leaves it, or an RMS 3-D target
  after set 2 grows by more than 5 %; either is reported as a miss, and so is every NEES that
  stays outside its band.

Run 2026-12-17 (29 min on 2 cores; ``benchmarks/results/probe-imu-maneuver-model.json``), target
after set 2, RMS 3-D ft and NEES, after (before): dgps ``ekf-full`` 10.8 (12.4), NEES 2.61 (2.45,
now inside 2.54-3.50); dgps batch, 50 runs, 10.4 (11.8 over 100), NEES 2.76 (2.45 over 100; band
for 50 runs 2.36-3.72); sgps batch 21.1 (24.1), cpgps batch 6.32 (6.71); the default ``ekf`` and
``ekf-paper`` move by 0.2-3 % (their IMU-bias stand-in dominates). Still outside their bands:
dgps ``ekf`` 2.46 (2.48), sgps ``ekf-paper`` 4.13 (4.09), cpgps ``ekf-paper`` 2.36 (2.21). No
figure left its band or grew: the corrections stay. The batch's "before" is over the 100 runs of
``targeting-graph.json``, its "after" over the first 50 (not paired; the before run files were
not kept).

``python -m benchmarks.probe_imu_maneuver_model`` writes ``benchmarks/results/probe-imu-maneuver-model.json``;
``python -m benchmarks.probe_imu_maneuver_model isam2 [RECEIVER [RUNS]]`` the iSAM2 figures, outside the
protocol (``probe-imu-maneuver-model-isam2-RECEIVER.json``).
"""

from __future__ import annotations

import json
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "u2_racetrack.toml"
RESULTS = ROOT / "benchmarks" / "results"
DURATION_S = 700.0
SEED0, RUNS, BATCH_RUNS = 90001, 100, 50
BLOCK = 5  # missions per EKF pass (the EKF runs missions together)
#: The stored cases' labels and the estimators they name today: when this ran "ekf" was the EKF
#: without IMU-bias states and "ekf-full" the one with them (the default ``ekf`` since 2026-12-17).
EKFS = {"ekf": "ekf-white-bias", "ekf-full": "ekf", "ekf-paper": "ekf-paper"}


def _figures(est, truth, set_end_s):
    from analysis.metrics import run_errors

    return figures_of(run_errors(est, truth), set_end_s)


def figures_of(r, set_end_s):
    """Squared 3-D target error and target NEES at the first estimate at or after each time in
    ``set_end_s``, the aircraft's mean squared 3-D position error and NEES, from ``RunErrors``."""
    out = {}
    for i, t_end in enumerate(set_end_s):
        k = int(np.searchsorted(r.time_s, t_end - 1e-6))
        te, tP = r.target_n_m[k, 0], r.target_cov_n_m2[k, 0]
        out[f"set{i + 1}_sq_m2"] = float(te @ te)
        out[f"set{i + 1}_nees"] = float(te @ np.linalg.solve(tP, te))
    pe = r.position_n_m
    out["aircraft_sq_m2"] = float(np.mean(np.sum(pe**2, -1)))
    out["position_nees"] = float(np.einsum("ni,nij,nj->n", pe, np.linalg.inv(r.position_cov_n_m2), pe).mean())
    return out


def collection_ends_s(mission):
    """The time (s) of each SAR collection's last sample in ``mission``."""
    cid = mission.sar.collection_id
    return [float(mission.sar.time_s[cid == c].max()) for c in np.unique(cid)]


def _block(args):
    receiver, seeds, ekfs = args
    from fgsar.estimators import default_options, ekf, estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    sc = load_scenario(SCENARIO).truncated(DURATION_S)
    sims = [simulate(sc, receiver, s)[:2] for s in seeds]
    set_end_s = collection_ends_s(sims[0][0])
    rows = {s: {} for s in seeds}
    for name, today in ekfs.items():
        for s, (_m, tr), e in zip(seeds, sims, ekf.run([m for m, _ in sims], default_options(today, receiver))):
            rows[s][name] = _figures(e, tr, set_end_s)
    for s, (m, tr) in zip(seeds, sims):
        if s < SEED0 + BATCH_RUNS:
            rows[s]["batch"] = _figures(estimate(m, "batch")[0], tr, set_end_s)
    return receiver, rows


def _before():
    """The figures before the correction on the same seeds (the stored results files)."""
    g = {c["case"]: c for c in json.loads((RESULTS / "targeting-graph.json").read_text())["cases"] if "/" in c["case"]}
    out = {}
    for case, c in g.items():
        rx, est = case.split("/")
        out[(rx, est)] = {"set1_rms_3d_ft": c["rms_initial_ft"], "set2_rms_3d_ft": c["rms_final_ft"],
                          "set2_nees": c["target_nees"], "runs": c["runs"]}
    for rx in ("dgps", "cpgps"):
        p = RESULTS / f"probe-ekf-bias-states-100-{rx}.json"
        (c,) = json.loads(p.read_text())["cases"]
        out[(rx, "ekf-full")] = {"set2_rms_3d_ft": c["target_set2_rms_3d_ft"]["ekf-imu-bias"],
                                 "set2_nees": c["target_set2_nees"]["ekf-imu-bias"], "runs": c["runs"]}
    return out


def summary_case(rx, est, per):
    """The results case of estimator ``est`` on receiver ``rx`` from its runs' :func:`figures_of`:
    RMS 3-D target after set 1 (not for the smoother) and set 2, target NEES after set 2 with its
    band, aircraft RMS and position NEES."""
    from analysis.metrics import nees_band
    from fgsar.units import FT_M

    n = len(per)
    fig = {k: float(np.sqrt(np.mean([p[k] for p in per])) / FT_M) for k in ("set1_sq_m2", "set2_sq_m2", "aircraft_sq_m2")}
    return {"case": f"{rx}/{est}", "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"), "runs": n,
            "set1_rms_3d_ft": None if est == "batch" else round(fig["set1_sq_m2"], 3),
            "set2_rms_3d_ft": round(fig["set2_sq_m2"], 3),
            "set2_nees": round(float(np.mean([p["set2_nees"] for p in per])), 3),
            "nees_band": [round(float(b), 3) for b in nees_band(n, 3)],
            "aircraft_rms_3d_ft": round(fig["aircraft_sq_m2"], 3),
            "position_nees": round(float(np.mean([p["position_nees"] for p in per])), 3)}


def runs_by_receiver(ekfs=EKFS):
    """Every run's figures, ``{receiver: {seed: {label: figures}}}``, and the wall time (s);
    ``ekfs``: {label: estimator} of the EKFs to run (the batch's label is "batch")."""
    t0 = time.perf_counter()
    tasks = [(rx, tuple(range(s, min(s + BLOCK, SEED0 + RUNS))), dict(ekfs)) for rx in ("sgps", "dgps", "cpgps")
             for s in range(SEED0, SEED0 + RUNS, BLOCK)]
    with get_context("spawn").Pool(2) as pool:
        done = pool.map(_block, tasks)
    out = {rx: {} for rx in ("sgps", "dgps", "cpgps")}
    for rx, part in done:
        out[rx].update(part)
    return out, time.perf_counter() - t0


def run():
    from analysis.metrics import nees_band

    by_receiver, seconds = runs_by_receiver()
    before = _before()
    cases, misses, keep = [], [], True
    for rx, rows in by_receiver.items():
        for est in (*EKFS, "batch"):
            case = summary_case(rx, est, [rows[s][est] for s in sorted(rows) if est in rows[s]])
            band = tuple(float(b) for b in nees_band(case["runs"], 3))
            b = before.get((rx, est))
            if b is not None:
                case["before"] = b
                case["set2_rms_after_over_before"] = round(case["set2_rms_3d_ft"] / b["set2_rms_3d_ft"], 3)
                # The bands of the before figures, for their run counts (the batch's 100 runs before).
                b_band = tuple(float(x) for x in nees_band(b["runs"], 3))
                was_in = b_band[0] <= b["set2_nees"] <= b_band[1]
                if was_in and not band[0] <= case["set2_nees"] <= band[1]:
                    keep = False
                    misses.append(f"{rx}/{est}: target NEES after set 2 left its band ({case['set2_nees']})")
                if case["set2_rms_after_over_before"] > 1.05:
                    keep = False
                    misses.append(f"{rx}/{est}: RMS target after set 2 grew by more than 5 %")
            if not band[0] <= case["set2_nees"] <= band[1]:
                misses.append(f"{rx}/{est}: target NEES after set 2 {case['set2_nees']} outside {case['nees_band']}")
            cases.append(case)
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "misses": misses, "keep": keep})
    return write("probe-imu-maneuver-model", cases, __doc__.split("Protocol of the evaluation")[1].strip())


def _isam2_one(args):
    receiver, seed = args
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    m, tr = simulate(load_scenario(SCENARIO).truncated(DURATION_S), receiver, seed)[:2]
    ends = collection_ends_s(m)
    online, smoothed = estimate(m, "isam2")
    return _figures(online, tr, ends), _figures(smoothed, tr, ends)


def run_isam2(receiver="dgps", runs=30):
    """Not in the protocol (run after it, labelled so): iSAM2, online and smoothed, on the first
    ``runs`` evaluation seeds of one receiver, with the protocol's figures."""
    from analysis.metrics import nees_band
    from fgsar.units import FT_M

    t0 = time.perf_counter()
    with get_context("spawn").Pool(2) as pool:
        rows = pool.map(_isam2_one, [(receiver, s) for s in range(SEED0, SEED0 + runs)])
    seconds = time.perf_counter() - t0
    cases = []
    for i, name in enumerate(("isam2", "isam2-smoothed")):
        per = [r[i] for r in rows]
        rms = {k: round(float(np.sqrt(np.mean([p[k] for p in per])) / FT_M), 3) for k in ("set1_sq_m2", "set2_sq_m2", "aircraft_sq_m2")}
        cases.append({"case": f"{receiver}/{name}", "median_s": seconds, "min_s": seconds, "max_s": seconds, "runs": runs,
                      "set1_rms_3d_ft": rms["set1_sq_m2"], "set2_rms_3d_ft": rms["set2_sq_m2"],
                      "set2_nees": round(float(np.mean([p["set2_nees"] for p in per])), 3),
                      "nees_band": [round(float(b), 3) for b in nees_band(runs, 3)],
                      "aircraft_rms_3d_ft": rms["aircraft_sq_m2"],
                      "position_nees": round(float(np.mean([p["position_nees"] for p in per])), 3)})
    return write(f"probe-imu-maneuver-model-isam2-{receiver}", cases,
                 f"Not in the protocol (run after it): iSAM2 on seeds {SEED0}-{SEED0 + runs - 1}, {receiver}, the probe's figures.")


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] == ["isam2"]:
        print(run_isam2(*sys.argv[2:3], *[int(x) for x in sys.argv[3:4]]).read_text())
    else:
        print(run().read_text())
