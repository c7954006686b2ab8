"""Shared fixtures. Nothing here depends on the working directory."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"


#: The suite's U-2 scenario thins the scenario's 10 Hz collections to 2 Hz (the same dwells and
#: geometry, 121 samples a collection instead of 601): a CHOICE for the suite's time; the 10 Hz
#: figures are the targeting benchmark's (``benchmarks/bench_targeting.py``).
SUITE_SAR_THINNING = 5


def thinned(scenario, factor=SUITE_SAR_THINNING):
    return scenario.sar_thinned(factor)


@pytest.fixture(scope="session")
def u2_scenario():
    from fgsar.scenario import load_scenario

    return thinned(load_scenario(SCENARIOS / "u2_racetrack.toml"))


@pytest.fixture(scope="session")
def u2_profile(u2_scenario):
    return u2_scenario.profile()


@pytest.fixture(scope="session")
def fighter_profile():
    from fgsar.scenario import load_scenario

    return load_scenario(SCENARIOS / "fighter_turns.toml").profile()


@pytest.fixture(scope="session")
def simulated(u2_scenario):
    """One simulated run per receiver (seed 11), shared by the sensor and file tests."""
    from fgsar.simulation.simulate import simulate

    return {rcv: simulate(u2_scenario, rcv, 11) for rcv in ("sgps", "dgps", "cpgps")}


def swap_channels(mission, k0, a, b):
    """A copy of ``mission`` with the receiver channels ``a`` and ``b`` exchanged from epoch ``k0``
    on (the same satellites and measurements, tracked in the other channel)."""
    import copy

    m = copy.deepcopy(mission)
    g = m.gnss

    def swap(arr):
        arr[k0:, [a, b]] = arr[k0:, [b, a]]

    swap(g.sv_id)
    for obs in (g.rover, g.base):
        if obs is not None:
            for arr in (obs.pseudorange_m, obs.carrier_phase_m, obs.sv_position_e_m):
                swap(arr)
    return m


def pytest_configure(config):
    """Under pytest-xdist each worker is one process on one core: BLAS threads on top of the
    workers would only contend (measured for the study's pool: the covariance sweep twice as slow)."""
    import os

    if os.environ.get("PYTEST_XDIST_WORKER"):
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)


#: The groups whose shared fixtures cost the most (measured 2026-12-16, 2 cores: graph results
#: 80 s, outages 58 s, RTK ambiguities 28 s, each EKF Monte Carlo 25 s, gross errors 23 s), in
#: that order: scheduled first, so that the two workers share the long fixtures and the short
#: tests fill the end (longest first; in collection order the graph results came last). A CHOICE:
#: its effect on the suite's wall time was within this machine's run-to-run noise (+-5 %).
HEAVY_GROUPS = ("graph-results", "faults-outage", "ambiguity-rtk", "ekf-mc-sgps", "ekf-mc-dgps", "ekf-mc-cpgps",
                "faults-gross")


def pytest_collection_modifyitems(config, items):
    def rank(item):
        mark = item.get_closest_marker("xdist_group")
        group = (mark.args[0] if mark.args else mark.kwargs.get("name")) if mark else None
        return HEAVY_GROUPS.index(group) if group in HEAVY_GROUPS else len(HEAVY_GROUPS)

    items.sort(key=rank)  # stable: the collection order within a rank
