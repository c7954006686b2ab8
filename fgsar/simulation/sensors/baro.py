"""Barometric altimeter truth error model.

``h_baro = h + e_gm(t) + v``: a first-order Gauss-Markov correlated error
plus white noise, sampled at 1 Hz (the paper's rate). Defaults from Grewal &
Andrews, *Kalman Filtering*, 4th ed., baro-aided INS demo (parameters.md):
tau 3600 s, white noise 0.1 m per 1 Hz sample. The correlated-error sigma is
raised from their 2 m to 10 m (CHOICE: parameters.md notes a real baro error
at 65,000 ft is larger than at low altitude, where 2 m was set).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgsar.models import processes


@dataclass(frozen=True)
class BaroErrorModel:
    """Truth error model of the baro altimeter (SI units)."""

    rate_hz: float = 1.0
    gm_sigma_m: float = 10.0
    gm_tau_s: float = 3600.0
    noise_sigma_m: float = 0.1

    STATES = (("baro correlated error (Gauss-Markov)", 1),)


def measure(model: BaroErrorModel, rng: np.random.Generator, t_s, height_m):
    """Baro altitudes at ``t_s`` for true heights ``height_m``.

    Returns
    -------
    altitude_m : ndarray, shape (n,)
    gm_error_m : ndarray, shape (n,)  the correlated error (truth)
    """
    gm = processes.gauss_markov(rng, t_s, [model.gm_sigma_m], model.gm_tau_s, 1)[0, :, 0]
    noise = rng.standard_normal(np.shape(t_s)) * model.noise_sigma_m
    return np.asarray(height_m) + gm + noise, gm
