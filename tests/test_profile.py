import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgsar.models import earth
from fgsar.scenario.profile import FlightProfile, InitialState, Segment

# Finite-difference tolerances: 4th-order central differences of the
# dense-output position with a 0.05 s step (truncation inside the 3 s fighter
# roll-ins ~3e-6 m/s^2, round-off of 6,400 km positions ~3e-7 m/s^2);
# attitude rates from central differences with Richardson extrapolation.
ACCEL_FD_TOL_MPS2 = 2e-5
VEL_FD_TOL_MPS = 5e-6
RATE_FD_TOL_RPS = 5e-9
SAMPLE_TIMES_S = np.concatenate([np.linspace(1.0, 3698.0, 301), [315.0, 318.5, 432.0, 2640.0, 2925.0]])


def _fd_checks(profile, t):
    h = 0.05
    r = [profile.kinematics(t + k * h).r_e for k in (-2, -1, 0, 1, 2)]
    a_fd = (-r[4] + 16 * r[3] - 30 * r[2] + 16 * r[1] - r[0]) / (12 * h**2)
    v_fd = (-r[4] + 8 * r[3] - 8 * r[1] + r[0]) / (12 * h)
    kin = profile.kinematics(t)
    g_e = earth.gravity_ecef(kin.r_e)
    f_e_fd = a_fd + 2 * np.cross(earth.OMEGA_IE_E, kin.v_e) - g_e
    f_e = np.einsum("nij,nj->ni", kin.C_eb, kin.f_ib_b)

    def central_rate(hr):
        # The relative rotation from t - h to t + h, in the body frame at t - h;
        # divided by 2h it equals omega_eb_b(t) to second order in h.
        c_minus = profile.kinematics(t - hr).C_eb
        c_plus = profile.kinematics(t + hr).C_eb
        return Rotation.from_matrix(np.einsum("nji,njk->nik", c_minus, c_plus)).as_rotvec() / (2 * hr)

    w_eb_b = (4.0 * central_rate(0.005) - central_rate(0.01)) / 3.0  # Richardson: 4th order
    w_ib_b_fd = w_eb_b + np.einsum("nji,j->ni", kin.C_eb, earth.OMEGA_IE_E)
    return kin, v_fd, f_e, f_e_fd, w_ib_b_fd


@pytest.mark.parametrize("which", ["u2", "fighter"])
def test_imu_outputs_match_finite_differences_of_trajectory(which, u2_profile, fighter_profile):
    profile = u2_profile if which == "u2" else fighter_profile
    t = SAMPLE_TIMES_S[SAMPLE_TIMES_S < profile.duration_s - 1.0]
    kin, v_fd, f_e, f_e_fd, w_fd = _fd_checks(profile, t)
    assert np.max(np.abs(v_fd - kin.v_e)) < VEL_FD_TOL_MPS
    assert np.max(np.abs(f_e_fd - f_e)) < ACCEL_FD_TOL_MPS2
    assert np.max(np.abs(w_fd - kin.omega_ib_b)) < RATE_FD_TOL_RPS


def test_increments_are_integrals_of_rates(u2_profile):
    imu = u2_profile.ideal_imu(100.0, t_end_s=500.0)
    assert imu.dtheta_b.shape == (50000, 3)
    # Simpson's rule on the analytic rates (error dt^4/2880 times the fourth
    # derivative) against the generator's Gauss-Legendre increments.
    k0 = u2_profile.kinematics(imu.t_s[:-1])
    k1 = u2_profile.kinematics(imu.t_s[1:])
    km = u2_profile.kinematics(0.5 * (imu.t_s[1:] + imu.t_s[:-1]))
    dt = 0.01
    dtheta = dt * (k0.omega_ib_b + 4 * km.omega_ib_b + k1.omega_ib_b) / 6
    dv = dt * (k0.f_ib_b + 4 * km.f_ib_b + k1.f_ib_b) / 6
    np.testing.assert_allclose(imu.dtheta_b, dtheta, atol=1e-15)
    np.testing.assert_allclose(imu.dv_b, dv, atol=1e-11)


def test_u2_profile_geometry(u2_scenario, u2_profile):
    assert u2_profile.duration_s == pytest.approx(3700.0)
    assert len(u2_scenario.segments) == 10
    assert u2_scenario.analysis_window_s == (0.0, 1200.0)
    kin = u2_profile.kinematics(np.array([0.0, 300.0, 445.0, 1175.0, 2629.0, 2935.0, 3700.0]))
    heading_deg = np.degrees(kin.euler_rad[:, 2])
    np.testing.assert_allclose(np.abs(heading_deg[[0, 1, 3]]), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(heading_deg[2]), 180.0, atol=1e-9)
    np.testing.assert_allclose(kin.lla[:5, 2], 65000 * 0.3048, atol=1e-6)
    np.testing.assert_allclose(kin.lla[5:, 2], 66000 * 0.3048, atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(kin.v_n, axis=1), 183.0, atol=1e-9)


def test_controls_are_smooth_across_segment_boundaries(fighter_profile):
    p = fighter_profile
    eps = 1e-7
    boundaries = p._breaks[1:-1]
    left, right = p.kinematics(boundaries - eps), p.kinematics(boundaries + eps)
    # Continuous specific force and body rate (C2 ramps): the jump over 2e-7 s is tiny.
    assert np.max(np.abs(left.f_ib_b - right.f_ib_b)) < 1e-4
    assert np.max(np.abs(left.omega_ib_b - right.omega_ib_b)) < 1e-6


def test_fighter_profile_reaches_sixty_degree_bank(fighter_profile):
    t = np.linspace(0, fighter_profile.duration_s, 20001)
    roll = fighter_profile.kinematics(t).euler_rad[:, 0]
    assert np.degrees(np.max(np.abs(roll))) == pytest.approx(60.0, abs=1e-6)


def test_invalid_segments_rejected():
    init = InitialState(0.5, 0.1, 1000.0, 0.0, 100.0)
    with pytest.raises(ValueError):
        Segment("loop", 10.0)
    with pytest.raises(ValueError):
        Segment("straight", -1.0)
    with pytest.raises(ValueError):
        FlightProfile(init, [Segment("speed", 10.0, -200.0)])
    with pytest.raises(ValueError):
        FlightProfile(init, [Segment("straight", 10.0)]).kinematics([20.0])
