"""Development look (no decision rule): which measurements make the EKF's chi2/dof sit below 1.

The design notes of 2026-12-16 found the EKF's mean squared standardized innovation (and the
graph's reduced chi-square) below its 95 % band on clean U-2 data (0.85 at 600 s) and left open
which term is conservative. This splits the EKF's whitened innovations by the update they come
from (GNSS, SAR, baro and the target height constraint), on the tuning seeds 1000-1002 of the
benchmark missions (1,200 s), and for sgps also with the receiver at 2 Hz. It wraps the EKF's
update methods (``_Filter._update``, ``_gnss_update``, ``_sar_update``) for the run: a look at
internals, not an API.

What it is read against: the estimators model the 0.5 s Gauss-Markov code-loop error as white
with the same zero-frequency variance (``noise.white_equivalent_sigma``: at 1 Hz, rho =
exp(-2), the variance times (1 + rho) / (1 - rho) = 1.31; at 2 Hz, rho = exp(-1), times 2.16),
a CHOICE that keeps the averaged position honest and makes each code innovation's variance
larger than the sample's: where the code noise dominates an innovation, its chi2 is near the
inverse of that factor (0.76 at 1 Hz, 0.46 at 2 Hz). The cases named ``ekf-paper`` and
``ekf-white-bias`` split those filters' innovations the same way (the others are the default EKF's).

``python -m benchmarks.dev_chi2_by_kind`` writes ``benchmarks/results/dev-chi2-by-kind.json``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from benchmarks.harness import write

SEEDS = (1000, 1001, 1002)
DURATION_S = 1200.0


def _by_kind(scen, receiver, seeds, estimator="ekf"):
    from fgsar.estimators import estimate
    from fgsar.estimators.ekf import filter as ekf_filter
    from fgsar.simulation.simulate import simulate

    cls = ekf_filter._Filter
    rec, state = [], {"kind": "baro and height"}
    orig = cls._update, cls._gnss_update, cls._sar_update

    def update(self, *a):
        n0 = len(self.innov)
        out = orig[0](self, *a)
        rec.extend((state["kind"], w) for w in self.innov[n0:])
        return out

    def tagged(kind, fn):
        def call(self, *a):
            state["kind"] = kind
            try:
                return fn(self, *a)
            finally:
                state["kind"] = "baro and height"
        return call

    cls._update, cls._gnss_update, cls._sar_update = update, tagged("gnss", orig[1]), tagged("sar", orig[2])
    try:
        tot = {}
        for seed in seeds:
            rec.clear()
            m, _, _ = simulate(scen, receiver, seed)
            (e,) = estimate(m, estimator)
            for kind, w in rec + [("all", e.innovations_standardized)]:
                v = np.asarray(w)[np.isfinite(w)]
                a = tot.setdefault(kind, [0.0, 0])
                a[0] += float(np.sum(v**2))
                a[1] += int(v.size)
        return {k: {"chi2_per_dof": a[0] / a[1], "dof": a[1]} for k, a in tot.items()}
    finally:
        cls._update, cls._gnss_update, cls._sar_update = orig


def run():
    from benchmarks.bench_graph import _scenario

    scen = _scenario(DURATION_S)
    cases = []
    for rx in ("sgps", "dgps", "cpgps"):
        cases.append({"case": f"{rx}, 1 Hz, seeds {SEEDS[0]}-{SEEDS[-1]}", "median_s": float("nan"),
                      "min_s": float("nan"), "max_s": float("nan"), "by_update": _by_kind(scen, rx, SEEDS)})
    scen2 = dataclasses.replace(scen, gps=dataclasses.replace(scen.gps, rate_hz=2.0))
    cases.append({"case": f"sgps, 2 Hz, seeds {SEEDS[0]}-{SEEDS[-1]}", "median_s": float("nan"),
                  "min_s": float("nan"), "max_s": float("nan"), "by_update": _by_kind(scen2, "sgps", SEEDS)})
    # The filters with white stand-ins for states they leave out (added 2026-12-22, evening):
    # ekf-paper (the range errors as white noise, scaled by PAPER_WHITE_RANGE_ERROR_SCALE; its
    # biases and SAR biases lumped) and ekf-white-bias (the IMU biases as white noise).
    for est in ("ekf-paper", "ekf-white-bias"):
        for rx in ("sgps", "dgps", "cpgps"):
            cases.append({"case": f"{est}, {rx}, 1 Hz, seeds {SEEDS[0]}-{SEEDS[-1]}", "median_s": float("nan"),
                          "min_s": float("nan"), "max_s": float("nan"), "by_update": _by_kind(scen, rx, SEEDS, est)})
    return write("dev-chi2-by-kind", cases, __doc__.split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
