"""Tuning (issue 18): the paper's filter's cpgps white-noise scale, its conservative rule on a
grid that reaches below 2.

Pre-registered: this protocol was committed before its evaluation runs. Why: the conservative
retune of 2026-12-20 (``tune_paper_conservative``) chose cpgps 2, the least scale of its grid
(2, 3, 5), so its rule ("the least noise that makes the filter nowhere over-confident") was
stopped by the grid, not by the figures; on 300 fresh seeds (``probe-dgps-nees-fresh.json``)
the cpgps target NEES at 2 is 2.72 (2.48-2.98), conservative beyond sampling. The development
look ``dev-paper-cpgps-scale.json`` (tuning seeds 2000-2059, run before this protocol) measured
scales 1 / 1.41 / 2: target NEES after set 2 3.35 / 2.98 / 2.82, aircraft position NEES 3.64 /
3.53 / 3.46 (upper edge of the 60-run band 3.65).

- tuning seeds 2000-2059 (60 runs, cpgps, ``scenarios/u2_racetrack.toml`` cut at 700 s), grid
  1, 1.41, 2 (rerun here; its figures must repeat the development look's);
- choice: ``tune_paper_conservative.choose``, unchanged: the least scale whose target and
  aircraft NEES are both at or below the 60-run band's upper edge;
- evaluation: seeds 95001-95100 (100 runs, never run before), the chosen and the present scale
  (2) on the same runs, with ``tune_paper_conservative``'s figures;
- decision rule, unchanged: the chosen scale replaces 2 if, on the evaluation runs, its target
  NEES after set 2 and its aircraft position NEES are both at or below the 100-run band's upper
  edge and its RMS 3-D target after set 2 grows by no more than 5 %; otherwise 2 stays. Every
  NEES outside its band, at either scale, is reported as a miss.

Outcome (2026-12-22, 192 s on 2 cores; ``tune-paper-cpgps-below-grid.json``): the tuning figures
repeat the development look's to the last digit; chosen 1 (aircraft 3.637 at the edge 3.651).
On the evaluation seeds scale 1 against 2: target NEES after set 2 2.86 against 2.53 (the present
scale below its band, 2.54-3.50: a miss), aircraft position NEES 3.21 against 3.03, RMS 3-D target
after set 2 10.10 against 10.10 ft (ratio 1.000, 0.968-1.036), after set 1 17.0 against 19.3 ft:
adopted (``PAPER_WHITE_RANGE_ERROR_SCALE``).

``python -m benchmarks.tune_paper_cpgps_below_grid`` writes
``benchmarks/results/tune-paper-cpgps-below-grid.json``.
"""

from __future__ import annotations

import time

from benchmarks.harness import write
from benchmarks.tune_ekf_target_nees import _runs as runs_of
from benchmarks.tune_ekf_target_nees import _sel, _summary
from benchmarks.tune_paper_conservative import choose

GRID = (1.0, 1.41, 2.0)
TUNING_SEEDS = tuple(range(2000, 2060))
EVAL_SEEDS = tuple(range(95001, 95101))
#: The shipped cpgps scale when this protocol ran, the one it compares against (the shipped value
#: is the chosen one since; read from ``PAPER_WHITE_RANGE_ERROR_SCALE`` a rerun would compare 1 with 1).
PRESENT_SCALE = 2.0


def _runs(seeds, scales):
    jobs = [("shipped", "ekf-paper", k) for k in scales]
    return runs_of(seeds, lambda rx: jobs, receivers=("cpgps",))


def run():
    from analysis.metrics import nees_band, paired_rms_ratio

    t0 = time.perf_counter()
    nan = float("nan")
    tune = _runs(TUNING_SEEDS, GRID)
    upper = float(nees_band(len(TUNING_SEEDS), 3)[1])
    figs = {k: _summary(_sel(tune, estimator="ekf-paper", value=k)) for k in GRID}
    chosen = choose(figs, upper)
    cases = [{"case": f"tuning ekf-paper cpgps scale={k:g}", "median_s": nan, "min_s": nan, "max_s": nan,
              "runs": len(TUNING_SEEDS), "upper_edge": round(upper, 3), "figures": f} for k, f in figs.items()]
    present = PRESENT_SCALE
    scales = sorted({chosen, present})
    ev = _runs(EVAL_SEEDS, scales)
    band = tuple(float(b) for b in nees_band(len(EVAL_SEEDS), 3))
    mine = {k: _sel(ev, estimator="ekf-paper", value=k) for k in scales}
    fig = {k: _summary(r) for k, r in mine.items()}
    c, p = fig[chosen], fig[present]
    adopt = bool(chosen != present and c["set2_nees"] <= band[1] and c["position_nees"] <= band[1]
                 and c["set2_rms_3d_ft"] <= 1.05 * p["set2_rms_3d_ft"])
    misses = [f"ekf-paper cpgps scale {k:g}: {what} {f[what]} outside ({band[0]:.3f}, {band[1]:.3f})"
              for k, f in fig.items() for what in ("set2_nees", "position_nees") if not band[0] <= f[what] <= band[1]]
    ratio = paired_rms_ratio([r["set2_sq_m2"] for r in mine[chosen]], [r["set2_sq_m2"] for r in mine[present]])
    cases.append({"case": "evaluation ekf-paper cpgps", "median_s": nan, "min_s": nan, "max_s": nan,
                  "runs": len(EVAL_SEEDS), "nees_band": [round(b, 3) for b in band],
                  "figures": {f"scale={k:g}": f for k, f in fig.items()},
                  "target_set2_rms_ratio_chosen_over_present": [round(x, 4) for x in ratio]})
    seconds = time.perf_counter() - t0
    cases.append({"case": "decision", "median_s": seconds, "min_s": seconds, "max_s": seconds,
                  "present_scale": present, "chosen_scale": chosen, "adopt": adopt, "misses": misses})
    return write("tune-paper-cpgps-below-grid", cases, __doc__.split("Pre-registered: ")[1].split("``python -m")[0].strip())


if __name__ == "__main__":
    print(run().read_text())
