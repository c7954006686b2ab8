"""GPS factors: GTSAM's C++ GNSS factors with the units and frames they expect.

GTSAM's GNSS factors take the receiver clock in seconds, ranges and
ambiguities in metres, and add the Sagnac (Earth-rotation) term
``omega_ie / c (x_sv y_rx - y_sv x_rx)`` themselves (measured: the error at
the true state equals that term when it is left in). The Mission's
satellite positions are already rotated into the receive-time ECEF frame, so
the builders here add the same term, evaluated at the prior antenna
position, to the measurement: the residual difference is
``omega_ie / c |r_sv| |dr|``, about 6e-6 of the prior's position error
(below a millimetre for a prior within 100 m).
"""

from __future__ import annotations

import gtsam
import numpy as np

from factors.linear import isotropic
from fgsar.constants import C_MPS

#: Earth rate that GTSAM uses in its Sagnac term (WGS-84 value with more digits).
GTSAM_OMEGA_IE_RPS = 7.2921151467e-5


def sagnac_m(r_sv_e, r_rx_e):
    """GTSAM's Sagnac term (m) for satellite and receiver ECEF positions."""
    r_sv_e = np.asarray(r_sv_e)
    r_rx_e = np.asarray(r_rx_e)
    return GTSAM_OMEGA_IE_RPS / C_MPS * (r_sv_e[..., 0] * r_rx_e[..., 1] - r_sv_e[..., 1] * r_rx_e[..., 0])


noise = isotropic  # 1-D noise, Huber-robust when a threshold is given (factors.linear.isotropic)


def pseudorange(pose_key, clock_key, range_bias_key, tropo_key, pseudorange_m, r_sv_e, lever_arm_b_m,
                tropo_mapping, sigma_m, r_ant_prior_e, huber_k=None):
    """Pseudorange ``|r_sv - r_ant| + c clock + range_bias + m tropo`` (C++ factor).

    ``range_bias_key`` (m) and ``tropo_key`` (m, zenith, with mapping
    ``tropo_mapping``) are the correlated-error variables; pass the key of a
    variable fixed at zero to leave one out.
    """
    measured = float(pseudorange_m + sagnac_m(r_sv_e, r_ant_prior_e))
    return gtsam.UndifferencedPseudorangeFactorArm(
        pose_key, clock_key, tropo_key, range_bias_key, measured, np.asarray(r_sv_e, float),
        np.asarray(lever_arm_b_m, float), float(tropo_mapping), 1.0, 0.0, noise(sigma_m, huber_k),
    )


def dd_carrier_phase(pose_key, amb_ref_key, amb_key, phase_rover_ref_m, phase_base_ref_m, phase_rover_m,
                     phase_base_m, sv_ref_rover_e, sv_rover_e, sv_ref_base_e, sv_base_e, base_e, wavelength_m,
                     lever_arm_b_m, sigma_m, r_ant_prior_e, huber_k=None):
    """Double-difference carrier phase ``DD(range) + wavelength (N - N_ref)``; ambiguities in cycles."""
    corr = (sagnac_m(sv_rover_e, r_ant_prior_e) - sagnac_m(sv_base_e, base_e)) - (
        sagnac_m(sv_ref_rover_e, r_ant_prior_e) - sagnac_m(sv_ref_base_e, base_e)
    )
    return gtsam.DoubleDifferenceCarrierPhaseFactorArm(
        pose_key, amb_ref_key, amb_key, float(phase_rover_ref_m), float(phase_base_ref_m),
        float(phase_rover_m + corr), float(phase_base_m), np.asarray(sv_ref_rover_e, float),
        np.asarray(sv_rover_e, float), np.asarray(sv_ref_base_e, float), np.asarray(sv_base_e, float),
        np.asarray(base_e, float), float(wavelength_m), np.asarray(lever_arm_b_m, float), noise(sigma_m, huber_k),
    )


def dd_pseudorange_biased(pose_key, bias_ref_key, bias_key, pr_rover_ref_m, pr_base_ref_m, pr_rover_m, pr_base_m,
                          sv_ref_rover_e, sv_rover_e, sv_ref_base_e, sv_base_e, base_e, lever_arm_b_m, sigma_m,
                          r_ant_prior_e, huber_k=None):
    """Double-difference pseudorange ``DD(range) + (b_j - b_ref)`` with per-channel bias variables (m).

    The built-in double-difference carrier-phase factor with a wavelength of 1 m:
    its "ambiguity" slots then hold single-difference code biases in metres (the
    atmosphere), which the built-in double-difference pseudorange factor has no
    slot for (tested: zero at the true state, Jacobians against central differences).
    """
    return dd_carrier_phase(pose_key, bias_ref_key, bias_key, pr_rover_ref_m, pr_base_ref_m, pr_rover_m, pr_base_m,
                            sv_ref_rover_e, sv_rover_e, sv_ref_base_e, sv_base_e, base_e, 1.0, lever_arm_b_m, sigma_m,
                            r_ant_prior_e, huber_k)
