"""The targeting table on the current defaults (issue 18): every EKF on 100 runs per receiver, the
batch smoother on the first 50, and the smoother against each EKF on the same runs.

A measurement, not a decision: it reruns ``probe_imu_maneuver_model``'s runs and figures (seeds
90001-90100, the default U-2 scenario at 700 s; RMS 3-D target after set 1 and set 2, target NEES
after set 2 with its band, aircraft RMS and position NEES) on the code as it stands, after the
2026-12-17 retune of ``ekf-paper`` (``tune_ekf_target_nees``) and the graph's block preintegration
(``probe_coarse_preintegration``), and adds the paired 95 % interval of the RMS ratio of the final
target, batch over each EKF, on the runs both have (the first 50).

``python -m benchmarks.table_targeting_current`` writes ``benchmarks/results/targeting-current.json``.
"""

from __future__ import annotations

import time
from multiprocessing import get_context

import numpy as np

from benchmarks.harness import write
from benchmarks.probe_imu_maneuver_model import BLOCK, EKFS, RUNS, SEED0, _block


def run(quick=False):
    from analysis.metrics import nees_band, paired_rms_ratio
    from fgsar.units import FT_M

    t0 = time.perf_counter()
    tasks = [(rx, tuple(range(s, min(s + BLOCK, SEED0 + RUNS)))) for rx in ("sgps", "dgps", "cpgps")
             for s in range(SEED0, SEED0 + RUNS, BLOCK)]
    with get_context("spawn").Pool(2) as pool:
        done = pool.map(_block, tasks)
    seconds = time.perf_counter() - t0
    cases = []
    for rx in ("sgps", "dgps", "cpgps"):
        rows = {}
        for r, part in done:
            if r == rx:
                rows.update(part)
        for est in EKFS + ("batch",):
            per = [rows[s][est] for s in sorted(rows) if est in rows[s]]
            n = len(per)
            rms = {k: float(np.sqrt(np.mean([p[k] for p in per])) / FT_M) for k in ("set1_sq_m2", "set2_sq_m2", "aircraft_sq_m2")}
            case = {"case": f"{rx}/{est}", "median_s": float("nan"), "min_s": float("nan"), "max_s": float("nan"), "runs": n,
                    "set1_rms_3d_ft": None if est == "batch" else round(rms["set1_sq_m2"], 3),
                    "set2_rms_3d_ft": round(rms["set2_sq_m2"], 3),
                    "set2_nees": round(float(np.mean([p["set2_nees"] for p in per])), 3),
                    "nees_band": [round(float(b), 3) for b in nees_band(n, 3)],
                    "aircraft_rms_3d_ft": round(rms["aircraft_sq_m2"], 3),
                    "position_nees": round(float(np.mean([p["position_nees"] for p in per])), 3)}
            if est == "batch":
                shared = [s for s in sorted(rows) if "batch" in rows[s]]
                for other in EKFS:
                    for fig in ("set2_sq_m2", "aircraft_sq_m2"):
                        ratio = paired_rms_ratio([rows[s]["batch"][fig] for s in shared], [rows[s][other][fig] for s in shared])
                        case[f"{fig.split('_')[0]}_rms_ratio_over_{other}"] = [round(float(x), 4) for x in ratio]
            cases.append(case)
    cases.append({"case": "all", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("targeting-current", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(run().read_text())
