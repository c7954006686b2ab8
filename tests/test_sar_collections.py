"""SAR collections: scenario keys, per-collection biases in the simulator, the collection
factor's rows against the shared measurement model, EKF and graph on a collection."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fgsar.errors import FgsarError
from fgsar.models import earth
from fgsar.scenario import Look, load_scenario
from fgsar.simulation.simulate import simulate

from .conftest import SCENARIOS

SEED = 21
#: The predicted range / range rate at the true keyframe state must match the simulator's
#: geometry to within what the IMU's errors move the antenna in under a second (measured
#: 1e-4 m / 1e-5 m/s; the SAR noise is 0.9 m / 0.03 m/s).
RANGE_TOL_M = 5e-3
RATE_TOL_MPS = 5e-4
NUM_STEP = 1e-4
#: The attitude columns neglect how the Earth-rate compensation of the increments turns with the
#: attitude (7e-5 rad/s x specific force x tau^2: below 1e-3 m/s per rad, i.e. 1e-8 m/s for a
#: 1e-5 rad attitude error); every other column is exact to the numerical derivative's round-off.
ATTITUDE_COLUMN_TOL = 1e-3
#: The position columns neglect the gravity gradient over the interval (3e-6 s^-2 x tau: below
#: 1e-5 m/s per m).
POSITION_COLUMN_TOL = 1e-5


def _collection_scenario(u2_scenario, duration_s=200.0, rate_hz=2.0, dwell_s=20.0):
    looks = (Look(1, 100.0, int(dwell_s * rate_hz) + 1, 1.0 / rate_hz), Look(1, 160.0, 11, 1.0))
    sar_cfg = dataclasses.replace(u2_scenario.sar, looks=looks)
    return dataclasses.replace(u2_scenario, sar=sar_cfg).truncated(duration_s)


def test_collection_keys_parse(tmp_path, u2_scenario):
    text = (SCENARIOS / "u2_racetrack.toml").read_text()
    start = text.index("[[sar.collection]]") if "[[sar.collection]]" in text else text.index("[[sar.look]]")
    head = text[:start]
    (tmp_path / "s.toml").write_text(head + "[[sar.collection]]\ntarget = 1\nstart_s = 100.0\ndwell_s = 30.0\nrate_hz = 2.0\n")
    sc = load_scenario(tmp_path / "s.toml")
    (lk,) = sc.sar.looks
    assert (lk.time_s, lk.count, lk.interval_s, lk.dwell_s) == (100.0, 61, 0.5, 30.0)
    (tmp_path / "bad.toml").write_text(head + "[[sar.collection]]\ntarget = 1\nstart_s = 100.0\ndwell_s = 30.0\nrate_hz = 1000.0\n")
    with pytest.raises(FgsarError, match="rate_hz"):
        load_scenario(tmp_path / "bad.toml")


def test_biases_are_held_over_a_collection_and_drawn_afresh_for_the_next(u2_scenario):
    sc = _collection_scenario(u2_scenario)
    mission, truth, _ = simulate(sc, "sgps", SEED)
    coll = mission.sar.collection_id
    assert np.array_equal(np.unique(coll), [0, 1])
    assert truth.sar_biases.shape == (2, 4)
    assert not np.allclose(truth.sar_biases[0], truth.sar_biases[1])
    # Range minus geometry minus noise is the collection's dr_CL + r dC, sample by sample.
    resid = mission.sar.range_m - truth.sar_geometric_range_m - truth.sar_range_noise_m
    b = truth.sar_biases[coll]
    np.testing.assert_allclose(resid, b[:, 0] + truth.sar_geometric_range_m * b[:, 1], atol=1e-6)
    rr = mission.sar.range_rate_mps - truth.sar_geometric_range_rate_mps - truth.sar_range_rate_noise_mps
    np.testing.assert_allclose(rr, b[:, 2] + truth.sar_geometric_range_rate_mps * (b[:, 1] + b[:, 3]), atol=1e-9)


@pytest.fixture(scope="module")
def collection_run(u2_scenario):
    sc = _collection_scenario(u2_scenario)
    return simulate(sc, "sgps", SEED)[:2]


def _true_nav(truth, t):
    from fgsar.estimators.graph import Nav

    i = int(np.argmin(np.abs(truth.nav_time_s - t)))
    assert abs(truth.nav_time_s[i] - t) < 1e-9
    return Nav(truth.nav_C_eb[i], truth.nav_position_e_m[i], truth.nav_velocity_e_mps[i])


def test_collection_rows_predict_the_geometry_and_have_the_model_jacobians(collection_run):
    from factors import keys as K
    from fgsar.estimators.graph import GraphBuilder, Nav

    mission, truth = collection_run
    b = GraphBuilder(mission)
    k = int(np.searchsorted(mission.gnss.time_s, 110.2))  # an interval holding collection 0's samples
    js = np.asarray(b.sar_at[k])
    assert js.size == 2  # 2 Hz: two samples in each 1 s interval
    nav = _true_nav(truth, mission.gnss.time_s[k - 1])
    tgt = truth.target_position_e_m[0]
    bias = np.zeros(4)
    terms, resid, sig, _ = b.sar_rows(k, 0, js, nav, tgt, bias)
    # At the truth, measured minus predicted is the biases plus the noise the simulator drew.
    exp = np.stack([mission.sar.range_m[js] - truth.sar_geometric_range_m[js],
                    mission.sar.range_rate_mps[js] - truth.sar_geometric_range_rate_mps[js]], -1).reshape(-1)
    got = resid
    assert np.max(np.abs((got - exp)[0::2])) < RANGE_TOL_M
    assert np.max(np.abs((got - exp)[1::2])) < RATE_TOL_MPS
    # Jacobians: central differences of the predicted rows in each variable's tangent space.
    import gtsam

    pose0 = gtsam.Pose3(gtsam.Rot3(nav.C_eb), nav.r_e)
    pert = {
        K.X(k - 1): lambda d: (Nav(pose0.retract(d).rotation().matrix(), pose0.retract(d).translation(), nav.v_e), tgt, bias),
        K.V(k - 1): lambda d: (Nav(nav.C_eb, nav.r_e, nav.v_e + d), tgt, bias),
        K.T(1): lambda d: (nav, tgt + d, bias),
        K.S(0): lambda d: (nav, tgt, bias + d),
    }
    for key, A in terms:
        num = np.zeros_like(A)
        for i in range(A.shape[1]):
            d = np.zeros(A.shape[1])
            step = NUM_STEP * (1e3 if key == K.S(0) and i in (1, 3) else 1.0)
            d[i] = step
            rp = b.sar_rows(k, 0, js, *pert[key](d))[1]
            d[i] = -step
            rm = b.sar_rows(k, 0, js, *pert[key](d))[1]
            num[:, i] = -(rp - rm) / (2 * step)
        if key == K.X(k - 1):
            np.testing.assert_allclose(A[:, :3], num[:, :3], atol=ATTITUDE_COLUMN_TOL, err_msg="attitude")
            np.testing.assert_allclose(A[:, 3:], num[:, 3:], atol=POSITION_COLUMN_TOL, err_msg="position")
            continue
        np.testing.assert_allclose(A, num, atol=1e-6 * max(1.0, np.abs(A).max()), rtol=1e-4, err_msg=str(gtsam.Symbol(key)))


def test_ekf_and_smoother_agree_on_a_collection_and_beat_the_prior(collection_run):
    """A 20 s collection at 2 Hz plus 11 samples: the full EKF and the smoother hold the same
    information about the static target at the end (tolerance: 5 % of the target sigma, a
    CHOICE covering the IMU-model difference); both are far inside the 100 ft prior."""
    from fgsar.estimators import ekf, graph

    mission, truth = collection_run
    e = ekf.run(mission)
    b = graph.batch(mission, init=e)
    sig_e = np.sqrt(np.trace(e.target_cov_e_m2[-1, 0]))
    sig_b = np.sqrt(np.trace(b.target_cov_e_m2[-1, 0]))
    assert sig_b == pytest.approx(sig_e, rel=0.05)
    assert np.linalg.norm(b.target_position_e_m[-1, 0] - e.target_position_e_m[-1, 0]) < 0.2 * sig_e
    prior = np.sqrt(np.trace(mission.targets.covariance_e_m2[0]))
    assert sig_e < 0.6 * prior


def test_the_full_order_ekf_knows_what_the_smoother_knows_at_the_end(u2_scenario):
    """dgps, seed 21, 200 s with a collection: at the last epoch the full-order EKF (the default
    ``ekf``, IMU-bias states) and the smoother hold the same information: aircraft position sigma within
    1.5 %, target sigma within 1 %, targets 5 % of a sigma apart (measured 0.5 %, 0.01 %, 1.2 %;
    the rest is the graph's bias segments and relinearization). The EKF whose IMU biases are
    white noise (``ekf-white-bias``) knows less: its position sigma is more than 2 % larger (measured 3.4 %); on the
    700 s study mission that gap costs it 20 % of target accuracy (benchmarks/probe_ekf_bias_states.py)."""
    from fgsar.estimators import estimate

    m, _ = simulate(_collection_scenario(u2_scenario), "dgps", SEED)[:2]
    (e,), (f,), (b,) = (estimate(m, n) for n in ("ekf-white-bias", "ekf", "batch"))
    assert f.state_count == e.state_count + 6 and f.estimator == "ekf"

    def pos_sig(x):
        return np.sqrt(np.trace(x.position_cov_n_m2[-1]))

    def tgt_sig(x):
        return np.sqrt(np.trace(x.target_cov_e_m2[-1, 0]))

    assert pos_sig(f) == pytest.approx(pos_sig(b), rel=0.015)
    assert tgt_sig(f) == pytest.approx(tgt_sig(b), rel=0.01)
    assert np.linalg.norm(f.target_position_e_m[-1, 0] - b.target_position_e_m[-1, 0]) < 0.05 * tgt_sig(b)
    assert pos_sig(e) > 1.02 * pos_sig(b)


def test_height_constraint_tightens_the_target_height(u2_scenario):
    sc = _collection_scenario(u2_scenario)
    tg = dataclasses.replace(sc.sar.targets[0], terrain_sigma_m=3.0)
    sc = dataclasses.replace(sc, sar=dataclasses.replace(sc.sar, targets=(tg,)))
    mission, truth, _ = simulate(sc, "sgps", SEED)
    assert np.isfinite(mission.targets.terrain_height_m[0])
    from fgsar.estimators import ekf, graph

    up = -earth.ned_to_ecef_matrix(*earth.ecef_to_geodetic(truth.target_position_e_m[0])[:2])[:, 2]
    var = {}
    for hc in (False, True):
        e = ekf.run(mission, ekf.EkfOptions(height_constraint=hc))
        bb = graph.batch(mission, graph.GraphOptions(height_constraint=hc), init=e)
        var[hc] = (up @ e.target_cov_e_m2[-1, 0] @ up, up @ bb.target_cov_e_m2[-1, 0] @ up)
    assert var[True][0] < 0.5 * var[False][0]
    assert var[True][1] == pytest.approx(var[True][0], rel=0.1)


def test_overlapping_collections_get_their_own_bias_slots():
    from fgsar.estimators.ekf.layout import _collection_slots

    t = np.array([0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 10.0, 11.0])
    c = np.array([0, 0, 1, 0, 1, 1, 2, 2])
    slot, n = _collection_slots(t, c)
    assert n == 2
    assert slot[0] != slot[2] and slot[6] in (0, 1)
    assert np.all(slot[c == 0] == slot[0]) and np.all(slot[c == 1] == slot[2])


def test_fighter_scenario_keeps_every_sample_on_two_targets():
    sc = load_scenario(SCENARIOS / "fighter_targeting.toml")
    mission, _, report = simulate(sc, "dgps", SEED)
    assert report.skipped_looks == []
    assert mission.sar.time_s.size > 2000
    assert set(np.unique(mission.sar.target_id)) == {1, 2}
    assert np.unique(mission.sar.collection_id).size == 4
