"""The graph's SAR screen on clean missions: false rejections (a development check, 2026-12-24).

The screen (``SarRows._sar_screen``, ``gate_sigma`` 5) leaves out a SAR sample whose range or range
rate residual, less its collection block's median, exceeds five measurement sigmas. On clean data
it should reject next to nothing: for Gaussian noise a 5-sigma two-row test flags about 1e-6 of the
samples, and the block's median adds a little spread, so a few per million samples; anything
systematic (the residual drifting across a block in a turn, a fighter's manoeuvre) would show as
rejections in the turning collections.

Committed before its run. Missions: the default U-2 scenario (1,200 s, two 10 Hz collections,
1,202 samples) and the fighter (600 s, four 20 Hz collections, 2,404 samples on two targets), seeds
7101-7105 (fresh: not evaluation or tuning seeds), every receiver; estimators: the batch (from the
EKF) and iSAM2 online. Figures: SAR samples rejected per mission and estimator (the builder's
``rejected`` list of kind "sar"), and the EKF's total rejections beside (its gate). Reading, fixed
before the runs: the screen is fit for its default if it rejects at most one sample in 10,000 over
all clean missions of each scenario; otherwise it needs a looser gate or a trend in the block.

``python -m benchmarks.dev_sar_screen`` writes ``benchmarks/results/dev-sar-screen.json``.

Second part, the screen's test against the prediction (added later on 2026-12-24, committed before
its run): the block test has no median below three samples a block, so collections at 2 Hz or
below went unscreened; the screen now also tests every sample against a bound on its predicted
sigma (``SarRows._sar_predicted_sigma``: the aircraft's position and velocity sigmas and the
target's prior sigma times the row's gains, added as if fully correlated, with the bias priors
and the noise). Missions: the default U-2 scenario (1,200 s) at its 10 Hz and thinned to 2 Hz and
1 Hz (``Scenario.sar_thinned`` 5, 10: blocks of two and of one sample), and the fighter (20 Hz);
seeds 7201-7203 (fresh), every receiver; the batch and iSAM2 online. Figures: SAR samples rejected
(both tests), and the largest ratio of a clean residual to its bound (the margin under the gate of
5). Reading, fixed before the runs: fit for the default if at most one sample in 10,000 is rejected
over each scenario's clean missions, as above. ``python -m benchmarks.dev_sar_screen predicted``
writes ``benchmarks/results/dev-sar-screen-predicted.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

REPO = Path(__file__).resolve().parents[1]
SEEDS = (7101, 7102, 7103, 7104, 7105)
CASES = (("u2_racetrack.toml", 1200.0), ("fighter_targeting.toml", None))
RECEIVERS = ("sgps", "dgps", "cpgps")
LIMIT = 1e-4  # rejected samples over all samples of a scenario's clean missions


def _sar_rejected(builder):
    return sum(1 for r in builder.rejected if r[1] == "sar")


def _isam2_builder(mission, options):
    """iSAM2 online over the mission as ``graph.isam2`` runs it; returns its builder."""
    from fgsar.estimators.graph.builder import GraphBuilder
    from fgsar.estimators.graph.online import _Tracker, link_horizon_s

    b = GraphBuilder(mission, options, link_horizon_s=link_horizon_s(mission.spec, False), complete=True)
    tr = _Tracker(b, options, False)
    for k in range(b.n):
        tr.process(k)
    return b


def main():
    from fgsar.estimators import ekf, graph
    from fgsar.estimators.graph import GraphOptions
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    t_start = time.perf_counter()
    cases, summary = [], []
    for name, duration in CASES:
        scen = load_scenario(REPO / "scenarios" / name)
        if duration is not None:
            scen = scen.truncated(duration)
        samples = rejected = 0
        for rx in RECEIVERS:
            for seed in SEEDS:
                m, _, _ = simulate(scen, rx, seed)
                e = ekf.run(m)
                b = graph.build(m, e, GraphOptions()).builder
                o = _isam2_builder(m, GraphOptions())
                row = {"case": f"{name} {rx} seed {seed}", "sar_samples": int(m.sar.time_s.size),
                       "batch_sar_rejected": _sar_rejected(b), "isam2_sar_rejected": _sar_rejected(o),
                       "ekf_rejected_all_kinds": int(e.rejected_measurements)}
                cases.append(row)
                samples += 2 * row["sar_samples"]
                rejected += row["batch_sar_rejected"] + row["isam2_sar_rejected"]
                print(row, flush=True)
        summary.append({"case": f"{name}: SAR samples rejected on clean missions (batch and iSAM2)",
                        "samples_screened": samples, "rejected": rejected, "rate": rejected / samples,
                        "limit": LIMIT, "fit_for_default": bool(rejected / samples <= LIMIT)})
    summary.append({"case": "wall time", "median_s": round(time.perf_counter() - t_start, 1)})
    print(write("dev-sar-screen", summary + cases, __doc__))


PREDICTED_SEEDS = (7201, 7202, 7203)
PREDICTED_CASES = (("u2_racetrack.toml", 1200.0, 1), ("u2_racetrack.toml", 1200.0, 5), ("u2_racetrack.toml", 1200.0, 10),
                   ("fighter_targeting.toml", None, 1))


def _margin_recorder():
    """Wrap ``SarRows._sar_screen`` to record each screened block's largest |residual| / bound."""
    from fgsar.estimators.graph.sar_rows import SarRows

    ratios = []
    original = SarRows._sar_screen

    def screen(self, k, js, residual, sigmas, terms=None, prev_sigmas=None):
        if prev_sigmas is not None and self.opt.gate_sigma is not None:
            bound = self._sar_predicted_sigma(js, terms, prev_sigmas)
            ratios.append(float(np.max(np.abs(np.reshape(residual, (-1, 2))) / bound)))
        return original(self, k, js, residual, sigmas, terms, prev_sigmas)

    SarRows._sar_screen = screen
    return ratios


def main_predicted():
    from fgsar.estimators import ekf, graph
    from fgsar.estimators.graph import GraphOptions
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    ratios = _margin_recorder()
    t_start = time.perf_counter()
    cases, summary = [], []
    for name, duration, thin in PREDICTED_CASES:
        scen = load_scenario(REPO / "scenarios" / name)
        if duration is not None:
            scen = scen.truncated(duration)
        if thin > 1:
            scen = scen.sar_thinned(thin)
        samples = rejected = 0
        first = len(ratios)
        for rx in RECEIVERS:
            for seed in PREDICTED_SEEDS:
                m, _, _ = simulate(scen, rx, seed)
                e = ekf.run(m)
                b = graph.build(m, e, GraphOptions()).builder
                o = _isam2_builder(m, GraphOptions())
                row = {"case": f"{name} SAR thinned {thin} {rx} seed {seed}", "sar_samples": int(m.sar.time_s.size),
                       "batch_sar_rejected": _sar_rejected(b), "isam2_sar_rejected": _sar_rejected(o)}
                cases.append(row)
                samples += 2 * row["sar_samples"]
                rejected += row["batch_sar_rejected"] + row["isam2_sar_rejected"]
                print(row, flush=True)
        r = np.array(ratios[first:])
        summary.append({"case": f"{name} SAR thinned {thin}: SAR samples rejected on clean missions (batch and iSAM2)",
                        "samples_screened": samples, "rejected": rejected, "rate": rejected / samples,
                        "limit": LIMIT, "fit_for_default": bool(rejected / samples <= LIMIT),
                        "blocks": int(r.size), "largest_residual_over_bound": round(float(r.max()), 3),
                        "median_block_residual_over_bound": round(float(np.median(r)), 3)})
        print(summary[-1], flush=True)
    summary.append({"case": "wall time", "median_s": round(time.perf_counter() - t_start, 1)})
    print(write("dev-sar-screen-predicted", summary + cases, __doc__))


if __name__ == "__main__":
    main_predicted() if sys.argv[1:] == ["predicted"] else main()
