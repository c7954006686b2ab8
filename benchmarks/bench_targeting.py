"""Targeting design study (issue 18): which SAR collection geometry lets the target follow the
navigation. A pre-registered comparison: this protocol was committed before its runs.

- mission: ``scenarios/u2_racetrack.toml`` cut at 700 s (both SAR sets end by 630 s); its SAR
  collections replaced by each geometry below; all three receivers;
- evaluation seeds 90001-90100 (100 runs per receiver) for the default geometry; 90001-90030
  (30 runs) for the alternatives (a CHOICE of run time, 2 cores: the alternatives only have to
  show why they are not the default). Disjoint from the exploration seeds 8001-8010 on which the
  candidates were tried and from the ekf-paper tuning seeds 7001-7006;
- estimators: ``ekf`` (full order) and ``ekf-paper`` (the paper's 18 / 18 / 20 states) on every
  geometry run; the batch smoother on the default geometry, ``GRAPH_RUNS`` runs per receiver;
- geometries (set 1 / set 2; "10 Hz" 601 samples over 60 s, "2 Hz" 121 samples over 60 s):
  ``single``  one pair at 150 s / 600 s (the first round's model);
  ``straight`` 2 Hz abeam on leg 1 (120-180 s) / abeam on leg 3 (570-630 s);
  ``turn``     2 Hz in the first turn (375-435 s) / leg 3 (570-630 s);
  ``turn10``   10 Hz, as ``turn`` (the candidate default, chosen on the exploration seeds);
  ``turn10-h`` ``turn10`` with the terrain-height constraint (36 ft, DTED level 2 class);
- figures per geometry, receiver and estimator: RMS target error per NED axis and 3-D after set 1
  and after set 2 (at the first epoch after each collection's end), improvement % (1 - set2 /
  set1), mean target NEES (3 DOF) after each set with its 95 % chi-square band for the run count,
  aircraft RMS 3-D position over the window;
- decision rule: the default is ``turn10`` if, with the EKF on its 100 runs per receiver, RMS 3-D
  target after set 2 has cpgps <= 0.5 x sgps and dgps < sgps, cpgps after set 1 <= 40 ft, and the
  target NEES after each set lies in its band; the improvement ordering sgps < dgps < cpgps is
  reported (the paper's finding), not required. The height constraint becomes the default only if
  ``turn10-h`` lowers the cpgps RMS after set 2 by more than 5 % against ``turn10`` on the same
  seeds. A miss is reported as a miss.

``--quick``: 3 runs per receiver, a smoke run; its figures mean nothing.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
DURATION_S = 700.0
SEED0 = 90001
RUNS_DEFAULT = 100
RUNS_ALTERNATIVE = 30
GRAPH_RUNS = 10
FT_M = 0.3048
DEFAULT = "turn10"


def geometries():
    from fgsar.scenario import Look

    return {
        "single": ((Look(1, 150.0, 1, 1.0), Look(1, 600.0, 1, 1.0)), False),
        "straight": ((Look(1, 120.0, 121, 0.5), Look(1, 570.0, 121, 0.5)), False),
        "turn": ((Look(1, 375.0, 121, 0.5), Look(1, 570.0, 121, 0.5)), False),
        "turn10": ((Look(1, 375.0, 601, 0.1), Look(1, 570.0, 601, 0.1)), False),
        "turn10-h": ((Look(1, 375.0, 601, 0.1), Look(1, 570.0, 601, 0.1)), True),
    }


def _scenario(looks):
    from fgsar.scenario import load_scenario

    base = load_scenario(SCENARIO)
    return dataclasses.replace(base, sar=dataclasses.replace(base.sar, looks=looks)).truncated(DURATION_S)


def _figures(ests, truths, ends):
    from fgsar.models import earth

    out = {}
    t_true = truths[0].target_position_e_m[0]
    lla = earth.ecef_to_geodetic(t_true)
    c_en = earth.ned_to_ecef_matrix(lla[0], lla[1])
    for s, t_end in enumerate(ends, 1):
        err, nees = [], []
        for e, tr in zip(ests, truths):
            k = min(int(np.searchsorted(e.time_s, t_end + 0.5)), e.time_s.size - 1)
            d = e.target_position_e_m[k, 0] - tr.target_position_e_m[0]
            err.append(c_en.T @ d)
            nees.append(float(d @ np.linalg.solve(e.target_cov_e_m2[k, 0], d)))
        err = np.array(err)
        n = len(ests)
        out[f"set{s}"] = {
            "rms_ned_ft": (np.sqrt(np.mean(err**2, axis=0)) / FT_M).round(3).tolist(),
            "rms_3d_ft": round(float(np.sqrt(np.mean(np.sum(err**2, axis=1))) / FT_M), 3),
            "nees": round(float(np.mean(nees)), 3),
            "nees_band": [round(chi2.ppf(0.025, 3 * n) / n, 3), round(chi2.ppf(0.975, 3 * n) / n, 3)],
        }
    out["improvement_pct"] = round(100.0 * (1.0 - out["set2"]["rms_3d_ft"] / out["set1"]["rms_3d_ft"]), 2)
    pe = []
    for e, tr in zip(ests, truths):
        idx = np.clip(np.searchsorted(tr.nav_time_s, e.time_s - 1e-9), 0, tr.nav_time_s.size - 1)
        pe.append(np.mean(np.sum((e.position_e_m - tr.nav_position_e_m[idx]) ** 2, axis=1)))
    out["aircraft_rms_3d_ft"] = round(float(np.sqrt(np.mean(pe)) / FT_M), 3)
    out["runs"] = len(ests)
    return out


def run_geometry(name, runs, graph_runs=0):
    from fgsar.estimators import ekf, graph
    from fgsar.simulation.simulate import simulate

    looks, hc = geometries()[name]
    sc = _scenario(looks)
    ends = [lk.time_s + lk.dwell_s for lk in looks]
    res = {}
    for rcv in ("sgps", "dgps", "cpgps"):
        ms, trs = zip(*[simulate(sc, rcv, s)[:2] for s in range(SEED0, SEED0 + runs)])
        res[rcv] = {}
        # "ekf" in this study's results is the EKF without IMU-bias states (the default until
        # 2026-12-17, when the study ran; ``white_bias_options``).
        for est_name, opts in (("ekf", ekf.white_bias_options(height_constraint=hc)),
                               ("ekf-paper", ekf.paper_options(rcv, height_constraint=hc))):
            t0 = time.perf_counter()
            es = ekf.run(list(ms), opts)
            res[rcv][est_name] = _figures(es, trs, ends) | {"seconds": round(time.perf_counter() - t0, 2)}
        if graph_runs:
            t0 = time.perf_counter()
            e_init = ekf.run(list(ms[:graph_runs]), ekf.white_bias_options(height_constraint=hc))
            bs = [graph.batch(m, graph.GraphOptions(height_constraint=hc), init=e) for m, e in zip(ms, e_init)]
            res[rcv]["batch"] = _figures(bs, trs[:graph_runs], ends) | {"seconds": round(time.perf_counter() - t0, 2)}
        print(name, rcv, {k: (v["set1"]["rms_3d_ft"], v["set2"]["rms_3d_ft"], v["set1"]["nees"], v["set2"]["nees"])
                          for k, v in res[rcv].items()}, flush=True)
    return res


def decide(study):
    d = study["geometries"][DEFAULT]
    e = {r: d[r]["ekf"] for r in ("sgps", "dgps", "cpgps")}
    checks = {
        "cpgps_set2_le_half_sgps": e["cpgps"]["set2"]["rms_3d_ft"] <= 0.5 * e["sgps"]["set2"]["rms_3d_ft"],
        "dgps_set2_lt_sgps": e["dgps"]["set2"]["rms_3d_ft"] < e["sgps"]["set2"]["rms_3d_ft"],
        "cpgps_set1_le_40ft": e["cpgps"]["set1"]["rms_3d_ft"] <= 40.0,
        "ekf_nees_in_band": all(lo <= e[r][s]["nees"] <= hi for r in e for s in ("set1", "set2")
                                for lo, hi in [e[r][s]["nees_band"]]),
    }
    imp = [e[r]["improvement_pct"] for r in ("sgps", "dgps", "cpgps")]
    out = {"checks": checks, "default_kept": all(checks.values()), "improvement_ordered_like_paper": imp[0] < imp[1] < imp[2]}
    if "turn10-h" in study["geometries"]:
        # On the same seeds: turn10-h ran on 90001-90030, so turn10 on those 30 ("turn10-first30",
        # computed for this comparison after the first merge had compared 30 runs with 100).
        same = study["geometries"].get("turn10-first30", study["geometries"][DEFAULT])
        h = study["geometries"]["turn10-h"]["cpgps"]["ekf"]["set2"]["rms_3d_ft"]
        ref = same["cpgps"]["ekf"]["set2"]["rms_3d_ft"]
        out["height_constraint_default"] = h < 0.95 * ref
        out["height_constraint_cpgps_set2_ft"] = [h, ref]
    return out


def run(quick=False, only=None):
    """Run the study (``only``: a list of geometry names, written to its own results file)."""
    names = only or list(geometries())
    study = {"protocol": __doc__, "geometries": {}, "paper": {
        "cpgps_target_set1_ft": [5.37, 12.58, 12.92], "cpgps_target_set2_ft": [2.05, 9.85, 5.13],
        "cpgps_rms_ft": [18.81, 11.29], "improvement_pct": {"sgps": 13.21, "dgps": 20.78, "cpgps": 39.96}}}
    for name in names:
        n = 3 if quick else (RUNS_DEFAULT if name == DEFAULT else RUNS_ALTERNATIVE)
        g = (2 if quick else GRAPH_RUNS) if name == DEFAULT else 0
        study["geometries"][name] = run_geometry(name, n, g)
    cases = []
    for name, g in study["geometries"].items():
        for rcv, by_est in g.items():
            for est, fig in by_est.items():
                cases.append({"case": f"{name}/{rcv}/{est}", "median_s": fig["seconds"], "min_s": fig["seconds"],
                              "max_s": fig["seconds"], **fig})
    if DEFAULT in study["geometries"]:
        cases.append({"case": "decision", "median_s": 0.0, "min_s": 0.0, "max_s": 0.0, **decide(study)})
    cases.append({"case": "paper", "median_s": 0.0, "min_s": 0.0, "max_s": 0.0, **study["paper"]})
    return write("targeting" + ("-quick" if quick else "") + ("" if only is None else "-" + "-".join(names)), cases,
                 notes=__doc__)


def merge(names=("targeting-turn10", "targeting-single-straight-turn-turn10-h", "targeting-turn10-first30",
                 "targeting-turn10-h-100")):
    """Combine result files of :func:`run` with ``only`` (the geometries run in two processes, one
    per core) into ``targeting.json`` with the decision."""
    import json

    from benchmarks.harness import RESULTS

    study = {"geometries": {}}
    paper = None
    for name in names:
        doc = json.loads((RESULTS / f"{name}.json").read_text())
        for case in doc["cases"]:
            if case["case"] in ("decision",):
                continue
            if case["case"] == "paper":
                paper = case
                continue
            geo, rcv, est = case["case"].split("/")
            if name.endswith("-first30"):
                geo = "turn10-first30"
            if name.endswith("-h-100"):
                geo = "turn10-h-100"
            study["geometries"].setdefault(geo, {}).setdefault(rcv, {})[est] = case
    cases = [dict(c, case=f"{geo}/{rcv}/{est}") for geo, g in study["geometries"].items() for rcv, r in g.items()
             for est, c in r.items()]
    cases.append({"case": "decision", "median_s": 0.0, "min_s": 0.0, "max_s": 0.0, **decide(study)})
    if "turn10-h-100" in study["geometries"]:  # the default after the decision, at 100 runs
        d = dict(study)
        d["geometries"] = dict(study["geometries"], **{DEFAULT: study["geometries"]["turn10-h-100"]})
        d["geometries"].pop("turn10-h", None)
        cases.append({"case": "acceptance-on-the-new-default", "median_s": 0.0, "min_s": 0.0, "max_s": 0.0,
                      **decide(d)})
    if paper is not None:
        cases.append(paper)
    return write("targeting", cases, notes=__doc__)
