"""INS preintegration between keyframes with ECEF poses.

GTSAM's preintegration assumes a non-rotating navigation frame with constant
gravity. Measured on GTSAM 4.3 (``tests/test_factors.py``), with the ideal
IMU of the U-2 profile over one second:

- ``setOmegaCoriolis(omega_ie_e)`` corrects the rotation but over-corrects
  position and velocity (1.3 cm and 2.7 cm/s of error in 1 s with it, as
  much as without it, with the sign flipped), so it is not used. Instead the
  Earth rate and the Coriolis acceleration are removed from the increments
  before preintegration, with the attitude and velocity of the INS solution
  (the graph's initial values): ``dtheta - C_be omega_ie dt`` and
  ``dv - C_be (2 omega_ie x v_e) dt``. The error of that compensation is of
  order ``2 omega_ie dv_e dt``: 1.5e-5 m/s per second for a 0.1 m/s velocity
  error of the INS, far below the sensor noise.
- GTSAM holds the specific force fixed in the body frame at the start of each
  sample: in a 1.5 deg/s turn that is a forward error of ``omega x f dt / 2``
  (6e-4 m/s per second). The increments are therefore resolved at the start
  of the sample first, ``dv + dtheta x dv / 2`` (the rotation term of the
  strapdown mechanization), which brings the one-second error to 2e-5 m and
  3e-7 m/s.
- Gravity (gravitation plus centrifugal, WGS-84) is set per interval at its
  mid-point; its direction turns by about 3e-5 rad per second of flight.
"""

from __future__ import annotations

import gtsam
import numpy as np


def plain_params(gravity_e, gyro_arw_rad_per_rts, accel_vrw_mps_per_rts, integration_sigma_m=1e-6,
                 gyro_extra_psd=None, accel_extra_psd=None):
    """Parameters for ``ImuFactor`` (bias held by a separate variable, no bias random walk).

    ``gyro_extra_psd`` (rad^2/s), ``accel_extra_psd`` (m^2/s^3): optional (3,) white-noise PSDs
    per body axis added to the sensors' noise (errors an estimator models as white over the
    interval, e.g. scale factor and misalignment while manoeuvring).
    """
    p = gtsam.PreintegrationParams(np.asarray(gravity_e, dtype=float))
    gyro = np.full(3, gyro_arw_rad_per_rts**2) + (0.0 if gyro_extra_psd is None else np.asarray(gyro_extra_psd, float))
    acc = np.full(3, accel_vrw_mps_per_rts**2) + (0.0 if accel_extra_psd is None else np.asarray(accel_extra_psd, float))
    p.setGyroscopeCovariance(np.diag(gyro))
    p.setAccelerometerCovariance(np.diag(acc))
    p.setIntegrationCovariance(np.eye(3) * integration_sigma_m**2)
    return p


def earth_frame_increments(dtheta_b, dv_b, dt_s, C_eb, v_e, omega_ie_e):
    """Increments relative to ECEF, resolved at the start of each sample.

    Parameters
    ----------
    dtheta_b, dv_b : (n, 3)  IMU increments (rad, m/s)
    dt_s : (n,)
    C_eb : (n, 3, 3), v_e : (n, 3)  attitude and velocity (INS solution) during each sample
    omega_ie_e : (3,)  Earth rate in ECEF
    """
    dt = np.asarray(dt_s, dtype=float)[:, None]
    c_be = np.swapaxes(np.asarray(C_eb, dtype=float), -1, -2)
    w_ie_b = np.einsum("nij,j->ni", c_be, omega_ie_e)
    cor_b = np.einsum("nij,nj->ni", c_be, 2.0 * np.cross(omega_ie_e, v_e))
    dth = np.asarray(dtheta_b, dtype=float) - w_ie_b * dt
    dv = np.asarray(dv_b, dtype=float) - cor_b * dt
    return dth, dv + 0.5 * np.cross(dth, dv)


def preintegrate(params, dtheta_b, dv_b, dt_s, bias=None):
    """Preintegrate Earth-frame increments (from :func:`earth_frame_increments`).

    Each increment enters as its mean rate and mean specific force over the
    sample, the measurement GTSAM's ``integrateMeasurement`` holds constant
    over ``dt`` (about 8 us per sample from Python).
    """
    bias = gtsam.imuBias.ConstantBias() if bias is None else bias
    pim = gtsam.PreintegratedImuMeasurements(params, bias)
    dt = np.asarray(dt_s, dtype=float)
    acc = np.asarray(dv_b, dtype=float) / dt[:, None]
    gyro = np.asarray(dtheta_b, dtype=float) / dt[:, None]
    for a, w, h in zip(acc, gyro, dt):
        pim.integrateMeasurement(a, w, float(h))
    return pim


def imu_factor_shared_bias(x_i, v_i, x_j, v_j, b, pim):
    """An ImuFactor whose bias is a (segment-wise constant) variable shared by several intervals."""
    return gtsam.ImuFactor(x_i, v_i, x_j, v_j, b, pim)
