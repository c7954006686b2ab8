import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgsar.models import strapdown

# Acceptance (issue 2): ideal 100 Hz IMU, true initial state, whole 3,700 s.
POS_TOL_M = 1.0
VEL_TOL_MPS = 0.01
ATT_TOL_RAD = 1e-6


def _free_inertial_errors(profile, rate_hz=100.0):
    imu = profile.ideal_imu(rate_hz)
    k0 = profile.kinematics([0.0])
    state = strapdown.NavState.from_ecef(0.0, k0.r_e, k0.v_e, k0.C_eb)
    _, hist = strapdown.integrate(state, imu.t_s, imu.dtheta_b, imu.dv_b, history=True)
    t = imu.t_s[1:]
    step = max(1, int(rate_hz // 10))  # compare at 10 Hz
    truth = profile.kinematics(t[::step])
    dr = np.linalg.norm(hist.r_e[0, ::step] - truth.r_e, axis=1)
    dv = np.linalg.norm(hist.v_e[0, ::step] - truth.v_e, axis=1)
    rel = np.einsum("nji,njk->nik", truth.C_eb, hist.C_eb[0, ::step])
    datt = np.linalg.norm(Rotation.from_matrix(rel).as_rotvec(), axis=1)
    return t[-1], dr, dv, datt


@pytest.mark.parametrize("which", ["u2", "fighter"])
def test_free_inertial_ideal_imu_stays_on_truth(which, u2_profile, fighter_profile):
    profile = u2_profile if which == "u2" else fighter_profile
    t_end, dr, dv, datt = _free_inertial_errors(profile)
    assert t_end == pytest.approx(profile.duration_s, abs=0.01)
    assert dr.max() < POS_TOL_M, f"max position error {dr.max():.3e} m"
    assert dv.max() < VEL_TOL_MPS, f"max velocity error {dv.max():.3e} m/s"
    assert datt.max() < ATT_TOL_RAD, f"max attitude error {datt.max():.3e} rad"


def test_block_splitting_and_batching_do_not_change_the_result(u2_profile):
    imu = u2_profile.ideal_imu(100.0, t_end_s=200.0)
    k0 = u2_profile.kinematics([0.0])
    state = strapdown.NavState.from_ecef(0.0, k0.r_e, k0.v_e, k0.C_eb)
    whole = strapdown.integrate(state, imu.t_s, imu.dtheta_b, imu.dv_b, block_s=60.0)
    # Step-by-step in 1 s calls (as an EKF does between measurements), two runs at once.
    s = strapdown.NavState(
        0.0, np.repeat(state.r_e, 2, 0), np.repeat(state.v_e, 2, 0), np.repeat(state.C_eb, 2, 0),
        np.zeros((2, 3)), np.zeros((2, 3)),
    )
    for k in range(0, 20000, 100):
        sl = slice(k, k + 100)
        s = strapdown.integrate(
            s, imu.t_s[k : k + 101], np.repeat(imu.dtheta_b[None, sl], 2, 0), np.repeat(imu.dv_b[None, sl], 2, 0)
        )
    np.testing.assert_allclose(s.r_e, np.repeat(whole.r_e, 2, 0), atol=1e-6)
    np.testing.assert_allclose(s.v_e, np.repeat(whole.v_e, 2, 0), atol=1e-8)
    np.testing.assert_allclose(s.C_eb, np.repeat(whole.C_eb, 2, 0), atol=1e-12)


def test_rejects_mismatched_times(u2_profile):
    k0 = u2_profile.kinematics([0.0])
    state = strapdown.NavState.from_ecef(0.0, k0.r_e, k0.v_e, k0.C_eb)
    with pytest.raises(ValueError):
        strapdown.integrate(state, np.arange(5) * 0.01, np.zeros((1, 3, 3)), np.zeros((1, 3, 3)))
