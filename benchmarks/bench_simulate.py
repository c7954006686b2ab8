"""Simulation of one 1,200 s and one 3,700 s U-2 mission per receiver (IMU at 100 Hz)."""

from __future__ import annotations

from pathlib import Path

from benchmarks.harness import measure, write
from fgsar.scenario import load_scenario
from fgsar.simulation.simulate import _ideal_cached, simulate

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"


def run(quick=False):
    base = load_scenario(SCENARIO)
    cases = []
    for duration in (1200.0, 3700.0):
        scen = base if duration >= base.duration_s else base.truncated(duration)
        # Cold: includes generating the ideal IMU from the profile (done once per scenario).
        def cold(scen=scen):
            _ideal_cached.cache_clear()
            return simulate(scen, "sgps", 1)

        stats, _ = measure(cold, repeat=1 if quick else 3, memory=not quick)
        cases.append({"case": f"{duration:.0f} s, sgps, cold (with ideal IMU)", **stats})
        for receiver in ("sgps", "dgps", "cpgps"):
            simulate(scen, receiver, 0)  # warm the ideal-IMU cache
            stats, _ = measure(lambda scen=scen, receiver=receiver: simulate(scen, receiver, 2), repeat=1 if quick else 3, memory=not quick)
            cases.append({"case": f"{duration:.0f} s, {receiver}, warm (per Monte Carlo run)", **stats})
    return write("simulate", cases, "Target (issue 3): a 3,700 s mission simulates in under 30 s.")
