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
  100 Hz. :func:`raw_blocks` and :func:`block_samples` (the graph's option
  ``imu_block_samples``; :func:`coarse_samples` for increments already compensated)
  hand GTSAM two samples per block of increments instead, chosen so that GTSAM's own
  update reproduces the block's rotation, velocity and position increments (its
  kinematics are exact for a measurement held constant over a step); the Earth-rate,
  Coriolis and sculling compensation is applied to the block to first order, and the
  discretisation of the noise propagation and of the bias Jacobians changes (0.07 %
  of the covariance's diagonal at blocks of ten, measured).
"""

from __future__ import annotations

from dataclasses import dataclass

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
    cor_b = np.einsum("nij,nj->ni", c_be, 2.0 * _cross(omega_ie_e, v_e))
    dth = np.asarray(dtheta_b, dtype=float) - w_ie_b * dt
    dv = np.asarray(dv_b, dtype=float) - cor_b * dt
    return dth, dv + 0.5 * _cross(dth, dv)


@dataclass
class RawBlocks:
    """The guess-independent part of the coarse samples of consecutive intervals
    (:func:`raw_blocks`); per block (arrays over blocks, interval ``i``'s blocks
    ``first[i] : first[i] + per_interval[i]``)."""

    per_interval: np.ndarray  # blocks per interval
    first: np.ndarray  # each interval's first block
    two: np.ndarray  # blocks of two or more samples (two coarse samples; else one)
    T: np.ndarray  # block duration (s), and of its halves
    T1: np.ndarray
    T2: np.ndarray
    U0: np.ndarray  # velocity increment (m/s) in the block's start frame, uncompensated
    M0: np.ndarray  # its position increment beyond the start velocity (m)
    QU: np.ndarray  # first moments (m/s s, m s) for the Earth-rate compensation
    QM: np.ndarray
    Th: np.ndarray  # sum R_i dtheta_i dt_i (rad s) and its moment (rad s^2), for the sculling term
    ThM: np.ndarray
    R2: np.ndarray  # (nb, 3, 3) the second half's start attitude in the block's frame
    g1: np.ndarray  # the halves' rates (rad/s), uncompensated
    g2: np.ndarray
    rot_start: np.ndarray  # (nb, 3, 3) the block's start attitude in its interval's start frame
    s_mid: np.ndarray  # velocity from specific force (m/s) from the interval's start to the block's middle,
    t_mid: np.ndarray  # interval-start frame, and the time (s)


def raw_blocks(dtheta_b, dv_b, dt_s, counts, block):
    """Blocks of ``block`` increments of consecutive intervals of ``counts`` samples, reduced to
    what :func:`block_samples` needs (vectorized over intervals; the last block of an interval
    may be shorter).

    ``dtheta_b, dv_b`` (N, 3) are increments (rad, m/s) with the velocity increment resolved at
    each sample's start (``dv + dtheta x dv / 2``), ``dt_s`` (N,). They are rotated to the block's
    start with the composite rotations; ``U0 = sum u_i`` and ``M0 = sum_i (sum_{j<i} u_j +
    u_i / 2) dt_i`` are the velocity and position the block adds, as GTSAM's update adds them
    sample by sample (``v += R a dt``, ``p += v dt + R a dt^2 / 2``). The first moments carry
    what the Earth-rate, Coriolis and sculling compensation changes, to first order.
    """
    dth = np.asarray(dtheta_b, dtype=float)
    dv = np.asarray(dv_b, dtype=float)
    dt = np.asarray(dt_s, dtype=float)
    counts = np.asarray(counts, dtype=int)
    if np.any(counts < 1) or counts.sum() != dt.size:
        raise ValueError("raw_blocks: every interval needs at least one sample, and the counts must add up")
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
    th = np.einsum("bjik,bjk->bji", R[:, :block], w_pad) * dt_pad[..., None]

    def moment(x):  # sum_i (sum_{j<i} x_j + x_i / 2) dt_i over each block
        return (((np.cumsum(x, axis=1) - x) + 0.5 * x) * dt_pad[..., None]).sum(axis=1)

    tau = (np.cumsum(dt_pad, axis=1) - 0.5 * dt_pad)[..., None]  # each slot's middle from the block's start
    T = dt_pad.sum(axis=1)
    half = (length + 1) // 2  # slots in the first half
    T1 = (dt_pad * (slot[None, :] < half[:, None])).sum(axis=1)
    R2 = R[np.arange(nblk), half]
    R_end = R[:, block]
    logs = _so3_log(np.concatenate([R2, np.swapaxes(R2, -1, -2) @ R_end]))
    two = length >= 2
    with np.errstate(divide="ignore", invalid="ignore"):  # one-sample blocks: no second half
        g1, g2 = logs[:nblk] / T1[:, None], logs[nblk:] / (T - T1)[:, None]
    # Each block's start in its interval's start frame (a scan over the blocks), and the
    # specific force's velocity to its middle.
    U0 = u.sum(axis=1)
    rot_start = np.empty((nblk, 3, 3))
    rot_start[first_blk] = np.eye(3)
    j_blk = np.arange(nblk) - np.repeat(first_blk, blocks_per)
    for j in range(1, int(blocks_per.max())):
        idx = np.flatnonzero(j_blk == j)
        rot_start[idx] = rot_start[idx - 1] @ R_end[idx - 1]
    dvel = np.einsum("nij,nj->ni", rot_start, U0)
    c = np.cumsum(dvel, axis=0)
    base = np.repeat((c - dvel)[first_blk], blocks_per, axis=0)
    ct = np.cumsum(T)
    tbase = np.repeat((ct - T)[first_blk], blocks_per)
    return RawBlocks(per_interval=blocks_per, first=first_blk, two=two, T=T, T1=T1, T2=T - T1, U0=U0, M0=moment(u),
                     QU=(tau * u).sum(axis=1), QM=moment(tau * u), Th=th.sum(axis=1), ThM=moment(th), R2=R2,
                     g1=g1, g2=g2, rot_start=rot_start, s_mid=c - dvel - base + 0.5 * dvel,
                     t_mid=ct - T - tbase + 0.5 * T)


def block_samples(raw: RawBlocks, sel, w_s, c_b):
    """Two samples per block (one for a one-sample block) for ``integrateMeasurement``, whose
    update reproduces the block's compensated rotation, velocity and position increments.

    ``sel``: the blocks (index array or slice); ``w_s`` (n, 3): the Earth rate in each block's
    start frame (rad/s), removed from the rates; ``c_b`` (n, 3): the Coriolis acceleration
    ``2 omega x v`` there (m/s^2), removed from the specific force. The compensated increments are
    ``U = U0 - w x QU - c T - Th x c / 2`` and ``M = M0 - w x QM - c T^2 / 2 - ThM x c / 2`` (first
    order in the compensation, which is 7e-5 rad/s and 0.03 m/s^2 at most), split between the
    halves as ``x1 = (M - U T2 / 2) / (T / 2)``, ``x2 = U - x1``. Returns ``(acc, gyro, dt,
    U)``: the samples' specific force (m/s^2) and rate (rad/s) in their start frames, their
    durations, and each block's compensated velocity increment.
    """
    T, T1, T2, two = raw.T[sel], raw.T1[sel], raw.T2[sel], raw.two[sel]
    U = raw.U0[sel] - _cross(w_s, raw.QU[sel]) - c_b * T[:, None] - 0.5 * _cross(raw.Th[sel], c_b)
    M = (raw.M0[sel] - _cross(w_s, raw.QM[sel]) - c_b * (0.5 * T**2)[:, None]
         - 0.5 * _cross(raw.ThM[sel], c_b))
    x1 = (M - 0.5 * U * T2[:, None]) / (0.5 * T)[:, None]
    R2t = np.swapaxes(raw.R2[sel], -1, -2)
    w2 = np.einsum("nij,nj->ni", R2t, w_s)
    y2 = np.einsum("nij,nj->ni", R2t, U - x1)
    with np.errstate(divide="ignore", invalid="ignore"):  # one-sample blocks: no second half
        # The second half starts where the compensated first half ends: rotated back by w T1.
        acc = np.stack([x1 / T1[:, None], (y2 + T1[:, None] * _cross(w2, y2)) / T2[:, None]], axis=1)
        # The rates less the Earth rate: log(exp(-w T) exp(g T)) / T = g - w - T (w x g) / 2.
        g1, g2 = raw.g1[sel], raw.g2[sel]
        gyro = np.stack([g1 - w_s - 0.5 * T1[:, None] * _cross(w_s, g1),
                         g2 - w2 - 0.5 * T2[:, None] * _cross(w2, g2)], axis=1)
    out_dt = np.stack([T1, T2], axis=1)
    if np.all(two):
        return acc.reshape(-1, 3), gyro.reshape(-1, 3), out_dt.reshape(-1), U
    keep = np.stack([np.ones(T.size, bool), two], axis=1).reshape(-1)
    return acc.reshape(-1, 3)[keep], gyro.reshape(-1, 3)[keep], out_dt.reshape(-1)[keep], U


def coarse_samples(dtheta_b, dv_b, dt_s, counts, block):
    """Fewer, equivalent samples for ``integrateMeasurement`` of increments already compensated
    (:func:`earth_frame_increments`; :func:`raw_blocks`, :func:`block_samples` with nothing to remove): ``(acc, gyro, dt, counts)``
    with the samples per interval. ``block`` 1: every sample as it is."""
    dth = np.asarray(dtheta_b, dtype=float)
    dv = np.asarray(dv_b, dtype=float)
    dt = np.asarray(dt_s, dtype=float)
    if block == 1:
        return dv / dt[:, None], dth / dt[:, None], dt, np.asarray(counts, int)
    raw = raw_blocks(dth, dv, dt, counts, block)
    zero = np.zeros((raw.T.size, 3))
    acc, gyro, out_dt, _ = block_samples(raw, slice(None), zero, zero)
    return acc, gyro, out_dt, np.add.reduceat(np.where(raw.two, 2, 1), raw.first)


def _cross(a, b):
    """Cross product on the last axis (``numpy.cross`` costs 30 us on a few vectors)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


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
    dt = np.asarray(dt_s, dtype=float)
    return preintegrate_samples(params, np.asarray(dv_b, dtype=float) / dt[:, None],
                                np.asarray(dtheta_b, dtype=float) / dt[:, None], dt, bias)


def imu_factor_shared_bias(x_i, v_i, x_j, v_j, b, pim):
    """An ImuFactor whose bias is a (segment-wise constant) variable shared by several intervals."""
    return gtsam.ImuFactor(x_i, v_i, x_j, v_j, b, pim)
