"""Tuning (issue 18): the paper's reduced-order filter tuned not to be over-confident.

Pre-registered: this protocol was committed before its runs. Why: ``ekf-paper``'s sgps target NEES
after set 2 is 4.13 on the evaluation seeds 90001-90100 (band 2.54-3.50, over-confident) and its
dgps 2.49 (just conservative). Its white-noise scale of the correlated range errors
(``PAPER_WHITE_RANGE_ERROR_SCALE``) was last chosen (``tune_ekf_target_nees``) by the larger
``|ln(NEES / 3)|`` of the aircraft and the target: a rule that weighs a conservative filter and an
over-confident one alike, and kept sgps at 100 because 200 made the aircraft conservative (1.94).
A reduced-order filter cannot be consistent on every state it drops; the usual design practice is
to add pseudo-noise until it is nowhere over-confident (Maybeck, *Stochastic Models, Estimation and
Control*, vol. 1, 1979, ch. 6, the tuning of reduced-order filters), at the least noise that does
so, because an over-confident baseline misstates its answer and an overly noisy one flatters the
graph. This protocol applies that rule, and evaluates it on seeds no run has used.

- tuning seeds: 2000-2059 (60 runs per receiver, ``tune_ekf_target_nees``'s: disjoint from every
  evaluation seed), ``scenarios/u2_racetrack.toml`` cut at 700 s, the collections as shipped;
- grid per receiver: SCALE_GRID (the present value, and steps of sqrt(2) about the last tune's);
- figures: the mean target NEES after set 2 and the mean aircraft position NEES over the window,
  each against the upper edge of the 95 % band of a mean of 60 chi-square(3) values;
- choice per receiver: the smallest scale whose two figures are both at or below that edge (the
  largest scale of the grid when none is);
- evaluation: seeds 92001-92100 (100 runs per receiver; never run before this protocol), the
  chosen and the present scales on the same runs: RMS 3-D target after set 1 and set 2, target NEES
  after set 2 with its band (100 runs), aircraft RMS and position NEES, and the paired 95 %
  interval of the target RMS ratio after set 2 (chosen over present);
- decision rule per receiver: the chosen scale replaces the present one if, on the evaluation
  runs, its target NEES after set 2 and its aircraft position NEES are both at or below the upper
  edge of the 100-run band and its RMS 3-D target after set 2 grows by no more than 5 % over the
  present scale's; otherwise the present scale stays.
- Reported either way, with every NEES outside its band, at either scale, as a miss. The present
  scales' figures on the fresh seeds also test the earlier reading that the dgps miss on
  90001-90100 is sampling: if so, its NEES on 92001-92100 should fall inside the band.

Outcome (2026-12-20, sixteenth session, 8.3 min on 2 cores; ``tune-paper-conservative.json``):
chosen sgps 200 (tuning: 141 gave target NEES 4.03, 200 gave 3.34 and aircraft 2.05), dgps 20
(14: target 3.67, just above the edge 3.65), cpgps 2. On the evaluation seeds: sgps 200 against
100, target NEES 2.90 against 4.09, aircraft 2.12 against 2.77, RMS 3-D target after set 2 39.0
against 37.4 ft (ratio 1.044, 1.031-1.058): adopted; cpgps 2 against 3, target 2.72 / 2.62,
aircraft 3.41 / 3.31, RMS 10.1 / 10.6 ft (0.945, 0.915-0.973): adopted; dgps 20 (present),
target 2.60, inside the band (2.49 on 90001-90100: the sampling reading holds on these seeds),
aircraft 2.14. Misses, as the rule names them: the aircraft NEES of sgps at 200 (2.12) and of
dgps at 20 (2.14) are below the band (conservative), and sgps at 100 was over-confident on the
target (4.09).

``python -m benchmarks.tune_paper_conservative`` writes
``benchmarks/results/tune-paper-conservative.json``.
"""

from __future__ import annotations

import time

from benchmarks.harness import write
from benchmarks.tune_ekf_target_nees import _runs, _sel, _summary

SCALE_GRID = {"sgps": (100.0, 141.0, 200.0, 283.0, 400.0), "dgps": (10.0, 14.0, 20.0, 28.0, 40.0),
              "cpgps": (2.0, 3.0, 5.0)}
TUNING_SEEDS = tuple(range(2000, 2060))
EVAL_SEEDS = tuple(range(92001, 92101))
#: The shipped scales when this protocol ran (2026-12-20), the ones it compares against; read from
#: ``PAPER_WHITE_RANGE_ERROR_SCALE`` (its outcome since) a rerun would not repeat its comparison.
PRESENT_SCALE = {"sgps": 100.0, "dgps": 20.0, "cpgps": 3.0}
RECEIVERS = ("sgps", "dgps", "cpgps")


def choose(figures, upper):
    """The smallest scale whose target and position NEES are both at or below ``upper`` (else the
    largest): ``figures`` maps scale -> ``_summary`` dict."""
    ok = [k for k in sorted(figures) if figures[k]["set2_nees"] <= upper and figures[k]["position_nees"] <= upper]
    return ok[0] if ok else max(figures)


def run():
    from analysis.metrics import nees_band, paired_rms_ratio

    t0 = time.perf_counter()
    tune = _runs(TUNING_SEEDS, lambda rx: [("shipped", "ekf-paper", k) for k in SCALE_GRID[rx]])
    tune_upper = float(nees_band(len(TUNING_SEEDS), 3)[1])
    cases, chosen = [], {}
    for rx in RECEIVERS:
        figs = {k: _summary(_sel(tune, receiver=rx, estimator="ekf-paper", value=k)) for k in SCALE_GRID[rx]}
        chosen[rx] = choose(figs, tune_upper)
        for k, f in figs.items():
            cases.append({"case": f"tuning ekf-paper {rx} scale={k:g}", "median_s": float("nan"), "min_s": float("nan"),
                          "max_s": float("nan"), "runs": len(TUNING_SEEDS), "upper_edge": round(tune_upper, 3),
                          "figures": f})
    present = PRESENT_SCALE
    ev = _runs(EVAL_SEEDS, lambda rx: [("shipped", "ekf-paper", k) for k in sorted({chosen[rx], present[rx]})])
    band = tuple(float(b) for b in nees_band(len(EVAL_SEEDS), 3))
    adopt, misses = {}, []
    for rx in RECEIVERS:
        ks = sorted({chosen[rx], present[rx]})
        mine = {k: _sel(ev, receiver=rx, estimator="ekf-paper", value=k) for k in ks}
        fig = {k: _summary(r) for k, r in mine.items()}
        c, p = fig[chosen[rx]], fig[present[rx]]
        adopt[rx] = bool(chosen[rx] != present[rx] and c["set2_nees"] <= band[1] and c["position_nees"] <= band[1]
                         and c["set2_rms_3d_ft"] <= 1.05 * p["set2_rms_3d_ft"])
        for k, f in fig.items():
            for what in ("set2_nees", "position_nees"):
                if not band[0] <= f[what] <= band[1]:
                    misses.append(f"ekf-paper {rx} scale {k:g}: {what} {f[what]} outside "
                                  f"({band[0]:.3f}, {band[1]:.3f})")
        ratio = paired_rms_ratio([r["set2_sq_m2"] for r in mine[chosen[rx]]], [r["set2_sq_m2"] for r in mine[present[rx]]])
        cases.append({"case": f"evaluation ekf-paper {rx}", "median_s": float("nan"), "min_s": float("nan"),
                      "max_s": float("nan"), "runs": len(EVAL_SEEDS), "nees_band": [round(b, 3) for b in band],
                      "figures": {f"scale={k:g}": f for k, f in fig.items()},
                      "target_set2_rms_ratio_chosen_over_present": [round(x, 4) for x in ratio]})
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "present_scale": dict(present), "chosen_scale": chosen, "adopt": adopt, "misses": misses})
    return write("tune-paper-conservative", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
