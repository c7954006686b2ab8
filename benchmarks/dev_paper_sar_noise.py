"""Development look (issue 18, 2026-12-18; not a decision, not pre-registered): the paper's
reduced-order filter (``ekf-paper``) with its SAR measurement noise scaled, the textbook
stand-in for an aircraft error held over a collection that the filter believes renews.

Seeds 7100-7111 (12 runs per receiver, the U-2 scenario cut at 700 s; disjoint from every tuning
and evaluation seed). The scale multiplies the range and range-rate sigmas in the filter's SAR
update only (the simulation keeps the sensor's), by patching ``sar_sigmas`` in the EKF's update
module in each worker; the package has no such option (the look did not justify one).
Figures: RMS 3-D target and target NEES after each set, aircraft position NEES. Outcome in
``docs/sar.md`` ("A second knob for ekf-paper"): not pursued, the final RMS target grows by 28 %
before the sgps NEES moves.

``python -m benchmarks.dev_paper_sar_noise`` writes ``benchmarks/results/dev-paper-sar-noise.json``.
"""

from __future__ import annotations

from multiprocessing import get_context
from pathlib import Path

import numpy as np

from benchmarks.harness import write

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
SEEDS = tuple(range(7100, 7112))
SCALES = (1.0, 3.0, 10.0, 30.0, 100.0)
RECEIVERS = ("sgps", "dgps", "cpgps")


def _block(args):
    receiver, seeds = args
    from analysis.metrics import run_errors
    from benchmarks.probe_imu_maneuver_model import collection_ends_s, figures_of
    from fgsar.estimators import ekf
    from fgsar.estimators.ekf import updates
    from fgsar.models.noise import sar_sigmas
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    sims = [simulate(load_scenario(SCENARIO).truncated(700.0), receiver, s)[:2] for s in seeds]
    ends = collection_ends_s(sims[0][0])
    out = []
    try:
        for k in SCALES:
            updates.sar_sigmas = lambda spec, k=k: tuple(k * v for v in sar_sigmas(spec))
            for s, (_m, tr), e in zip(seeds, sims, ekf.run([m for m, _ in sims], ekf.paper_options(receiver))):
                out.append({"receiver": receiver, "seed": s, "scale": k} | figures_of(run_errors(e, tr), ends))
    finally:
        updates.sar_sigmas = sar_sigmas
    return out


def run():
    from fgsar.units import FT_M

    tasks = [(rx, SEEDS[i:i + 6]) for rx in RECEIVERS for i in range(0, len(SEEDS), 6)]
    with get_context("spawn").Pool(2) as pool:
        rows = [r for part in pool.map(_block, tasks) for r in part]
    cases = []
    for rx in RECEIVERS:
        for k in SCALES:
            rr = [r for r in rows if r["receiver"] == rx and r["scale"] == k]
            rms = lambda key, rr=rr: round(float(np.sqrt(np.mean([r[key] for r in rr])) / FT_M), 2)  # noqa: E731
            cases.append({"case": f"{rx} ekf-paper, SAR sigma scale {k:g}", "median_s": float("nan"),
                          "min_s": float("nan"), "max_s": float("nan"), "runs": len(rr),
                          "set1_rms_3d_ft": rms("set1_sq_m2"), "set2_rms_3d_ft": rms("set2_sq_m2"),
                          "set1_nees": round(float(np.mean([r["set1_nees"] for r in rr])), 3),
                          "set2_nees": round(float(np.mean([r["set2_nees"] for r in rr])), 3),
                          "position_nees": round(float(np.mean([r["position_nees"] for r in rr])), 3),
                          "set2_nees_per_run": [round(r["set2_nees"], 3) for r in rr]})
    return write("dev-paper-sar-noise", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(run().read_text())
