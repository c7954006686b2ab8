"""Baro difference: baro altitude against the geodetic height of an ECEF pose.

The geodetic height of a point is its distance along the ellipsoid normal,
and the normal at latitude ``phi`` passes through the point
``c = (0, 0, -e^2 N(phi) sin(phi))`` on the polar axis, at distance ``N + h``
from the point (``N`` the prime-vertical radius). So ``h = |r - c| - N``
exactly on the normal and, for a point a horizontal distance ``d`` off it,
to within ``d^2 / (2 N)`` (0.8 mm for ``d`` = 100 m). With ``c`` and ``N``
taken at the prior position, the baro measurement ``z = h + b`` becomes a
range to ``c`` plus a bias: GTSAM's C++ ``PseudorangeFactorArm`` evaluates it,
with the baro error variable in its clock slot (in seconds, ``b / c``).
The baro error's Gauss-Markov dynamics are a linear factor
(:func:`factors.linear.gauss_markov`) on the same variable.
"""

from __future__ import annotations

import gtsam
import numpy as np

from factors.linear import isotropic
from fgsar.constants import C_MPS
from fgsar.constants import WGS84_A_M as _A_M
from fgsar.constants import WGS84_E2 as _E2


def centre_of_normal(lat_rad):
    """The point on the polar axis where the ellipsoid normal at ``lat_rad`` crosses it, and N."""
    s = np.sin(lat_rad)
    n = _A_M / np.sqrt(1.0 - _E2 * s * s)
    return np.array([0.0, 0.0, -_E2 * n * s]), n


def baro_factor(pose_key, baro_error_key_s, altitude_m, prior_lat_rad, sigma_m, huber_k=None):
    """Factor for ``altitude = h(pose) + c * baro_error_s`` (the IMU is the baro's location);
    Huber-robust beyond ``huber_k`` sigmas when given."""
    centre, n = centre_of_normal(prior_lat_rad)
    return gtsam.PseudorangeFactorArm(
        pose_key, baro_error_key_s, float(altitude_m + n), centre, np.zeros(3), 0.0,
        isotropic(sigma_m, huber_k),
    )


def metres_to_clock_units(x_m):
    """Convert a metre-valued error to the seconds the clock slot holds."""
    return np.asarray(x_m) / C_MPS
