"""IMU truth error model (navigation grade, LN-93 class) and its application.

Measurement model per sample interval (increments, body frame)::

    dtheta_meas = (I + S_g + M_g) dtheta + (b_g + b_g,gm(t)) dt + n_g
    dv_meas     = (I + S_a + M_a) dv     + (b_a + b_a,gm(t)) dt + n_a

with ``S`` diagonal scale-factor errors, ``M`` off-diagonal misalignment /
non-orthogonality, ``b`` turn-on biases (random constants), ``b_gm``
first-order Gauss-Markov bias drifts, and ``n`` angle / velocity random walk
(white rate noise: ``sigma = N sqrt(dt)`` per increment).

Defaults (parameters.md, "Navigation-grade IMU"):

- gyro random walk 0.002 deg/sqrt(h), turn-on bias 0.003 deg/h, correlated
  bias 0.0035 deg/h with tau 3600 s, scale factor 5 ppm: Open-PNT
  NavToolkit ``ImuModel.cpp`` ``hg9900_model()``;
- accel turn-on bias 25 micro-g, correlated bias 25 micro-g with tau 3600 s,
  scale factor 100 ppm: same source;
- accel white noise 20 micro-g/sqrt(Hz): Groves, *Principles of GNSS,
  Inertial, and Multisensor Integrated Navigation Systems*, 2nd ed., demo
  ``INS_GNSS_Demo_12.m`` (HG9900 gives no VRW in the list we have);
- misalignment 10 micro-rad per axis pair (about 2 arcsec): CHOICE, no public
  LN-93 value; Groves' aviation-grade matrix has 100 ppm off-diagonals, a
  navigation-grade unit is an order of magnitude better.

Thermal transients (six states in the paper) are not modelled: no public
values (parameters.md); this is said in the state table. Quantisation is not
modelled.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from fgsar.models import processes
from fgsar.units import G0_MPS2

DPH_RPS = np.pi / 180.0 / 3600.0
DPRTH_RPRTS = np.pi / 180.0 / 60.0  # deg/sqrt(h) -> rad/sqrt(s)
UG_MPS2 = 1e-6 * G0_MPS2


@dataclass(frozen=True)
class ImuErrorModel:
    """Truth error model of the IMU (SI units)."""

    gyro_arw_rad_per_rts: float = 0.002 * DPRTH_RPRTS
    gyro_turn_on_sigma_rps: float = 0.003 * DPH_RPS
    gyro_gm_sigma_rps: float = 0.0035 * DPH_RPS
    gyro_gm_tau_s: float = 3600.0
    gyro_scale_factor_sigma: float = 5e-6
    gyro_misalignment_sigma_rad: float = 10e-6
    accel_vrw_mps_per_rts: float = 20.0 * UG_MPS2
    accel_turn_on_sigma_mps2: float = 25.0 * UG_MPS2
    accel_gm_sigma_mps2: float = 25.0 * UG_MPS2
    accel_gm_tau_s: float = 3600.0
    accel_scale_factor_sigma: float = 100e-6
    accel_misalignment_sigma_rad: float = 10e-6

    #: Truth states of this model, for the report's state table: (name, count).
    STATES = (
        ("gyro turn-on bias (random constant)", 3),
        ("gyro bias drift (Gauss-Markov)", 3),
        ("gyro scale factor (random constant)", 3),
        ("gyro misalignment (random constant)", 6),
        ("accel turn-on bias (random constant)", 3),
        ("accel bias drift (Gauss-Markov)", 3),
        ("accel scale factor (random constant)", 3),
        ("accel misalignment (random constant)", 6),
    )

    @classmethod
    def field_names(cls):
        return [f.name for f in fields(cls)]


@dataclass
class ImuErrors:
    """One run's realised IMU errors (truth only).

    ``gyro_bias_rps`` and ``accel_bias_mps2`` are the total biases (turn-on
    plus drift) at the middle of each sample interval, shape (n, 3);
    ``gyro_matrix`` and ``accel_matrix`` are ``S + M`` (3, 3).
    """

    gyro_turn_on_rps: np.ndarray
    accel_turn_on_mps2: np.ndarray
    gyro_gm_rps: np.ndarray
    accel_gm_mps2: np.ndarray
    gyro_matrix: np.ndarray
    accel_matrix: np.ndarray


def _scale_misalignment(rng, sf_sigma, mis_sigma):
    m = np.diag(rng.standard_normal(3) * sf_sigma)
    off = ~np.eye(3, dtype=bool)
    m[off] = rng.standard_normal(6) * mis_sigma
    return m


def corrupt(model: ImuErrorModel, rng: np.random.Generator, t_s, dtheta_b, dv_b):
    """Apply the truth error model to ideal increments.

    Parameters
    ----------
    model : ImuErrorModel
    rng : numpy.random.Generator
    t_s : ndarray, shape (n + 1,)  interval boundaries (s), uniform
    dtheta_b, dv_b : ndarray, shape (n, 3)  ideal increments (rad, m/s)

    Returns
    -------
    dtheta_meas, dv_meas : ndarray, shape (n, 3)
    errors : ImuErrors
    """
    dt = np.diff(t_s)[:, None]
    n = dtheta_b.shape[0]
    mid = 0.5 * (t_s[1:] + t_s[:-1])
    g_on = rng.standard_normal(3) * model.gyro_turn_on_sigma_rps
    a_on = rng.standard_normal(3) * model.accel_turn_on_sigma_mps2
    g_gm = processes.gauss_markov(rng, mid, np.full(3, model.gyro_gm_sigma_rps), model.gyro_gm_tau_s, 1)[0]
    a_gm = processes.gauss_markov(rng, mid, np.full(3, model.accel_gm_sigma_mps2), model.accel_gm_tau_s, 1)[0]
    g_m = _scale_misalignment(rng, model.gyro_scale_factor_sigma, model.gyro_misalignment_sigma_rad)
    a_m = _scale_misalignment(rng, model.accel_scale_factor_sigma, model.accel_misalignment_sigma_rad)
    n_g = rng.standard_normal((n, 3)) * model.gyro_arw_rad_per_rts * np.sqrt(dt)
    n_a = rng.standard_normal((n, 3)) * model.accel_vrw_mps_per_rts * np.sqrt(dt)
    dtheta_meas = dtheta_b + dtheta_b @ g_m.T + (g_on + g_gm) * dt + n_g
    dv_meas = dv_b + dv_b @ a_m.T + (a_on + a_gm) * dt + n_a
    errors = ImuErrors(g_on, a_on, g_gm, a_gm, g_m, a_m)
    return dtheta_meas, dv_meas, errors
