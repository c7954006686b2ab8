import itertools

import numpy as np
import pytest

from fgsar.models import earth
from fgsar.simulation.sensors import gps

RANGE_DECOMPOSITION_TOL_M = 1e-3
HALF_SIDEREAL_DAY_S = 86164.0905 / 2


def test_orbit_radius_period_inclination():
    t = np.linspace(0.0, 86400.0, 2001)
    r, v = gps.satellite_states_ecef(t)
    np.testing.assert_allclose(np.linalg.norm(r, axis=-1), 26_559_700.0, rtol=1e-12)
    # Inclination: the highest latitude reached is the inclination.
    max_lat = np.degrees(np.arcsin(np.max(np.abs(r[..., 2]) / np.linalg.norm(r, axis=-1), axis=0)))
    np.testing.assert_allclose(max_lat, 55.0, atol=0.01)
    # Period: 2 pi / n from a = 26,559.7 km is within 5 s (0.012 %) of half a
    # sidereal day; the nominal radius is rounded, so the tolerance is 0.02 %.
    period = 2 * np.pi / gps.MEAN_MOTION_RPS
    assert abs(period / HALF_SIDEREAL_DAY_S - 1.0) < 2e-4
    # Velocity is the derivative of position.
    h = 0.5
    rp, _ = gps.satellite_states_ecef(t[:5] + h)
    rm, _ = gps.satellite_states_ecef(t[:5] - h)
    np.testing.assert_allclose((rp - rm) / (2 * h), v[:5], atol=1e-4)


def test_signal_geometry_satisfies_light_time_equation():
    t = np.array([1.5e8, 1.5e8 + 100.0])
    rx = earth.geodetic_to_ecef(np.array([[0.61, -2.06, 2e4], [0.2, 1.0, 0.0]]))
    sv, rng = gps.signal_geometry(t, rx)
    tau = rng / gps.C_MPS
    r_tx, _ = gps.satellite_states_ecef(t[:, None] - tau)
    # Rotate the transmit-time ECEF position by the Earth rotation during travel.
    ang = -earth.OMEGA_IE_RPS * tau
    x = np.cos(ang) * r_tx[..., 0] - np.sin(ang) * r_tx[..., 1]
    y = np.sin(ang) * r_tx[..., 0] + np.cos(ang) * r_tx[..., 1]
    np.testing.assert_allclose(np.stack([x, y, r_tx[..., 2]], -1), sv, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(sv - rx[:, None], axis=-1), rng, atol=1e-6)


def test_at_least_four_satellites_above_mask_all_along_u2_profile(u2_scenario):
    from fgsar.simulation.simulate import simulate

    mission, _, _ = simulate(u2_scenario, "sgps", 0, all_in_view=True)
    tracked = np.sum(mission.gnss.sv_id > 0, axis=1)
    assert tracked.min() >= 4
    assert mission.gnss.sv_id.shape[1] > 4  # all-in-view tracks more than the 4 channels


def test_chosen_four_have_the_best_gdop(simulated, u2_scenario):
    mission, truth, _ = simulated["sgps"]
    g = mission.gnss
    assert np.all(g.sv_id > 0) and g.sv_id.shape[1] == 4
    # Brute force at 40 epochs: every 4-subset of the satellites above the mask.
    kin_idx = np.round(g.time_s * u2_scenario.truth_rate_hz).astype(int)
    lever = mission.spec.gps_lever_arm_b_m
    for i in np.linspace(0, g.time_s.size - 1, 40).astype(int):
        r_nav = truth.nav_position_e_m[kin_idx[i]]
        r_ant = r_nav + truth.nav_C_eb[kin_idx[i]] @ lever
        t_epoch = (u2_scenario.gps.start_time_utc - gps.ALMANAC_EPOCH).total_seconds() + g.time_s[i]
        sv, _ = gps.signal_geometry(np.array([t_epoch]), r_ant[None])
        el = gps.elevation(sv, r_ant[None])[0]
        vis = np.flatnonzero(el >= u2_scenario.gps.mask_rad)
        best = min(gps.gdop(sv[0, list(c)], r_ant) for c in itertools.combinations(vis, 4))
        chosen = gps.gdop(sv[0, g.sv_id[i] - 1], r_ant)
        assert chosen <= best + 1e-12


@pytest.mark.parametrize("receiver", ["sgps", "dgps", "cpgps"])
def test_pseudorange_decomposition(simulated, receiver):
    mission, truth, _ = simulated[receiver]
    g = mission.gnss
    comp = truth.gnss_clock_m[:, :1] + truth.gnss_sv_clock_m + truth.gnss_iono_m + truth.gnss_tropo_m + truth.gnss_code_m
    resid = g.rover.pseudorange_m - truth.gnss_range_m - comp
    assert np.max(np.abs(resid)) < RANGE_DECOMPOSITION_TOL_M
    # Against the broadcast geometry the ephemeris error enters as a range term.
    r_ant = truth.nav_position_e_m[:: 10] + np.einsum("nij,j->ni", truth.nav_C_eb[::10], mission.spec.gps_lever_arm_b_m)
    bc_range = np.linalg.norm(g.rover.sv_position_e_m - r_ant[:, None], axis=-1)
    resid_bc = g.rover.pseudorange_m - bc_range - comp - truth.gnss_ephemeris_range_m
    assert np.max(np.abs(resid_bc)) < RANGE_DECOMPOSITION_TOL_M
    # The ephemeris range term is the error projected on the line of sight.
    los = g.rover.sv_position_e_m - r_ant[:, None]
    los /= np.linalg.norm(los, axis=-1, keepdims=True)
    np.testing.assert_allclose(truth.gnss_ephemeris_range_m, -np.sum(los * truth.gnss_ephemeris_e_m, axis=-1), atol=1e-6)
    # Error magnitudes are those of the model (the run is long enough for a loose check).
    assert 0.5 < np.std(truth.gnss_code_m) < 1.5
    if receiver == "sgps":
        assert np.all(np.isnan(g.rover.carrier_phase_m)) and g.base is None
    else:
        assert g.base is not None


def test_double_difference_carrier_phase_decomposition(simulated):
    mission, truth, _ = simulated["cpgps"]
    g = mission.gnss
    lam = mission.spec.wavelength_m

    def dd(rover, base):
        sd = rover - base  # single difference between receivers
        return sd[:, :3] - sd[:, 3:4]  # against the satellite in the last channel

    phase_dd = dd(g.rover.carrier_phase_m, g.base.carrier_phase_m)
    geom_dd = dd(truth.gnss_range_m, truth.base_range_m)
    atmos_dd = dd(-truth.gnss_iono_m + truth.gnss_tropo_m, -truth.base_iono_m + truth.base_tropo_m)
    noise_dd = dd(truth.gnss_phase_noise_m, truth.base_phase_noise_m)
    amb_cycles = (phase_dd - geom_dd - atmos_dd - noise_dd) / lam
    assert np.max(np.abs(amb_cycles - np.round(amb_cycles))) * lam < RANGE_DECOMPOSITION_TOL_M
    np.testing.assert_array_equal(
        np.round(amb_cycles).astype(int), dd(truth.gnss_ambiguity_cycles, truth.base_ambiguity_cycles)
    )
    # Clocks and satellite clocks cancel in the double difference.
    assert np.max(np.abs(dd(truth.gnss_clock_m[:, :1] + truth.gnss_sv_clock_m, truth.base_clock_m[:, :1] + truth.gnss_sv_clock_m))) < 1e-9


def test_cycle_slips_are_off_by_default_and_integer_when_on(simulated, u2_scenario):
    import dataclasses

    from fgsar.simulation.simulate import simulate

    assert simulated["cpgps"][1].gnss_cycle_slips.shape == (0, 3)
    errors = dataclasses.replace(u2_scenario.gps.errors, cycle_slip_rate_per_s=30.0 / 3600.0)
    scen = dataclasses.replace(u2_scenario, gps=dataclasses.replace(u2_scenario.gps, errors=errors))
    mission, truth, _ = simulate(scen.truncated(600.0), "cpgps", 11)
    slips = truth.gnss_cycle_slips
    assert 5 <= len(slips) <= 40  # Poisson, mean 30/h x 4 satellites x 600 s = 20: about 4 sigma either side
    for k, sv_id, jump in slips[:5]:
        ch = int(np.flatnonzero(mission.gnss.sv_id[k] == sv_id)[0])
        assert jump != 0 and abs(jump) <= 10
        before = truth.gnss_ambiguity_cycles[k - 1, ch]
        after = truth.gnss_ambiguity_cycles[k, ch]
        assert after - before == jump

        def phase_minus_model(i, ch=ch):
            model = (truth.gnss_range_m[i, ch] + truth.gnss_clock_m[i, 0] + truth.gnss_sv_clock_m[i, ch]
                     - truth.gnss_iono_m[i, ch] + truth.gnss_tropo_m[i, ch] + truth.gnss_phase_noise_m[i, ch])
            return mission.gnss.rover.carrier_phase_m[i, ch] - model

        lam = mission.spec.wavelength_m
        assert abs(phase_minus_model(k) - phase_minus_model(k - 1) - jump * lam) < RANGE_DECOMPOSITION_TOL_M
