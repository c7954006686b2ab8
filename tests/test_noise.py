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


def test_unknown_receiver_is_a_clear_error():
    from fgsar.errors import FgsarError

    with pytest.raises(FgsarError, match="expected one of sgps, dgps, cpgps"):
        noise.receiver("rtk")
