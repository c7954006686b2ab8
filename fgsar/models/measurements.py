"""Measurement functions ``h(x)`` with Jacobians, shared by the EKF and the graph.

Each function takes physical quantities in ECEF (antenna positions and
velocities, satellite positions, target positions, bias states) and returns
the predicted measurement and its Jacobians with respect to those
quantities. The EKF chains them with the derivative of the antenna
position with respect to its error states; the factor graph chains them with
the pose Jacobians. A difference between the two estimators is then a
difference of estimators, not of models.

All functions are vectorized over leading axes.
"""

from __future__ import annotations

import numpy as np

from fgsar.models import earth

IONO_SHELL_HEIGHT_M = 350e3


def pseudorange(r_ant_e, r_sv_e, clock_m):
    """Pseudorange ``|r_sv - r_ant| + clock``.

    Parameters
    ----------
    r_ant_e : (..., 3)  antenna position (m)
    r_sv_e : (..., 3)  satellite position in the receive-time ECEF frame (m)
    clock_m : (...)  receiver clock bias plus any range-bias state (m)

    Returns
    -------
    h : (...)  predicted pseudorange (m)
    d_r_ant : (..., 3)  dh / d r_ant (the unit vector from satellite to antenna)
    """
    d = np.asarray(r_ant_e) - np.asarray(r_sv_e)
    rng = np.linalg.norm(d, axis=-1)
    return rng + clock_m, d / rng[..., None]


def double_difference_matrix(m, ref_index):
    """The (m - 1, m) matrix D of double differences ``sd_j - sd_ref`` (j != ref) of single differences ``sd``."""
    d = np.zeros((m - 1, m))
    keep = [j for j in range(m) if j != ref_index]
    d[np.arange(m - 1), keep] = 1.0
    d[:, ref_index] = -1.0
    return d


def sar_range(r_a_e, r_t_e, range_bias_m):
    """SAR range ``|r_a - r_t| + b_r``.

    Returns h, dh/dr_a (..., 3), dh/dr_t (..., 3).
    """
    d = np.asarray(r_a_e) - np.asarray(r_t_e)
    rng = np.linalg.norm(d, axis=-1)
    u = d / rng[..., None]
    return rng + range_bias_m, u, -u


def sar_range_rate(r_a_e, v_a_e, r_t_e, range_rate_bias_mps):
    """SAR range rate ``(r_a - r_t) . v_a / |r_a - r_t| + b_rr`` for a target fixed in ECEF.

    Returns h, dh/dr_a (..., 3), dh/dv_a (..., 3), dh/dr_t (..., 3).
    """
    d = np.asarray(r_a_e) - np.asarray(r_t_e)
    v = np.asarray(v_a_e)
    rng = np.linalg.norm(d, axis=-1)
    u = d / rng[..., None]
    rdot = np.sum(u * v, axis=-1)
    d_ra = (v - rdot[..., None] * u) / rng[..., None]
    return rdot + range_rate_bias_mps, d_ra, u, -d_ra


#: Unit of the SAR scale-error variables (propagation speed dC, frequency dF): parts per million,
#: so that their columns in the information matrix are of the order of the others.
SAR_SCALE_UNIT = 1e-6


def sar_bias_rows(rho_m, rhod_mps, bias, full=True):
    """The SAR collection model on top of the geometric range and range rate.

    ``full``: ``bias = [dr_CL (m), dC (ppm), dr_D (m/s), dF (ppm)]`` and the paper's truth model
    ``r = rho (1 + dC) + dr_CL``, ``rdot = rhod (1 + dC + dF) + dr_D``; else ``bias = [b_r (m),
    b_rr (m/s)]`` (the paper's filter) and ``r = rho + b_r``, ``rdot = rhod + b_rr``.

    Parameters
    ----------
    rho_m, rhod_mps : (...)  geometric range and range rate
    bias : (..., 4) or (..., 2)

    Returns
    -------
    h : (..., 2)  predicted range and range rate
    g_r, g_rr : (...)  d h_range / d rho and d h_rate / d rhod (the scale factors)
    H_bias : (..., 2, nb)  d h / d bias
    """
    rho, rhod = np.asarray(rho_m, float), np.asarray(rhod_mps, float)
    b = np.asarray(bias, float)
    shape = np.broadcast_shapes(rho.shape, b.shape[:-1])
    rho, rhod = np.broadcast_to(rho, shape), np.broadcast_to(rhod, shape)
    if full:
        g_r = 1.0 + SAR_SCALE_UNIT * b[..., 1]
        g_rr = 1.0 + SAR_SCALE_UNIT * (b[..., 1] + b[..., 3])
        h = np.stack([rho * g_r + b[..., 0], rhod * g_rr + b[..., 2]], -1)
        H = np.zeros(shape + (2, 4))
        H[..., 0, 0] = 1.0
        H[..., 0, 1] = SAR_SCALE_UNIT * rho
        H[..., 1, 1] = SAR_SCALE_UNIT * rhod
        H[..., 1, 2] = 1.0
        H[..., 1, 3] = SAR_SCALE_UNIT * rhod
        return h, np.broadcast_to(g_r, shape), np.broadcast_to(g_rr, shape), H
    h = np.stack([rho + b[..., 0], rhod + b[..., 1]], -1)
    H = np.zeros(shape + (2, 2))
    H[..., 0, 0] = H[..., 1, 1] = 1.0
    return h, np.ones(shape), np.ones(shape), H


def target_height(r_t_e):
    """Height above the WGS-84 ellipsoid of points (..., 3) and its gradient (the ellipsoid's
    upward normal, (..., 3)): the model of the terrain-height constraint."""
    lla = earth.ecef_to_geodetic(r_t_e)
    c_en = earth.ned_to_ecef_matrix(lla[..., 0], lla[..., 1])
    return lla[..., 2], -c_en[..., :, 2]


def terrain_height(targets, j):
    """``(height_m, sigma_m)`` of the terrain map at target ``j`` of a Mission's ``TargetPriors``,
    or None when the Mission gives none there."""
    if targets.terrain_height_m is None:
        return None
    sig = float(targets.terrain_height_sigma_m[j])
    if not np.isfinite(sig):
        return None
    return float(targets.terrain_height_m[j]), sig


def elevation(r_rx_e, r_sv_e, lla=None):
    """Elevation (rad) of satellites (..., m, 3) seen from receivers (..., 3); ``lla``: the
    receivers' geodetic coordinates when the caller has them."""
    lla = earth.ecef_to_geodetic(r_rx_e) if lla is None else lla
    c_en = earth.ned_to_ecef_matrix(lla[..., 0], lla[..., 1])
    los = np.asarray(r_sv_e) - np.asarray(r_rx_e)[..., None, :]
    los = los / np.linalg.norm(los, axis=-1, keepdims=True)
    down = np.einsum("...j,...mj->...m", c_en[..., :, 2], los)
    return np.arcsin(np.clip(-down, -1.0, 1.0))


def iono_obliquity(el_rad, height_m=0.0):
    """Thin-shell ionospheric obliquity factor (shell at 350 km)."""
    r = earth.A_M + np.asarray(height_m, dtype=float)
    x = r * np.cos(el_rad) / (earth.A_M + IONO_SHELL_HEIGHT_M)
    return 1.0 / np.sqrt(1.0 - x**2)


def tropo_mapping(el_rad):
    """Tropospheric mapping ``1 / sin(el)`` (adequate above a 5-10 deg mask)."""
    return 1.0 / np.sin(el_rad)
