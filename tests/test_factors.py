"""Every factor: zero error at truth, analytic Jacobians against manifold-aware
numerical derivatives, agreement with the EKF's measurement functions."""

import gtsam
import numpy as np
import pytest

from factors import baro, gnss, imu, linear, sar
from factors import keys as K
from fgsar.models import earth, measurements

C = gnss.C_MPS
ZERO_ERROR_TOL_M = 1e-6
JACOBIAN_TOL = 2e-5  # relative to each block: round-off of 2e7 m ranges over a 1e-3 step (2e-6) and the Sagnac term's derivative (6e-6)
NUM_STEP = 1e-3  # tangent-space step: ranges of 2e7 m carry ~4e-9 m of round-off

POSE = gtsam.Pose3(gtsam.Rot3.Ypr(0.3, 0.1, -0.2), earth.geodetic_to_ecef([0.61, -2.06, 19812.0]))
LEVER = np.array([0.4, -0.2, -1.5])
BASE = earth.geodetic_to_ecef([0.6094, -2.0576, 700.0])


def _ant(pose, lever=LEVER):
    return pose.translation() + pose.rotation().matrix() @ lever


def _kind(values, key):
    """('pose', Pose3) | ('double', float) | ('vector', ndarray) of a stored variable."""
    for kind, getter in (("pose", values.atPose3), ("bias", values.atConstantBias), ("double", values.atDouble),
                         ("vector", values.atVector)):
        try:
            return kind, getter(key)
        except RuntimeError:
            continue
    raise KeyError(key)


def _perturbed(values, key, kind, x, d):
    out = gtsam.Values(values)
    if kind == "pose":
        out.update(key, x.retract(d))
    elif kind == "bias":
        out.update(key, gtsam.imuBias.ConstantBias(x.accelerometer() + d[:3], x.gyroscope() + d[3:]))
    elif kind == "double":
        out.update(key, float(x + d[0]))
    else:
        out.update(key, x + d)
    return out


def _dim(kind, x):
    return 6 if kind in ("pose", "bias") else 1 if kind == "double" else x.size


def _numerical_jacobians(factor, values):
    """Whitened Jacobians by central differences in each variable's tangent space."""
    out = []
    for key in factor.keys():
        kind, x = _kind(values, key)
        cols = []
        for i in range(_dim(kind, x)):
            d = np.zeros(_dim(kind, x))
            d[i] = NUM_STEP
            ep = factor.whitenedError(_perturbed(values, key, kind, x, d))
            em = factor.whitenedError(_perturbed(values, key, kind, x, -d))
            cols.append((ep - em) / (2 * NUM_STEP))
        out.append(np.array(cols).T)
    return out


def _analytic_jacobians(factor, values):
    A, _ = factor.linearize(values).jacobian()
    out, col = [], 0
    for key in factor.keys():
        dim = _dim(*_kind(values, key))
        out.append(A[:, col : col + dim])
        col += dim
    return out


def _check_jacobians(factor, values, tol=JACOBIAN_TOL):
    """Per variable: |analytic - numerical| <= tol * max(1, largest entry of that variable's block)."""
    for key, a, n in zip(factor.keys(), _analytic_jacobians(factor, values), _numerical_jacobians(factor, values)):
        scale = max(1.0, float(np.max(np.abs(a))))
        np.testing.assert_allclose(a, n, atol=tol * scale, err_msg=gtsam.DefaultKeyFormatter(key))


def test_pseudorange_factor_zero_at_truth_and_agrees_with_shared_model():
    sv = _ant(POSE) + np.array([1.2e7, -6e6, 1.7e7])
    clk_s, rb_m, trop_m, mapping = 3e-7, 1.7, 0.12, 2.4
    h, _ = measurements.pseudorange(_ant(POSE), sv, C * clk_s + rb_m + mapping * trop_m)
    f = gnss.pseudorange(K.X(0), K.C(0), K.R(0, 1), K.W(0), h, sv, LEVER, mapping, 1.0, _ant(POSE))
    v = gtsam.Values()
    v.insert(K.X(0), POSE)
    v.insert(K.C(0), clk_s)
    v.insert(K.R(0, 1), rb_m)
    v.insert(K.W(0), trop_m)
    assert abs(f.unwhitenedError(v)[0]) < ZERO_ERROR_TOL_M
    # Away from truth: the error is the shared model's residual.
    p2 = POSE.retract(np.array([1e-4, -2e-4, 1e-4, 3.0, -2.0, 5.0]))
    v.update(K.X(0), p2)
    h2, _ = measurements.pseudorange(_ant(p2), sv, C * clk_s + rb_m + mapping * trop_m)
    assert f.unwhitenedError(v)[0] == pytest.approx(h2 - h, abs=1e-4)  # Sagnac at the prior: ~6e-6 x 6 m
    v.update(K.X(0), POSE.retract(np.array([1e-3, 2e-3, -1e-3, 30.0, 20.0, -10.0])))
    _check_jacobians(f, v)


def test_double_difference_factors_zero_at_truth():
    ant = _ant(POSE)
    lam = 0.190293672798365
    svs = [ant + np.array(d) for d in ([1e7, -5e6, 1.8e7], [-8e6, 1.2e7, 1.6e7])]
    rov = [np.linalg.norm(s - ant) for s in svs]
    bas = [np.linalg.norm(s - BASE) for s in svs]
    n_ref, n_t = 12.0, -7.0
    f = gnss.dd_carrier_phase(
        K.X(0), K.N(0), K.N(1), rov[0] + lam * n_ref, bas[0], rov[1] + lam * n_t, bas[1],
        svs[0], svs[1], svs[0], svs[1], BASE, lam, LEVER, 0.005, ant,
    )
    v = gtsam.Values()
    v.insert(K.X(0), POSE)
    v.insert(K.N(0), n_ref)
    v.insert(K.N(1), n_t)
    assert abs(f.unwhitenedError(v)[0]) < ZERO_ERROR_TOL_M
    v.update(K.X(0), POSE.retract(np.array([1e-3, 2e-3, -1e-3, 3.0, 2.0, -1.0])))
    _check_jacobians(f, v)


def test_biased_double_difference_pseudorange_zero_at_truth_with_jacobians():
    """The production cpgps code factor: DD(range) + (b_j - b_ref) with per-channel code biases (m)."""
    ant = _ant(POSE)
    svs = [ant + np.array(d) for d in ([1e7, -5e6, 1.8e7], [-8e6, 1.2e7, 1.6e7])]
    b_ref, b_j = 0.8, -1.3
    rov = [np.linalg.norm(svs[0] - ant) + b_ref, np.linalg.norm(svs[1] - ant) + b_j]
    bas = [np.linalg.norm(s - BASE) for s in svs]
    f = gnss.dd_pseudorange_biased(K.X(0), K.G(0, 0), K.G(0, 1), rov[0], bas[0], rov[1], bas[1],
                                   svs[0], svs[1], svs[0], svs[1], BASE, LEVER, 0.5, ant)
    v = gtsam.Values()
    v.insert(K.X(0), POSE)
    v.insert(K.G(0, 0), b_ref)
    v.insert(K.G(0, 1), b_j)
    assert abs(f.unwhitenedError(v)[0]) < ZERO_ERROR_TOL_M
    v.update(K.G(0, 1), b_j + 0.25)  # a bias change moves the double difference one for one
    assert f.unwhitenedError(v)[0] == pytest.approx(-0.25, abs=1e-6)  # this factor's error: measured - predicted
    v.update(K.X(0), POSE.retract(np.array([1e-3, 2e-3, -1e-3, 3.0, 2.0, -1.0])))
    _check_jacobians(f, v)


def test_baro_factor_is_geodetic_height_plus_error():
    lla = earth.ecef_to_geodetic(POSE.translation())
    b_m = 7.5
    z = lla[2] + b_m
    # Prior 100 m off horizontally: the error stays below a millimetre.
    prior_lat = lla[0] + 100.0 / 6.37e6
    f = baro.baro_factor(K.X(0), K.H(0), z, prior_lat, 0.1)
    v = gtsam.Values()
    v.insert(K.X(0), POSE)
    v.insert(K.H(0), float(baro.metres_to_clock_units(b_m)))
    assert abs(f.unwhitenedError(v)[0]) < 1e-3
    # Moving up by 5 m changes the error by 5 m.
    up = -earth.ned_to_ecef_matrix(lla[0], lla[1])[:, 2]
    v.update(K.X(0), gtsam.Pose3(POSE.rotation(), POSE.translation() + 5.0 * up))
    assert f.unwhitenedError(v)[0] == pytest.approx(5.0, abs=1e-3)
    h_moved = earth.ecef_to_geodetic(POSE.translation() + 5.0 * up)[2] + b_m
    assert f.unwhitenedError(v)[0] == pytest.approx(h_moved - z, abs=1e-3)
    # Jacobians at a point 30 m and a few mrad off, with another baro error.
    v.update(K.X(0), POSE.retract(np.array([2e-3, -1e-3, 3e-3, 20.0, -30.0, 10.0])))
    v.update(K.H(0), float(baro.metres_to_clock_units(-3.0)))
    _check_jacobians(f, v, tol=1e-6)


def test_row_factor_is_its_row_on_two_and_five_variables():
    """The fixed-ambiguity rows: sum a_i x_i - b ~ N(0, sigma^2), whatever the linearization point."""
    for n in (2, 5):
        keys = [K.N(i) for i in range(n)]
        a = np.arange(1.0, n + 1.0) * np.where(np.arange(n) % 2, -1.0, 1.0)
        at, v = gtsam.Values(), gtsam.Values()
        for i, key in enumerate(keys):
            linear.insert_double(at, key, 0.3 * i - 1.0)
            linear.insert_double(v, key, 2.0 - 0.7 * i)
        f = linear.row_factor(list(zip(keys, a)), 1.5, 0.01, at)
        r = float(a @ (2.0 - 0.7 * np.arange(n))) - 1.5
        assert f.error(v) == pytest.approx(0.5 * (r / 0.01) ** 2, rel=1e-9)


def test_block_factor_is_the_given_rows_on_four_and_five_variables():
    """More than three variables from Python: the auxiliary chain leaves exactly the rows."""
    rng = np.random.default_rng(3)
    for dims in ((6, 3, 3, 4), (6, 3, 3, 4, 2)):
        keys = [gtsam.symbol("a", i) for i in range(len(dims))]
        m = 7
        mats = [rng.standard_normal((m, d)) for d in dims]
        b = rng.standard_normal(m)
        at = gtsam.Values()
        for key, d in zip(keys, dims):
            at.insert(key, np.zeros(d))
        f = linear.block_factor(list(zip(keys, mats)), b, at)
        for _ in range(3):
            x = [rng.standard_normal(d) for d in dims]
            v = gtsam.Values()
            for key, xi in zip(keys, x):
                v.insert(key, xi)
            r = sum(a_ @ xi for a_, xi in zip(mats, x)) - b
            assert f.error(v) == pytest.approx(0.5 * r @ r, rel=1e-9)


def test_height_factor_is_the_terrain_height():
    tgt = earth.geodetic_to_ecef([0.615, -2.063, 800.0])
    h0, up = measurements.target_height(tgt)
    f = sar.height_factor(K.T(1), tgt, up, float(h0), 805.0, 10.0)
    v = gtsam.Values()
    v.insert(K.T(1), tgt + 5.0 * up)
    assert f.error(v) == pytest.approx(0.0, abs=1e-12)
    v.update(K.T(1), tgt + 25.0 * up)
    assert f.error(v) == pytest.approx(0.5 * 2.0**2, rel=1e-6)


def test_linear_process_factors_are_exact():
    v = gtsam.Values()
    v.insert(K.H(0), 2.0)
    v.insert(K.H(1), 1.5)
    f = linear.gauss_markov(K.H(0), K.H(1), 10.0, 100.0, 3.0)
    phi = np.exp(-0.1)
    expected = (1.5 - phi * 2.0) / (3.0 * np.sqrt(1 - phi**2))
    assert f.error(v) == pytest.approx(0.5 * expected**2, rel=1e-12)
    # Modulated (x = s(t) u): the previous value scaled by the sigma ratio, the step's noise at the new sigma.
    fm = linear.gauss_markov(K.H(0), K.H(1), 10.0, 100.0, 3.0, scale=1.2)
    assert fm.error(v) == pytest.approx(0.5 * ((1.5 - 1.2 * phi * 2.0) / (3.0 * np.sqrt(1 - phi**2))) ** 2, rel=1e-12)
    # The clock step is the exact two-state transition: error 0.5 w^T Q^-1 w, whatever the
    # linearization point of the containers.
    dt, s_b, s_d = 1.0, 0.009, 0.0355
    q = np.array([[s_b * dt + s_d * dt**3 / 3, s_d * dt**2 / 2], [s_d * dt**2 / 2, s_d * dt]])
    v2 = gtsam.Values()
    lp = gtsam.Values()
    for k, x in ((K.C(0), 1.0), (K.D(0), 0.5), (K.C(1), 1.6), (K.D(1), 0.45)):
        linear.insert_double(v2, k, x)
        linear.insert_double(lp, k, -3.0 * x + 0.7)
    w = np.array([1.6 - 1.0 - 0.5 * dt, 0.45 - 0.5])
    for at in (None, lp):
        fb, fd = linear.clock(K.C(0), K.D(0), K.C(1), K.D(1), dt, s_b, s_d, at)
        assert fb.error(v2) + fd.error(v2) == pytest.approx(0.5 * w @ np.linalg.solve(q, w), rel=1e-10)
    f4 = linear.four_key_factor([(K.C(0), 2.0), (K.D(0), -1.0), (K.C(1), 0.5), (K.D(1), 3.0)], 0.25, 0.1, lp)
    row = 2.0 * 1.0 - 0.5 + 0.5 * 1.6 + 3.0 * 0.45 - 0.25
    assert f4.error(v2) == pytest.approx(0.5 * (row / 0.1) ** 2, rel=1e-10)
    g1 = linear.gauss_markov(K.C(0), K.C(1), 10.0, 100.0, 3.0, at=lp)
    assert g1.error(v2) == pytest.approx(0.5 * ((1.6 - np.exp(-0.1) * 1.0) / (3.0 * np.sqrt(1 - np.exp(-0.2)))) ** 2,
                                         rel=1e-10)
    # Sigmas of 1e-10 (clock steps in seconds) stay soft models: GTSAM's smart Diagonal would
    # make them hard constraints, which Cholesky cannot eliminate.
    tiny = linear.gauss_markov(K.C(0), K.C(1), 1.0, 1e6, 1e-7, at=lp)
    assert np.isfinite(tiny.error(v2))
    assert not tiny.linearize(v2).get_model().isConstrained()
    assert not linear.diagonal([5e-9, 1.0]).isConstrained()
    p = linear.prior(K.T(1), [1.0, 2.0, 3.0], [1.0, 2.0, 4.0])
    v3 = gtsam.Values()
    v3.insert(K.T(1), np.array([2.0, 2.0, 5.0]))
    assert p.error(v3) == pytest.approx(0.5 * (1.0 + 0.25), rel=1e-12)


@pytest.mark.parametrize("t0", [100.0, 360.0])  # straight and level; inside a 1.5 deg/s turn
def test_preintegrated_imu_factor_zero_at_truth(u2_profile, t0):
    t1, rate = t0 + 1.0, 100.0
    k = u2_profile.kinematics(np.array([t0, 0.5 * (t0 + t1), t1]))
    n = int((t1 - t0) * rate)
    ts = t0 + np.arange(n + 1) / rate
    imu_inc = u2_profile.ideal_imu(rate, t_end_s=t1)
    sl = slice(int(t0 * rate), int(t1 * rate))
    mid = u2_profile.kinematics(0.5 * (ts[1:] + ts[:-1]))
    dth, dv = imu.earth_frame_increments(imu_inc.dtheta_b[sl], imu_inc.dv_b[sl], np.full(n, 1 / rate),
                                         mid.C_eb, mid.v_e, earth.OMEGA_IE_E)
    p = imu.plain_params(earth.gravity_ecef(k.r_e[1]), 1e-6, 1e-4)
    pim = imu.preintegrate(p, dth, dv, np.full(n, 1 / rate))
    f = imu.imu_factor_shared_bias(K.X(0), K.V(0), K.X(1), K.V(1), K.B(0), pim)
    v = gtsam.Values()
    v.insert(K.X(0), gtsam.Pose3(gtsam.Rot3(k.C_eb[0]), k.r_e[0]))
    v.insert(K.V(0), k.v_e[0])
    v.insert(K.X(1), gtsam.Pose3(gtsam.Rot3(k.C_eb[2]), k.r_e[2]))
    v.insert(K.V(1), k.v_e[2])
    v.insert(K.B(0), gtsam.imuBias.ConstantBias())
    err = f.unwhitenedError(v)
    # Measured: 2.4e-5 m and 3e-7 m/s in both cases (constant gravity over the second).
    assert np.max(np.abs(err[:3])) < 1e-8  # rotation (rad)
    assert np.max(np.abs(err[3:6])) < 1e-4  # position (m)
    assert np.max(np.abs(err[6:9])) < 1e-5  # velocity (m/s)
    # Jacobians at a non-trivial point: both poses, velocities and the bias moved.
    v.update(K.X(0), v.atPose3(K.X(0)).retract(np.array([1e-3, -2e-3, 1e-3, 2.0, -1.0, 0.5])))
    v.update(K.V(1), k.v_e[2] + np.array([0.3, -0.2, 0.1]))
    v.update(K.B(0), gtsam.imuBias.ConstantBias(np.array([1e-3, -2e-3, 5e-4]), np.array([1e-5, -2e-5, 3e-5])))
    _check_jacobians(f, v, tol=1e-4)


@pytest.mark.parametrize("t0", [100.0, 360.0])  # straight and level; inside a 1.5 deg/s turn
def test_coarse_samples_reproduce_the_preintegrated_increments(u2_profile, t0):
    """Two samples per block of 10 give GTSAM's rotation, velocity and position increments of the
    100 samples to 1e-8 (noisy increments, so the rates vary within a block); the noise
    covariance changes by the coarser discretisation only (under 2 %), and blocks of 1 are the
    samples themselves. Three intervals of 100, 37 and 163 samples are cut independently."""
    rate, n = 100.0, 100
    ts = t0 + np.arange(n + 1) / rate
    inc = u2_profile.ideal_imu(rate, t_end_s=t0 + 1.0)
    sl = slice(int(t0 * rate), int(t0 * rate) + n)
    rng = np.random.default_rng(5)
    mid = u2_profile.kinematics(0.5 * (ts[1:] + ts[:-1]))
    dth, dv = imu.earth_frame_increments(inc.dtheta_b[sl] + rng.normal(0, 1e-5, (n, 3)),
                                         inc.dv_b[sl] + rng.normal(0, 1e-3, (n, 3)), np.full(n, 1 / rate),
                                         mid.C_eb, mid.v_e, earth.OMEGA_IE_E)
    p = imu.plain_params(earth.gravity_ecef(mid.r_e[n // 2]), 1e-4, 1e-3)
    fine = imu.preintegrate(p, dth, dv, np.full(n, 1 / rate))
    for block, steps in ((1, 100), (10, 20), (7, 30)):  # 7: 14 blocks of 7 and one of 2
        acc, gyro, dt, counts = imu.coarse_samples(dth, dv, np.full(n, 1 / rate), [n], block)
        assert counts.tolist() == [steps] and dt.size == steps and dt.sum() == pytest.approx(1.0, abs=1e-12)
        co = imu.preintegrate_samples(p, acc, gyro, dt)
        # GTSAM integrates the rotation's tangent vector to first order per step: 1.3e-10 rad in the turn.
        assert np.max(np.abs(gtsam.Rot3.Logmap(fine.deltaRij().between(co.deltaRij())))) < 1e-9
        np.testing.assert_allclose(co.deltaPij(), fine.deltaPij(), rtol=0, atol=1e-8)  # measured 1.8e-10 m
        np.testing.assert_allclose(co.deltaVij(), fine.deltaVij(), rtol=0, atol=1e-8)
        np.testing.assert_allclose(np.diag(co.preintMeasCov()), np.diag(fine.preintMeasCov()),
                                   rtol=0 if block == 1 else 0.02)
    acc, gyro, dt, counts = imu.coarse_samples(np.tile(dth, (3, 1)), np.tile(dv, (3, 1)), np.full(3 * n, 1 / rate),
                                               [100, 37, 163], 10)
    assert counts.tolist() == [20, 8, 34]  # 37 = 3 x 10 + 7; 163 = 16 x 10 + 3
    np.testing.assert_allclose(np.add.reduceat(dt, [0, 20, 28]), [1.0, 0.37, 1.63], rtol=1e-12)
    # A block of one sample stays that sample.
    acc, gyro, dt, counts = imu.coarse_samples(dth[:11], dv[:11], np.full(11, 1 / rate), [11], 10)
    assert counts.tolist() == [3]
    np.testing.assert_allclose(acc[-1], dv[10] * rate, rtol=1e-12)
    np.testing.assert_allclose(gyro[-1], dth[10] * rate, rtol=1e-12)


def test_preintegration_chained_over_a_60_s_coast(u2_profile):
    """Sixty 1 s preintegrations chained from the true state (noiseless IMU, through
    the 310 s roll-in) stay within 0.1 m and 1 mm/s of truth: gravity and Earth
    rate are right in ECEF. Measured: 1.5e-3 m and 1.9e-5 m/s."""
    rate, t0, t1 = 100.0, 290.0, 350.0
    inc = u2_profile.ideal_imu(rate, t_end_s=t1)
    k0 = u2_profile.kinematics([t0])
    state = gtsam.NavState(gtsam.Rot3(k0.C_eb[0]), k0.r_e[0], k0.v_e[0])
    zero = gtsam.imuBias.ConstantBias()
    for s in range(int(t0), int(t1)):
        ts = s + np.arange(int(rate) + 1) / rate
        mid = u2_profile.kinematics(0.5 * (ts[1:] + ts[:-1]))
        sl = slice(int(s * rate), int((s + 1) * rate))
        dth, dv = imu.earth_frame_increments(inc.dtheta_b[sl], inc.dv_b[sl], np.full(100, 0.01), mid.C_eb, mid.v_e, earth.OMEGA_IE_E)
        g_mid = earth.gravity_ecef(u2_profile.kinematics([s + 0.5]).r_e[0])
        pim = imu.preintegrate(imu.plain_params(g_mid, 1e-6, 1e-4), dth, dv, np.full(100, 0.01))
        state = pim.predict(state, zero)
    k1 = u2_profile.kinematics([t1])
    assert np.linalg.norm(state.position() - k1.r_e[0]) < 0.1
    assert np.linalg.norm(state.velocity() - k1.v_e[0]) < 1e-3
