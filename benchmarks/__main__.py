"""python -m benchmarks [NAME ...] [--quick]"""

from __future__ import annotations

import argparse
import importlib
import json

BENCHMARKS = ("simulate", "ekf", "factors", "graph", "study", "online", "targeting", "targeting_graph", "sar")


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    p.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    p.add_argument("--quick", action="store_true", help="one repetition, no memory pass (a smoke run)")
    args = p.parse_args(argv)
    for name in args.names or BENCHMARKS:
        mod = importlib.import_module(f"benchmarks.bench_{name}")
        path = mod.run(quick=args.quick)
        doc = json.loads(path.read_text())
        print(f"== {name} -> {path}")
        for case in doc["cases"]:
            extra = f", peak {case['peak_traced_mib']:.0f} MiB" if "peak_traced_mib" in case else ""
            print(f"  {case['case']}: median {case['median_s']:.2f} s (min {case['min_s']:.2f}, max {case['max_s']:.2f}){extra}")
            for key in ("linearize_per_epoch_us", "linearize_ratio_full_over_builtin", "per_epoch_spread_ratio", "gauss_newton_per_epoch_us",
                        "gauss_newton_ratio_full_over_builtin", "build_s", "ekf_s", "batch_s", "batch_iterations", "batch_over_ekf", "isam2_total_s", "isam2_smoothing_over_batch", "isam2_smoothed_minus_batch_max_m", "isam2_epoch_ms", "isam2_real_time_factor", "batch_per_epoch_ms", "runs_per_minute", "efficiency", "projected_minutes", "fixed_lag_s", "fixed_lag_epoch_ms", "fixed_lag_real_time_factor", "peak_rss_mib", "slope", "runs_per_second_vectorized", "consistency_ratio_rms_error_over_sigma", "target_mean_nees", "target_nees_band_95", "position_mean_nees", "ours", "paper", "ratio", "ci95", "verdict", "verdict_2pct", "pass", "all_pass"):
                if key in case:
                    print(f"    {key}: {case[key]}")


if __name__ == "__main__":
    main()
