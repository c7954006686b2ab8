"""Estimator outputs on fixed seeds, saved and compared: the refactoring guard.

``python -m benchmarks.snapshot save DIR`` runs every estimator on one simulated mission per
receiver (the U-2 scenario, 700 s so that both SAR collections are in, seed 4242, the suite's 2 Hz
collections) and writes their Estimates' arrays to ``DIR/<receiver>.npz``; ``compare DIR`` reruns
and prints, per estimator and array, the largest relative difference (max |a-b| / max(|b|, tiny)).
A refactoring that claims "outputs unchanged" shows this table at <= 1e-9. Timing arrays are
excluded (they are wall times).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SEED = 4242
DURATION_S = 700.0
RECEIVERS = ("sgps", "dgps", "cpgps")
SKIP = {"compute_time_s", "epoch_compute_time_s"}


def outputs(receiver):
    """{estimator/array: ndarray} for every estimator on one mission."""
    from fgsar.estimators import estimate
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(REPO / "scenarios" / "u2_racetrack.toml").sar_thinned(5).truncated(DURATION_S)
    mission, _, _ = simulate(scen, receiver, SEED)
    ests = {}
    for name in ("ekf", "ekf-paper", "batch", "isam2", "fixed-lag"):
        for e in estimate(mission, name):
            ests[e.estimator + ("-smoothed" if e.smoothed and name == "isam2" else "")] = e
    out = {}
    for name, e in ests.items():
        for f in dataclasses.fields(e):
            v = getattr(e, f.name)
            if f.name in SKIP or v is None or isinstance(v, str):
                continue
            out[f"{name}/{f.name}"] = np.asarray(v, dtype=float)
    return out


def main(argv):
    cmd, folder = argv[0], Path(argv[1])
    folder.mkdir(parents=True, exist_ok=True)
    worst = 0.0
    for rx in RECEIVERS:
        now = outputs(rx)
        if cmd == "save":
            np.savez(folder / f"{rx}.npz", **now)
            print(f"{rx}: {len(now)} arrays saved")
            continue
        ref = dict(np.load(folder / f"{rx}.npz"))
        for key in sorted(set(ref) | set(now)):
            if key not in ref or key not in now or ref[key].shape != now[key].shape:
                print(f"{rx} {key}: MISSING or reshaped")
                worst = np.inf
                continue
            a, b = now[key], ref[key]
            scale = max(float(np.nanmax(np.abs(b))) if b.size else 0.0, 1e-300)
            d = float(np.nanmax(np.abs(a - b))) / scale if b.size else 0.0
            if not np.array_equal(np.isnan(a), np.isnan(b)):
                d = np.inf
            worst = max(worst, d)
            if d > 1e-12:
                print(f"{rx} {key}: {d:.2e}")
    if cmd == "compare":
        print(f"largest relative difference: {worst:.2e}")
        return 0 if worst <= 1e-9 else 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
