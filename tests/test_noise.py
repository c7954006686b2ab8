"""The noise model both estimators assume (``fgsar.models.noise``): one function, the same numbers."""

import dataclasses

import numpy as np
import pytest

from fgsar.models import noise


@pytest.fixture(scope="module")
def missions(u2_scenario):
    from fgsar.simulation.simulate import simulate

    scen = u2_scenario.truncated(40.0)
    return {rx: simulate(scen, rx, 5)[0] for rx in noise.RECEIVERS}


@pytest.mark.parametrize("receiver", list(noise.RECEIVERS))
def test_the_ekf_and_the_graph_assume_the_same_gnss_noise_at_an_epoch(missions, receiver):
    """At epoch 20 of a 40 s mission (seed 5), with the antenna 30 m off the alignment position,
    the EKF's ``gnss_noise`` and the graph builder's give the same code and phase sigmas, channel
    budgets and station troposphere, field by field (to 1e-12 relative)."""
    from fgsar.estimators.ekf import EkfOptions
    from fgsar.estimators.ekf.filter import _Filter
    from fgsar.estimators.graph import GraphBuilder

    m = missions[receiver]
    r_ant = m.alignment.position_e_m + np.array([30.0, -10.0, 5.0])
    k = 20
    a = _Filter([m], EkfOptions()).gnss_noise(k, r_ant[None])
    b = GraphBuilder(m).gnss_noise(k, r_ant)
    for f in dataclasses.fields(noise.GnssNoise):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert (x is None) == (y is None), f.name
        if x is not None:
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=0, err_msg=f.name)
    assert np.all(a.range_error_var_m2[:, m.gnss.sv_id[k] > 0] > 0)
    assert (a.phase_sd_sigma_m is not None) == (receiver == "cpgps")
    assert (a.station_tropo_partial is not None) == (receiver != "sgps")


def test_without_a_station_state_the_ekf_puts_the_station_troposphere_into_the_channels(missions):
    """The paper's filter (no station-troposphere state): each dgps channel's budget grows by the
    station troposphere's mapped variance, exactly."""
    from fgsar.estimators.ekf import EkfOptions, paper_options
    from fgsar.estimators.ekf.filter import _Filter

    m = missions["dgps"]
    r = m.alignment.position_e_m[None]
    full = _Filter([m], EkfOptions()).gnss_noise(5, r)
    paper = _Filter([m], paper_options("dgps")).gnss_noise(5, r)
    extra = (full.station_tropo_sigma_m * full.station_tropo_partial) ** 2
    np.testing.assert_allclose(paper.range_error_var_m2, full.range_error_var_m2 + extra, rtol=1e-12)


def test_slip_test_removes_the_median_and_restarts_both_of_two_channels():
    hit, d = noise.slipped_channels(np.array([[0.01, 0.02, 0.21, 0.015]]), 0.1)
    assert hit.tolist() == [[False, False, True, False]]
    assert abs(np.median(d)) < 1e-15
    hit2, _ = noise.slipped_channels(np.array([0.0, 0.3]), 0.1)
    assert hit2.tolist() == [True, True]
    assert not noise.slipped_channels(np.array([0.0, 0.05, 0.02]), 0.1)[0].any()


def test_a_slip_verdict_on_half_or_more_of_the_channels_restarts_none(monkeypatch):
    """An IMU fault moves the predicted antenna on every line of sight: two of four channels (or
    more) beyond the threshold at once are the prediction's error, not slips (``noise.minority``'s
    rule), per run along the leading axes, where asked (the EKF's option, passed in) or where the
    module's switch is on (the graph's; off by default: the per-channel verdict); two channels
    still both restart."""
    d = np.array([[0.0, 0.3, -0.3, 0.01], [0.0, 0.3, 0.01, 0.02], [0.5, -0.4, 0.3, -0.2]])
    per_channel = [[False, True, True, False], [False, True, False, False], [True] * 4]
    majority = [[False] * 4, [False, True, False, False], [False] * 4]
    assert noise.slipped_channels(d, 0.1)[0].tolist() == per_channel  # the graph's default
    assert noise.slipped_channels(d, 0.1, True)[0].tolist() == majority  # asked (the EKF's undeferred option)
    assert noise.slip_majority(np.abs(d - np.median(d, axis=-1, keepdims=True)) > 0.1).tolist() == [True, False, True]
    monkeypatch.setattr(noise, "SLIP_MAJORITY_RESTARTS_NONE", True)
    assert noise.slipped_channels(d, 0.1)[0].tolist() == majority
    assert noise.slipped_channels(d, 0.1, False)[0].tolist() == per_channel
    assert noise.slipped_channels(np.array([0.0, 0.3]), 0.1, True)[0].tolist() == [True, True]


def test_unknown_receiver_is_a_clear_error():
    from fgsar.errors import FgsarError

    with pytest.raises(FgsarError, match="expected one of sgps, dgps, cpgps"):
        noise.receiver("rtk")


def _spec(**kw):
    """A spec with only the IMU terms the manoeuvre noise reads."""
    base = dict(accel_scale_factor_sigma=100e-6, accel_misalignment_sigma_rad=10e-6, gyro_scale_factor_sigma=5e-6,
                gyro_misalignment_sigma_rad=10e-6)
    return type("Spec", (), base | kw)()


def test_manoeuvre_noise_is_the_scale_factor_times_the_measured_force_beyond_wings_level_flight():
    """A coordinated 26 deg banked turn: the accelerometers read (0, 0, -g / cos(bank)), the y axis
    nothing. The stand-in's accel PSD is then the z scale factor times g (1 / cos(bank) - 1), and
    on x and y the misalignment times it, all times the horizon: the y scale factor takes no
    ``g sin(bank)`` (what the pre-2026-12-17 reference ``-g down_b`` put there, 16 times the z
    term). Level flight with the same pitch gives zero, and a pitch alone is no manoeuvre."""
    g, bank, pitch, horizon = noise.earth.G0_MPS2, np.radians(26.0), np.radians(3.0), 40.0
    down_b = np.array([-np.sin(pitch), np.sin(bank) * np.cos(pitch), np.cos(bank) * np.cos(pitch)])
    # The turn's specific force: the pitch's g sin(pitch) on x, nothing on y (no sideslip), the
    # lift's g / cos(bank) on z.
    f_b = np.array([g * np.sin(pitch), 0.0, -g / np.cos(bank)])
    s = _spec()
    acc, gyr = noise.maneuver_imu_psd(s, f_b, np.zeros(3), down_b, horizon)
    dz = -g / np.cos(bank) + g * np.cos(pitch)
    expected = np.array([(s.accel_misalignment_sigma_rad * dz) ** 2, (s.accel_misalignment_sigma_rad * dz) ** 2,
                         (s.accel_scale_factor_sigma * dz) ** 2]) * horizon
    np.testing.assert_allclose(acc, expected, rtol=1e-12)
    np.testing.assert_allclose(gyr, 0.0, atol=0.0)
    level_down = np.array([-np.sin(pitch), 0.0, np.cos(pitch)])
    acc0, _ = noise.maneuver_imu_psd(s, -g * level_down, np.zeros(3), level_down, horizon)
    np.testing.assert_allclose(acc0, 0.0, atol=1e-30)


def test_bias_drift_is_the_bias_sigma_s_not_the_level_flight_prior_s():
    """The bias drift PSD is 2 sigma^2 / tau of the bias alone; the level-flight prior adds the scale
    factor times g on z (a random constant), about 3 times the bias sigma in the U-2 spec."""
    s = _spec(gyro_bias_sigma_rps=2e-8, gyro_bias_tau_s=3600.0, accel_bias_sigma_mps2=3.4e-4, accel_bias_tau_s=3600.0)
    gyro, acc = noise.bias_instability_psd(s)
    assert gyro == pytest.approx(2 * 2e-8**2 / 3600.0, rel=1e-15)
    assert acc == pytest.approx(2 * 3.4e-4**2 / 3600.0, rel=1e-15)
    assert noise.level_flight_accel_bias_sigma_mps2(s)[2] > 2.5 * s.accel_bias_sigma_mps2
