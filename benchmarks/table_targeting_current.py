"""The targeting table on the current defaults (issue 18): every EKF on 100 runs per receiver, the
batch smoother on the first 50, and the smoother against each EKF on the same runs.

A measurement, not a decision: it reruns ``probe_imu_maneuver_model``'s runs and figures (seeds
90001-90100, the default U-2 scenario at 700 s; RMS 3-D target after set 1 and set 2, target NEES
after set 2 with its band, aircraft RMS and position NEES) on the code as it stands (since
2026-12-20 with ``ekf-paper``'s conservative retune, ``tune_paper_conservative``: scales sgps 200,
dgps 20, cpgps 2), and adds the paired 95 % interval of the RMS ratio of the final
target, batch over each EKF, on the runs both have (the first 50).

``python -m benchmarks.table_targeting_current`` writes ``benchmarks/results/targeting-current.json``.
"""

from __future__ import annotations

from benchmarks.harness import write
from benchmarks.probe_imu_maneuver_model import runs_by_receiver, summary_case

#: The EKFs, by their names today. Until 2026-12-17 this table labelled the EKF without IMU-bias
#: states "ekf" and the full-order one "ekf-full" (the stored ``targeting-current.json`` of that
#: day); the full-order EKF is ``ekf`` since, the other ``ekf-white-bias``.
EKFS = ("ekf", "ekf-white-bias", "ekf-paper")


def run(quick=False):
    from analysis.metrics import paired_rms_ratio

    by_receiver, seconds = runs_by_receiver({name: name for name in EKFS})
    cases = []
    for rx, rows in by_receiver.items():
        for est in (*EKFS, "batch"):
            case = summary_case(rx, est, [rows[s][est] for s in sorted(rows) if est in rows[s]])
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
