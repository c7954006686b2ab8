"""SAR range and range-rate measurements of fixed ground targets.

Measurement model (the paper, Young 1999)::

    r_SAR    = r + dr_CL + r dC + v_r
    rdot_SAR = rdot + dr_D + rdot (dC + dF) + v_rdot

``r`` and ``rdot`` are the geometric range and range rate from the SAR
antenna phase centre to the target (ECEF, target fixed on the Earth). The
error states are random biases with the paper's sigmas, held over one
collection (a SAR measurement set: samples at a rate over a dwell) and drawn
afresh for the next (a CHOICE: the paper calls them random biases and says no
more; between two sets hundreds of seconds apart the SAR is re-tasked, and an
estimator that assumed a calibration carried over would claim information it
does not have): range clock ``dr_CL`` 0.01 ft, propagation-speed error ``dC`` 10 ppm,
Doppler shift ``dr_D`` 0.001 ft/s, frequency error ``dF`` 20 ppm; target
position errors: 100 ft per axis (the prior the estimators are given). The
paper gives no measurement noise: range 3 ft and range rate 0.1 ft/s are the
CHOICE of parameters.md (ASARS-2 class).

Coverage: a look is produced only if the target is inside the slant-range
limits, the depression-angle limits and within the squint limit of
broadside on the side the SAR looks (CHOICE: 5-60 km slant range, ASARS-2
images to about 55 km off track; depression 5-70 deg; squint 45 deg; either
side). A look outside coverage is reported and not produced, as the paper's
failed runs ("the target was outside the capabilities of the SAR model").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgsar.models import earth
from fgsar.units import FT_M


@dataclass(frozen=True)
class SarErrorModel:
    """Truth error model of the SAR (SI units)."""

    range_clock_sigma_m: float = 0.01 * FT_M
    propagation_speed_sigma: float = 10e-6
    doppler_sigma_mps: float = 0.001 * FT_M
    frequency_sigma: float = 20e-6
    range_noise_sigma_m: float = 3.0 * FT_M
    range_rate_noise_sigma_mps: float = 0.1 * FT_M
    min_range_m: float = 5e3
    max_range_m: float = 60e3
    min_depression_rad: float = np.radians(5.0)
    max_depression_rad: float = np.radians(70.0)
    max_squint_rad: float = np.radians(45.0)

    STATES = (
        ("range clock error dr_CL (random bias)", 1),
        ("propagation-speed error dC (random bias)", 1),
        ("Doppler-shift error dr_D (random bias)", 1),
        ("frequency error dF (random bias)", 1),
    )


def geometry(r_a_e, v_a_e, r_t_e):
    """Range (m) and range rate (m/s) from antenna to a fixed target, shape (n,)."""
    d = np.asarray(r_a_e) - np.asarray(r_t_e)
    rng = np.linalg.norm(d, axis=-1)
    return rng, np.sum(d * np.asarray(v_a_e), axis=-1) / rng


def look_geometry(r_a_e, C_eb, r_t_e):
    """Slant range (m), depression (rad) and squint from broadside (rad, either side) of
    samples, each shape (n,).

    Parameters
    ----------
    r_a_e : (n, 3)  antenna positions; C_eb : (n, 3, 3)  attitudes; r_t_e : (n, 3)  targets
    """
    r_a_e, r_t_e = np.asarray(r_a_e, float).reshape(-1, 3), np.asarray(r_t_e, float).reshape(-1, 3)
    los_e = r_t_e - r_a_e
    rng = np.linalg.norm(los_e, axis=-1)
    lla = earth.ecef_to_geodetic(r_a_e)
    c_en = earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])
    los_n = np.einsum("nji,nj->ni", c_en, los_e) / rng[:, None]
    depression = np.arcsin(np.clip(los_n[:, 2], -1.0, 1.0))
    los_b = np.einsum("nji,nj->ni", np.asarray(C_eb, float).reshape(-1, 3, 3), los_e)
    squint = np.abs(np.arctan2(los_b[:, 0], np.abs(los_b[:, 1])))  # 0 at broadside on either side
    return rng, depression, squint


def in_coverage(model: SarErrorModel, r_a_e, C_eb, r_t_e):
    """Whether each sample is inside coverage, shape (n,) (arguments as :func:`look_geometry`)."""
    rng, depression, squint = look_geometry(r_a_e, C_eb, r_t_e)
    return ((model.min_range_m <= rng) & (rng <= model.max_range_m)
            & (model.min_depression_rad <= depression) & (depression <= model.max_depression_rad)
            & (squint <= model.max_squint_rad))


def coverage(model: SarErrorModel, r_a_e, C_eb, r_t_e):
    """Why one look is outside coverage, or ``None`` when it is inside.

    Parameters
    ----------
    r_a_e : (3,)  antenna position; C_eb : (3, 3)  attitude; r_t_e : (3,)  target
    """
    (rng,), (depression,), (squint,) = look_geometry(r_a_e, C_eb, r_t_e)
    if not model.min_range_m <= rng <= model.max_range_m:
        return f"slant range {rng / 1e3:.1f} km outside {model.min_range_m / 1e3:g}-{model.max_range_m / 1e3:g} km"
    if not model.min_depression_rad <= depression <= model.max_depression_rad:
        return (
            f"depression {np.degrees(depression):.1f} deg outside "
            f"{np.degrees(model.min_depression_rad):g}-{np.degrees(model.max_depression_rad):g} deg"
        )
    if squint > model.max_squint_rad:
        return f"squint {np.degrees(squint):.1f} deg beyond {np.degrees(model.max_squint_rad):g} deg"
    return None


def draw_errors(model: SarErrorModel, rng: np.random.Generator, n_collections: int = 1):
    """The random biases of each collection, shape (n_collections, 4): dr_CL (m), dC (-),
    dr_D (m/s), dF (-)."""
    z = rng.standard_normal((n_collections, 4))
    return z * np.array([model.range_clock_sigma_m, model.propagation_speed_sigma, model.doppler_sigma_mps,
                         model.frequency_sigma])


def measure(model, biases, rng, range_m, range_rate_mps, noise=True):
    """Apply the paper's SAR error model to geometric range and range rate.

    ``biases`` (4,) or (k, 4): dr_CL (m), dC, dr_D (m/s), dF, for all samples or per sample.
    """
    b = np.asarray(biases, dtype=float)
    dr_cl, dc, dr_d, df = (b[..., i] for i in range(4))
    v_r = rng.standard_normal(np.shape(range_m)) * model.range_noise_sigma_m if noise else 0.0
    v_rd = rng.standard_normal(np.shape(range_m)) * model.range_rate_noise_sigma_mps if noise else 0.0
    r = range_m + dr_cl + range_m * dc + v_r
    rd = range_rate_mps + dr_d + range_rate_mps * (dc + df) + v_rd
    return r, rd, v_r, v_rd
