"""Development look (issue 18, 2026-12-22; not a decision, not pre-registered): the paper's
filter's cpgps trade between its aircraft and its target consistency.

On 300 fresh seeds (``probe_dgps_nees_fresh``) ``ekf-paper``'s cpgps target NEES after set 2 is
2.72 (2.48-2.98), below 3 beyond sampling, while on the tuning seeds its aircraft position NEES
at the shipped white-noise scale 2 is 3.46, near the upper edge of its band (3.65): the
conservative retune (``tune_paper_conservative``) took the least scale of its grid (2, 3, 5).
This look runs the scales below the grid on the same tuning seeds 2000-2059 (60 runs, cpgps,
``scenarios/u2_racetrack.toml`` cut at 700 s) to see whether a smaller scale would bring the
target to 3 without the aircraft going over-confident: scales 1.0, 1.41 and 2.0 (the shipped
one, whose figures must repeat ``tune-paper-conservative.json``'s: 2.819 / 3.457). It changes no
default: a change would need the conservative rule's pre-registered protocol on a grid that
holds these scales and fresh evaluation seeds.

``python -m benchmarks.dev_paper_cpgps_scale`` writes ``benchmarks/results/dev-paper-cpgps-scale.json``.
"""

from __future__ import annotations

import time

from benchmarks.harness import write
from benchmarks.tune_ekf_target_nees import _sel, _summary
from benchmarks.tune_paper_cpgps_below_grid import TUNING_SEEDS, _runs

SCALES = (1.0, 1.41, 2.0)


def run():
    from analysis.metrics import nees_band

    t0 = time.perf_counter()
    rows = _runs(TUNING_SEEDS, SCALES)
    band = [round(float(b), 3) for b in nees_band(len(TUNING_SEEDS), 3)]
    cases = [{"case": f"tuning ekf-paper cpgps scale={k:g}", "median_s": float("nan"), "min_s": float("nan"),
              "max_s": float("nan"), "runs": len(TUNING_SEEDS), "nees_band": band,
              "figures": _summary(_sel(rows, receiver="cpgps", estimator="ekf-paper", value=k))} for k in SCALES]
    seconds = time.perf_counter() - t0
    cases.append({"case": "all", "median_s": seconds, "min_s": seconds, "max_s": seconds})
    return write("dev-paper-cpgps-scale", cases, __doc__.split("\n\n")[1].strip())


if __name__ == "__main__":
    print(run().read_text())
