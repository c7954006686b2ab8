"""WGS-84 Earth model: shape, rotation, gravity and frame conversions.

Constants from NIMA TR8350.2 (3rd ed., 2000), the WGS-84 definition. All
functions are vectorized: positions are ``(..., 3)`` arrays, latitudes and
heights broadcast against each other. Angles in radians, lengths in metres.

Geodetic coordinates are stored as ``lla = (latitude_rad, longitude_rad,
height_m)`` on the last axis.
"""

from __future__ import annotations

import math

import numpy as np

from fgsar.constants import GM_M3PS2, OMEGA_IE_RPS, WGS84_A_M, WGS84_E2, WGS84_F

#: Semi-major axis (m) and flattening (-) (``fgsar.constants``).
A_M = WGS84_A_M
F = WGS84_F
#: Semi-minor axis (m).
B_M = A_M * (1.0 - F)
#: First eccentricity squared (-).
E2 = WGS84_E2
#: Second zonal harmonic J2 (-), from the WGS-84 C20 of TR8350.2 Table 3.1
#: (C20 = -0.484166774985e-3 normalised, J2 = -sqrt(5) C20).
J2 = 1.082629989052e-3
#: Normal gravity at the equator and at the poles (m/s^2), TR8350.2 Table 3.4.
GAMMA_EQUATOR_MPS2 = 9.7803253359
GAMMA_POLE_MPS2 = 9.8321849378
#: Somigliana's constant k = (b gamma_p - a gamma_e) / (a gamma_e), TR8350.2 eq. (4-2).
_SOMIGLIANA_K = (B_M * GAMMA_POLE_MPS2 - A_M * GAMMA_EQUATOR_MPS2) / (A_M * GAMMA_EQUATOR_MPS2)
#: m = omega^2 a^2 b / GM, TR8350.2 Table 3.4.
_M = OMEGA_IE_RPS**2 * A_M**2 * B_M / GM_M3PS2
#: Standard gravity (m/s^2), the conventional value (CGPM 1901); used only where a
#: fixed number is a convention (coordinated-turn bank angles, micro-g units).
G0_MPS2 = 9.80665

#: Earth rotation vector resolved in ECEF (rad/s).
OMEGA_IE_E = np.array([0.0, 0.0, OMEGA_IE_RPS])


def radii_of_curvature(lat_rad):
    """Meridian and prime-vertical radii of curvature.

    Parameters
    ----------
    lat_rad : array_like
        Geodetic latitude (rad).

    Returns
    -------
    r_meridian_m, r_transverse_m : ndarray
        ``R_N`` (north-south) and ``R_E`` (east-west, prime vertical) (m).
    """
    s2 = np.sin(lat_rad) ** 2
    w = np.sqrt(1.0 - E2 * s2)
    r_transverse_m = A_M / w
    r_meridian_m = A_M * (1.0 - E2) / w**3
    return r_meridian_m, r_transverse_m


def geodetic_to_ecef(lla):
    """Geodetic latitude, longitude, height to ECEF position.

    Parameters
    ----------
    lla : array_like, shape (..., 3)
        Latitude (rad), longitude (rad), height above the ellipsoid (m).

    Returns
    -------
    r_e : ndarray, shape (..., 3)
        ECEF position (m).
    """
    lla = np.asarray(lla, dtype=float)
    lat, lon, h = lla[..., 0], lla[..., 1], lla[..., 2]
    _, r_e_m = radii_of_curvature(lat)
    cl = np.cos(lat)
    return np.stack(
        [
            (r_e_m + h) * cl * np.cos(lon),
            (r_e_m + h) * cl * np.sin(lon),
            (r_e_m * (1.0 - E2) + h) * np.sin(lat),
        ],
        axis=-1,
    )


def ecef_to_geodetic(r_e):
    """ECEF position to geodetic latitude, longitude, height.

    Bowring's parametric-latitude iteration (Bowring 1976), three passes, which
    is exact to well below a millimetre from the Earth's centre region out to
    geostationary heights; valid at the poles (height from the formula that
    does not divide by ``cos(lat)``).

    Parameters
    ----------
    r_e : array_like, shape (..., 3)
        ECEF position (m).

    Returns
    -------
    lla : ndarray, shape (..., 3)
        Latitude (rad), longitude (rad), height above the ellipsoid (m).
    """
    r_e = np.asarray(r_e, dtype=float)
    if r_e.size == 3:  # one point (the estimators' per-event case): the same formulas on floats,
        return _ecef_to_geodetic_point(r_e)  # 10x faster than on arrays (measured, 69 -> 6 us)
    x, y, z = r_e[..., 0], r_e[..., 1], r_e[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    ep2 = E2 / (1.0 - E2)
    beta = np.arctan2(z, (1.0 - F) * p)  # parametric latitude, first guess
    for _ in range(3):
        lat = np.arctan2(z + ep2 * B_M * np.sin(beta) ** 3, p - E2 * A_M * np.cos(beta) ** 3)
        beta = np.arctan2((1.0 - F) * np.sin(lat), np.cos(lat))
    _, r_e_m = radii_of_curvature(lat)
    sl, cl = np.sin(lat), np.cos(lat)
    h = p * cl + z * sl - A_M**2 / r_e_m
    out = np.empty(r_e.shape)
    out[..., 0], out[..., 1], out[..., 2] = lat, lon, h
    return out


def _ecef_to_geodetic_point(r_e):
    """:func:`ecef_to_geodetic` of one point, with ``math`` (agrees with the array path to 1e-15)."""
    x, y, z = (float(c) for c in r_e.reshape(3))
    p = math.hypot(x, y)
    lon = math.atan2(y, x)
    ep2 = E2 / (1.0 - E2)
    beta = math.atan2(z, (1.0 - F) * p)
    for _ in range(3):
        lat = math.atan2(z + ep2 * B_M * math.sin(beta) ** 3, p - E2 * A_M * math.cos(beta) ** 3)
        beta = math.atan2((1.0 - F) * math.sin(lat), math.cos(lat))
    sl, cl = math.sin(lat), math.cos(lat)
    r_e_m = A_M / math.sqrt(1.0 - E2 * sl * sl)
    h = p * cl + z * sl - A_M**2 / r_e_m
    return np.array([lat, lon, h]).reshape(r_e.shape)


def ned_to_ecef_matrix(lat_rad, lon_rad):
    """Rotation ``C_en`` from local NED to ECEF.

    Parameters
    ----------
    lat_rad, lon_rad : array_like
        Geodetic latitude and longitude (rad), broadcast together.

    Returns
    -------
    C_en : ndarray, shape (..., 3, 3)
        ``v_e = C_en @ v_n``; ``C_ne`` is its transpose.
    """
    lat = np.asarray(lat_rad, dtype=float)
    lon = np.asarray(lon_rad, dtype=float)
    lat, lon = np.broadcast_arrays(lat, lon)
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    c = np.empty(lat.shape + (3, 3))
    c[..., 0, 0] = -sl * co
    c[..., 0, 1] = -so
    c[..., 0, 2] = -cl * co
    c[..., 1, 0] = -sl * so
    c[..., 1, 1] = co
    c[..., 1, 2] = -cl * so
    c[..., 2, 0] = cl
    c[..., 2, 1] = 0.0
    c[..., 2, 2] = -sl
    return c


def earth_rate_ned(lat_rad):
    """Earth rotation rate ``omega_ie_n`` resolved in NED (rad/s), shape (..., 3)."""
    lat = np.asarray(lat_rad, dtype=float)
    return np.stack(
        [OMEGA_IE_RPS * np.cos(lat), np.zeros_like(lat), -OMEGA_IE_RPS * np.sin(lat)], axis=-1
    )


def transport_rate_ned(lat_rad, height_m, v_n):
    """Transport rate ``omega_en_n``: rotation of NED relative to ECEF (rad/s).

    Parameters
    ----------
    lat_rad, height_m : array_like
        Geodetic latitude (rad) and height (m).
    v_n : array_like, shape (..., 3)
        Velocity relative to the Earth resolved in NED (m/s).

    Returns
    -------
    omega_en_n : ndarray, shape (..., 3)
    """
    v_n = np.asarray(v_n, dtype=float)
    r_n_m, r_e_m = radii_of_curvature(lat_rad)
    h = np.asarray(height_m, dtype=float)
    lat = np.asarray(lat_rad, dtype=float)
    return np.stack(
        [
            v_n[..., 1] / (r_e_m + h),
            -v_n[..., 0] / (r_n_m + h),
            -v_n[..., 1] * np.tan(lat) / (r_e_m + h),
        ],
        axis=-1,
    )


def normal_gravity(lat_rad, height_m=0.0):
    """Magnitude of WGS-84 normal gravity (m/s^2).

    Somigliana's closed formula on the ellipsoid (TR8350.2 eq. 4-1) with the
    second-order height correction of TR8350.2 eq. (4-3).
    """
    lat = np.asarray(lat_rad, dtype=float)
    h = np.asarray(height_m, dtype=float)
    s2 = np.sin(lat) ** 2
    gamma0 = GAMMA_EQUATOR_MPS2 * (1.0 + _SOMIGLIANA_K * s2) / np.sqrt(1.0 - E2 * s2)
    return gamma0 * (1.0 - 2.0 / A_M * (1.0 + F + _M - 2.0 * F * s2) * h + 3.0 / A_M**2 * h**2)


def gravitation_ecef(r_e):
    """Gravitational acceleration (mass attraction only) in ECEF, J2 model (m/s^2).

    The field of a point mass plus the J2 zonal term (Groves, *Principles of
    GNSS, Inertial, and Multisensor Integrated Navigation Systems*, 2nd ed.,
    eq. 2.142). It is symmetric about the polar axis, so it has the same form
    in any frame that shares that axis (ECEF, and the ECI frame used by the
    strapdown).
    """
    r_e = np.asarray(r_e, dtype=float)
    r2 = np.sum(r_e * r_e, axis=-1)
    r = np.sqrt(r2)
    zr2 = (r_e[..., 2] / r) ** 2
    k = 1.5 * J2 * A_M**2 / r2
    common = -GM_M3PS2 / (r2 * r)
    gx = common * r_e[..., 0] * (1.0 + k * (1.0 - 5.0 * zr2))
    gy = common * r_e[..., 1] * (1.0 + k * (1.0 - 5.0 * zr2))
    gz = common * r_e[..., 2] * (1.0 + k * (3.0 - 5.0 * zr2))
    out = np.empty(r_e.shape)
    out[..., 0], out[..., 1], out[..., 2] = gx, gy, gz
    return out


def gravity_ecef(r_e):
    """Gravity (gravitation plus centrifugal) resolved in ECEF (m/s^2).

    ``g_e = gamma_e(r_e) - Omega_ie x (Omega_ie x r_e)``; this is what a
    stationary accelerometer senses, with the opposite sign.
    """
    r_e = np.asarray(r_e, dtype=float)
    g = gravitation_ecef(r_e)
    w2 = OMEGA_IE_RPS**2
    centrifugal = np.stack(
        [w2 * r_e[..., 0], w2 * r_e[..., 1], np.zeros_like(r_e[..., 2])], axis=-1
    )
    return g + centrifugal


def gravity_ned(lla):
    """Gravity (gravitation plus centrifugal) resolved in local NED (m/s^2).

    The same field as :func:`gravity_ecef`, rotated into NED; its small north
    component is the deflection of the J2 field from the ellipsoid normal.
    """
    lla = np.asarray(lla, dtype=float)
    g_e = gravity_ecef(geodetic_to_ecef(lla))
    c_en = ned_to_ecef_matrix(lla[..., 0], lla[..., 1])
    return np.einsum("...ji,...j->...i", c_en, g_e)
