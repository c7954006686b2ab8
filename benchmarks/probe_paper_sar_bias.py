"""Probe (issue 18): is the paper's filter over-confident on the target because of its lumped SAR biases?

An exploration, not a decision, on tuning seeds (2000-2029, the ``tune_ekf_target_nees``
tuning seeds; none of the evaluation seeds 90001-90100). The paper's reduced-order filter
(``ekf-paper``) carries two SAR bias states per collection, a range and a range-rate bias started
at the variance of the truth's four biases at the collection's first sample; the truth's
range-rate bias ``dr_D + rdot (dC + dF)`` changes with the range rate over the collection. The
hypothesis: that mismodelling is what makes its target NEES after set 2 too high for sgps (4.13
on the evaluation seeds). The test: the same filter with the exact four SAR biases
(``sar_bias="full"``) on the same missions (the U-2 scenario at 700 s, sgps and dgps, 30 runs
each), figures as ``probe_imu_maneuver_model``'s.

Outcome (2026-12-17, ``benchmarks/results/probe-paper-sar-bias.json``): the hypothesis is refuted.
Target NEES after set 2, lumped against exact: sgps 5.14 / 5.16, dgps 3.67 / 3.59 (band 2.19-3.94
for 30 runs); RMS target 38.2 / 38.2 ft and 21.7 / 21.3 ft; aircraft NEES unchanged (2.61, 2.42).
The over-confidence on the target comes from the aircraft side (the white-noise stand-ins for the
correlated range errors and the IMU biases), not from the SAR bias model.

``python -m benchmarks.probe_paper_sar_bias`` writes ``benchmarks/results/probe-paper-sar-bias.json``.
"""

from __future__ import annotations

import time
from multiprocessing import get_context

import numpy as np

from benchmarks.harness import write

SEEDS = tuple(range(2000, 2030))
RECEIVERS = ("sgps", "dgps")
VARIANTS = ("ekf-paper", "ekf-paper, exact SAR biases")


def _one(args):
    receiver, seed = args
    from benchmarks.probe_imu_maneuver_model import DURATION_S, SCENARIO, _figures, collection_ends_s
    from fgsar.estimators import ekf
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    m, truth = simulate(load_scenario(SCENARIO).truncated(DURATION_S), receiver, seed)[:2]
    ends = collection_ends_s(m)
    opts = (ekf.paper_options(receiver), ekf.paper_options(receiver, sar_bias="full"))
    return {label: _figures(ekf.run(m, o), truth, ends) for label, o in zip(VARIANTS, opts)}


def run(quick=False):
    from analysis.metrics import nees_band
    from fgsar.units import FT_M

    seeds = SEEDS[:4] if quick else SEEDS
    cases = []
    for rx in RECEIVERS:
        t0 = time.perf_counter()
        with get_context("spawn").Pool(2) as pool:
            rows = pool.map(_one, [(rx, s) for s in seeds])
        seconds = time.perf_counter() - t0
        for label in VARIANTS:
            per = [r[label] for r in rows]
            cases.append({"case": f"{rx}/{label}", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                          "runs": len(seeds),
                          "set2_rms_3d_ft": round(float(np.sqrt(np.mean([p["set2_sq_m2"] for p in per])) / FT_M), 2),
                          "set2_nees": round(float(np.mean([p["set2_nees"] for p in per])), 3),
                          "nees_band": [round(float(b), 3) for b in nees_band(len(seeds), 3)],
                          "position_nees": round(float(np.mean([p["position_nees"] for p in per])), 3)})
    return write("probe-paper-sar-bias", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(run().read_text())
