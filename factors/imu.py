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
- Each ``integrateMeasurement`` call costs about 8 us from Python, 100 a second at
  100 Hz. :func:`coarse_samples` hands GTSAM two samples per block of ``block``
  increments instead, chosen so that GTSAM's own update reproduces the block's
  rotation, velocity and position increments exactly (its kinematics are exact for
  a measurement held constant over a step); only the discretisation of the noise
  propagation and of the bias Jacobians changes (relative O(1 / steps^2)).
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


def coarse_samples(dtheta_b, dv_b, dt_s, counts, block):
    """Fewer, equivalent samples for ``integrateMeasurement``, vectorized over intervals.

    ``dtheta_b, dv_b`` (N, 3) are Earth-frame increments (:func:`earth_frame_increments`, the
    velocity increment resolved at each sample's start), ``dt_s`` (N,), for consecutive
    intervals of ``counts`` samples each. Each interval is cut into blocks of ``block`` samples
    (the last may be shorter); a block of L >= 2 samples becomes two samples (its first
    ceil(L / 2) increments and the rest) whose rates are the halves' composite rotations and
    whose specific forces make GTSAM's update (``v += R a dt``, ``p += v dt + R a dt^2 / 2``)
    give the block's velocity and position increments exactly: with ``u_i`` each increment
    rotated to the block's start, ``U = sum u_i`` and ``M = sum_i (sum_{j<i} u_j + u_i / 2) dt_i``
    the velocity and position it adds, the halves' increments are ``x1 = (M - U T2 / 2) / (T / 2)``
    and ``x2 = U - x1``. Returns ``(acc, gyro, dt, counts)``: the samples' specific force
    (m/s^2) and rate (rad/s) in their body frames, their durations and the count per interval.
    """
    dth = np.asarray(dtheta_b, dtype=float)
    dv = np.asarray(dv_b, dtype=float)
    dt = np.asarray(dt_s, dtype=float)
    counts = np.asarray(counts, dtype=int)
    if np.any(counts < 1) or counts.sum() != dt.size:
        raise ValueError("coarse_samples: every interval needs at least one sample, and the counts must add up")
    if block == 1:  # every sample as it is
        return dv / dt[:, None], dth / dt[:, None], dt, counts
    # Blocks, padded to ``block`` slots (identity rotation, no increment, no time in the pads).
    blocks_per = -(-counts // block)
    nblk = int(blocks_per.sum())
    first_blk = np.cumsum(blocks_per) - blocks_per
    slot = np.arange(block)
    if np.all(counts % block == 0):  # whole blocks only (the usual case): a reshape
        length = np.full(nblk, block)
        w_pad, dv_pad, dt_pad = dth.reshape(nblk, block, 3), dv.reshape(nblk, block, 3), dt.reshape(nblk, block)
    else:
        owner = np.repeat(np.arange(counts.size), blocks_per)
        start = (np.cumsum(counts) - counts)[owner] + (np.arange(nblk) - first_blk[owner]) * block
        length = np.minimum(block, np.cumsum(counts)[owner] - start)
        valid = slot[None, :] < length[:, None]
        idx = np.where(valid, start[:, None] + slot[None, :], 0)
        w_pad = np.where(valid[..., None], dth[idx], 0.0)
        dv_pad = np.where(valid[..., None], dv[idx], 0.0)
        dt_pad = np.where(valid, dt[idx], 0.0)
    E = _so3_exp(w_pad)
    R = np.empty((nblk, block + 1, 3, 3))  # from the block's start to each slot's start; R[:, block] its end
    R[:, 0] = np.eye(3)
    for j in range(block):
        R[:, j + 1] = R[:, j] @ E[:, j]
    u = np.einsum("bjik,bjk->bji", R[:, :block], dv_pad)
    U = u.sum(axis=1)
    M = (((np.cumsum(u, axis=1) - u) + 0.5 * u) * dt_pad[..., None]).sum(axis=1)
    T = dt_pad.sum(axis=1)
    half = (length + 1) // 2  # slots in the first half
    T1 = (dt_pad * (slot[None, :] < half[:, None])).sum(axis=1)
    T2 = T - T1
    x1 = (M - 0.5 * U * T2[:, None]) / (0.5 * T)[:, None]
    x2 = U - x1
    R2 = R[np.arange(nblk), half]
    R_end = R[:, block]
    logs = _so3_log(np.concatenate([R2, np.swapaxes(R2, -1, -2) @ R_end]))
    acc2 = np.einsum("nji,nj->ni", R2, x2)
    with np.errstate(divide="ignore", invalid="ignore"):  # one-sample blocks: no second half
        # (sample, block, 3): the halves' specific forces and rates in their body frames
        acc = np.stack([x1 / T1[:, None], acc2 / T2[:, None]], axis=1)
        gyro = np.stack([logs[:nblk] / T1[:, None], logs[nblk:] / T2[:, None]], axis=1)
    out_dt = np.stack([T1, T2], axis=1)
    if np.all(length >= 2):
        return acc.reshape(-1, 3), gyro.reshape(-1, 3), out_dt.reshape(-1), 2 * blocks_per
    keep = np.stack([np.ones(nblk, bool), length >= 2], axis=1).reshape(-1)
    nb = np.where(length >= 2, 2, 1)
    return (acc.reshape(-1, 3)[keep], gyro.reshape(-1, 3)[keep], out_dt.reshape(-1)[keep],
            np.add.reduceat(nb, first_blk))


def _so3_exp(w):
    """Rotation matrices of rotation vectors ``w`` (..., 3): Rodrigues,
    ``cos th I + sin th / th [w x] + (1 - cos th) / th^2 w w'`` (series below 1e-4 rad)."""
    th2 = np.einsum("...i,...i->...", w, w)[..., None, None]
    small = th2 < 1e-8
    th = np.sqrt(th2)
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / safe**2)
    R = b * (w[..., :, None] * w[..., None, :])
    aw = a[..., 0] * w
    R[..., 0, 1] -= aw[..., 2]
    R[..., 0, 2] += aw[..., 1]
    R[..., 1, 2] -= aw[..., 0]
    R[..., 1, 0] += aw[..., 2]
    R[..., 2, 0] -= aw[..., 1]
    R[..., 2, 1] += aw[..., 0]
    R += (1.0 - b * th2) * np.eye(3)
    return R


def _so3_log(R):
    """Rotation vectors (..., 3) of rotation matrices ``R`` with angles below pi / 2 (the
    rotation over a part of a second)."""
    v = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s2 = np.einsum("...i,...i->...", v, v)[..., None]
    small = s2 < 1e-12
    s = np.sqrt(np.where(small, 1.0, s2))
    return v * np.where(small, 1.0 + s2 / 6.0, np.arcsin(np.minimum(s, 1.0)) / s)


def preintegrate_samples(params, acc, gyro, dt_s, bias=None):
    """Preintegrate samples of specific force (m/s^2) and rate (rad/s) held over ``dt_s``
    (:func:`coarse_samples`)."""
    bias = gtsam.imuBias.ConstantBias() if bias is None else bias
    pim = gtsam.PreintegratedImuMeasurements(params, bias)
    for a, w, h in zip(np.asarray(acc, float), np.asarray(gyro, float), np.asarray(dt_s, float)):
        pim.integrateMeasurement(a, w, float(h))
    return pim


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
