"""Attitude helpers that scipy's ``Rotation`` does not cover at the speed we need.

Rotation algebra elsewhere uses :class:`scipy.spatial.transform.Rotation`.
The one exception is the roll/pitch/heading direction cosine matrix, written
out here because ``Rotation.from_euler`` costs about 3 us per rotation, which
dominated the ideal-IMU generation (1.5 million attitudes for a 3,700 s
mission at 100 Hz); the closed form below is about 20 times faster and is
tested against scipy.
"""

from __future__ import annotations

import numpy as np


def euler_to_dcm(roll_rad, pitch_rad, heading_rad):
    """Body-to-NED rotation ``C_nb`` from roll, pitch, heading (ZYX, aerospace).

    Parameters
    ----------
    roll_rad, pitch_rad, heading_rad : array_like, broadcast together

    Returns
    -------
    C_nb : ndarray, shape (..., 3, 3)
    """
    r, p, h = np.broadcast_arrays(
        np.asarray(roll_rad, float), np.asarray(pitch_rad, float), np.asarray(heading_rad, float)
    )
    sr, cr = np.sin(r), np.cos(r)
    sp, cp = np.sin(p), np.cos(p)
    sh, ch = np.sin(h), np.cos(h)
    c = np.empty(r.shape + (3, 3))
    c[..., 0, 0] = cp * ch
    c[..., 0, 1] = sr * sp * ch - cr * sh
    c[..., 0, 2] = cr * sp * ch + sr * sh
    c[..., 1, 0] = cp * sh
    c[..., 1, 1] = sr * sp * sh + cr * ch
    c[..., 1, 2] = cr * sp * sh - sr * ch
    c[..., 2, 0] = -sp
    c[..., 2, 1] = sr * cp
    c[..., 2, 2] = cr * cp
    return c


def dcm_to_euler(C_nb):
    """Roll, pitch, heading (rad) of a body-to-NED rotation, shape (..., 3)."""
    C_nb = np.asarray(C_nb, dtype=float)
    roll = np.arctan2(C_nb[..., 2, 1], C_nb[..., 2, 2])
    pitch = -np.arcsin(np.clip(C_nb[..., 2, 0], -1.0, 1.0))
    heading = np.arctan2(C_nb[..., 1, 0], C_nb[..., 0, 0])
    return np.stack([roll, pitch, heading], axis=-1)


def skew(v):
    """Cross-product matrices, (..., 3) -> (..., 3, 3): ``skew(a) @ b == cross(a, b)``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape + (3,))  # filled in place: a third of the time of nested np.stack (measured)
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def cross(a, b):
    """Cross product on the last axis, broadcast (numpy.cross is slow for small arrays)."""
    a = np.asarray(a)
    b = np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
