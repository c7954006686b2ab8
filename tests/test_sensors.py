import dataclasses

import numpy as np
import pytest

from fgsar.models import earth
from fgsar.simulation.sensors import sar as sar_mod
from fgsar.simulation.simulate import simulate

SAR_RANGE_TOL_M = 1e-3
SAR_RATE_TOL_MPS = 1e-3


def _errorless_sar(scenario):
    errors = dataclasses.replace(
        scenario.sar.errors,
        range_clock_sigma_m=0.0, propagation_speed_sigma=0.0, doppler_sigma_mps=0.0,
        frequency_sigma=0.0, range_noise_sigma_m=0.0, range_rate_noise_sigma_mps=0.0,
    )
    return dataclasses.replace(scenario, sar=dataclasses.replace(scenario.sar, errors=errors))


def test_noiseless_sar_equals_geometry_from_truth(u2_scenario):
    scen = _errorless_sar(u2_scenario).truncated(700.0)  # both collections (375-435 s, 570-630 s)
    mission, truth, report = simulate(scen, "sgps", 5)
    assert report.skipped_looks == []
    assert mission.sar.time_s.size == sum(lk.count for lk in scen.sar.looks)
    lever = mission.spec.sar_lever_arm_b_m
    r_t = truth.target_position_e_m[0]
    for t, r_meas, rd_meas in zip(mission.sar.time_s, mission.sar.range_m, mission.sar.range_rate_mps):
        # Independent geometry: antenna position from the truth file; its velocity as the truth
        # velocity plus the lever arm's rotation by central differences (10 Hz truth, +/- 0.1 s;
        # differencing the whole antenna position errs by 1e-3 m/s in the first collection's turn).
        k = int(round(t * scen.truth_rate_hz))
        ant = truth.nav_position_e_m[k - 1 : k + 2] + np.einsum("nij,j->ni", truth.nav_C_eb[k - 1 : k + 2], lever)
        lev = np.einsum("nij,j->ni", truth.nav_C_eb[[k - 1, k + 1]], lever)
        v_ant = truth.nav_velocity_e_mps[k] + (lev[1] - lev[0]) / 0.2
        d = ant[1] - r_t
        assert abs(r_meas - np.linalg.norm(d)) < SAR_RANGE_TOL_M
        assert abs(rd_meas - d @ v_ant / np.linalg.norm(d)) < SAR_RATE_TOL_MPS


def test_sar_error_model_is_the_papers():
    model = sar_mod.SarErrorModel()
    biases = (0.01, 1e-5, 0.002, 2e-5)
    r, rd, _, _ = sar_mod.measure(model, biases, np.random.default_rng(0), np.array([40e3]), np.array([-3.0]), noise=False)
    assert r[0] == pytest.approx(40e3 + 0.01 + 40e3 * 1e-5)
    assert rd[0] == pytest.approx(-3.0 + 0.002 - 3.0 * (1e-5 + 2e-5))


def test_look_outside_coverage_is_reported_and_skipped(u2_scenario):
    far = dataclasses.replace(u2_scenario.sar.targets[0], lla=(np.radians(36.5), np.radians(-119.5), 0.0))
    scen = dataclasses.replace(u2_scenario, sar=dataclasses.replace(u2_scenario.sar, targets=(far,))).truncated(700.0)
    mission, truth, report = simulate(scen, "sgps", 5)
    assert mission.sar.time_s.size == 0
    assert len(report.skipped_looks) == 2
    assert "slant range" in report.skipped_looks[0]


def test_imu_measurement_decomposition(simulated, u2_scenario):
    from fgsar.simulation.simulate import _ideal

    mission, truth, _ = simulated["sgps"]
    _, ideal = _ideal(u2_scenario)
    # Without the white noise, measured - ideal is scale/misalignment plus bias; check on
    # the time average over 1,000 samples where the noise averages to ARW / sqrt(T).
    dt = 1.0 / u2_scenario.imu_rate_hz
    err = mission.imu.dv_b_mps - ideal.dv_b - ideal.dv_b @ truth.imu_accel_matrix.T
    mean_bias = err[:1000].mean(axis=0) / dt
    expected = truth.imu_accel_turn_on_mps2 + truth.imu_accel_gm_mps2[0]
    vrw_mean_sigma = u2_scenario.imu.accel_vrw_mps_per_rts * np.sqrt(dt) / dt / np.sqrt(1000)
    assert np.all(np.abs(mean_bias - expected) < 5 * vrw_mean_sigma)


def test_same_seed_same_mission_different_seed_different(u2_scenario):
    a, ta, _ = simulate(u2_scenario, "cpgps", 3)
    b, tb, _ = simulate(u2_scenario, "cpgps", 3)
    c, _, _ = simulate(u2_scenario, "cpgps", 4)
    np.testing.assert_array_equal(a.imu.dv_b_mps, b.imu.dv_b_mps)
    np.testing.assert_array_equal(a.gnss.rover.carrier_phase_m, b.gnss.rover.carrier_phase_m)
    np.testing.assert_array_equal(a.sar.range_m, b.sar.range_m)
    assert not np.array_equal(a.imu.dv_b_mps, c.imu.dv_b_mps)


def test_common_random_numbers_across_receivers(simulated):
    s, d = simulated["sgps"][0], simulated["dgps"][0]
    np.testing.assert_array_equal(s.imu.dtheta_b_rad, d.imu.dtheta_b_rad)
    np.testing.assert_array_equal(s.baro.altitude_m, d.baro.altitude_m)


def test_baro_and_alignment(simulated, u2_scenario):
    mission, truth, _ = simulated["sgps"]
    h_true = earth.ecef_to_geodetic(truth.nav_position_e_m[:: 10])[:, 2]
    resid = mission.baro.altitude_m - h_true - truth.baro_gm_error_m
    assert abs(np.std(resid) - u2_scenario.baro.noise_sigma_m) < 0.01
    al = mission.alignment
    err = al.position_e_m - truth.nav_position_e_m[0]
    c_en = earth.ned_to_ecef_matrix(*earth.ecef_to_geodetic(truth.nav_position_e_m[0])[:2])
    np.testing.assert_allclose(c_en.T @ err, truth.alignment_position_error_n_m, atol=1e-6)
