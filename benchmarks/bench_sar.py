"""What a SAR collection costs the graph (issue 18): the whole-mission smoother and iSAM2 on the
U-2 mission cut at 700 s (sgps, seed 1) with its two 10 Hz collections (1,202 samples) against the
same mission with no SAR sample, and the fighter scenario (2,304 samples on two targets).
Three repetitions each, medians; ratios in the same run."""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def _no_sar(mission):
    m = copy.deepcopy(mission)
    s = m.sar
    keep = np.zeros(s.time_s.size, dtype=bool)
    m.sar = type(s)(s.time_s[keep], s.target_id[keep], s.range_m[keep], s.range_rate_mps[keep],
                    None if s.collection_id is None else s.collection_id[keep])
    return m


def _time(f, reps):
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return out


def run(quick=False):
    from fgsar.estimators import ESTIMATORS, ekf, estimate, graph
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    reps = 1 if quick else 3
    cases = []
    u2 = load_scenario(SCENARIOS / "u2_racetrack.toml").truncated(700.0)
    m, _, _ = simulate(u2, "sgps", 1)
    bare = _no_sar(m)
    for label, mission in (("u2-700s-collections", m), ("u2-700s-no-sar", bare)):
        e = ekf.run(mission)
        tb = _time(lambda mission=mission, e=e: graph.batch(mission, init=e), reps)
        ti = _time(lambda mission=mission: graph.isam2(mission), 1 if quick else 2)
        cases.append({"case": label, "sar_samples": int(mission.sar.time_s.size), "median_s": float(np.median(tb)),
                      "min_s": min(tb), "max_s": max(tb), "batch_s": tb, "isam2_total_s": ti})
    cases[0]["batch_over_no_sar"] = cases[0]["median_s"] / cases[1]["median_s"]
    cases[0]["isam2_over_no_sar"] = float(np.median(cases[0]["isam2_total_s"]) / np.median(cases[1]["isam2_total_s"]))
    fighter = load_scenario(SCENARIOS / "fighter_targeting.toml")
    mf, _, _ = simulate(fighter, "dgps", 1)
    for name in ESTIMATORS:
        t = _time(lambda name=name: estimate(mf, name), 1)
        cases.append({"case": f"fighter-600s-{name}", "sar_samples": int(mf.sar.time_s.size), "median_s": t[0],
                      "min_s": t[0], "max_s": t[0]})
    return write("sar" + ("-quick" if quick else ""), cases, notes=__doc__)
