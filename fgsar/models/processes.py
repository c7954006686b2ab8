"""Random error processes, exactly discretised, vectorized over Monte Carlo runs.

Every generator takes an explicit :class:`numpy.random.Generator` and returns
an array shaped ``(runs, n, k)``: runs first, time second, components last.

- random constant: ``x(t) = x0``, ``x0 ~ N(0, sigma^2)``;
- random walk: ``x_dot = w``, ``E[w w'] = q delta``: ``x_{k+1} = x_k + N(0, q dt)``;
- first-order Gauss-Markov: ``x_dot = -x / tau + w`` with stationary sigma:
  ``x_{k+1} = phi x_k + N(0, sigma^2 (1 - phi^2))``, ``phi = exp(-dt / tau)``,
  started from the stationary distribution;
- two-state clock (bias and drift), ``b_dot = d + w_b``, ``d_dot = w_d`` with
  PSDs ``S_b``, ``S_d``: exact discrete covariance
  ``Q = [[S_b dt + S_d dt^3/3, S_d dt^2/2], [S_d dt^2/2, S_d dt]]``.

For uniform steps the Gauss-Markov recursion runs in C (``scipy.signal.lfilter``).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter


def _steps(t_s):
    t_s = np.asarray(t_s, dtype=float)
    if t_s.ndim != 1 or t_s.size < 1:
        raise ValueError("t_s must be a non-empty 1-D array of times")
    dt = np.diff(t_s)
    if np.any(dt <= 0.0):
        raise ValueError("times must increase strictly")
    return t_s, dt


def random_constant(rng: np.random.Generator, sigma, runs: int, n: int):
    """Constant in time, drawn once per run: shape (runs, n, k) with k = len(sigma)."""
    sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
    x0 = rng.standard_normal((runs, 1, sigma.size)) * sigma
    return np.broadcast_to(x0, (runs, n, sigma.size)).copy()


def random_walk(rng: np.random.Generator, t_s, q_psd, runs: int, x0_sigma=0.0):
    """Random walk with white-noise PSD ``q_psd`` (units^2 / s) per component.

    Returns shape (runs, n, k); ``x(t_0) ~ N(0, x0_sigma^2)``.
    """
    t_s, dt = _steps(t_s)
    q = np.atleast_1d(np.asarray(q_psd, dtype=float))
    x0s = np.broadcast_to(np.asarray(x0_sigma, dtype=float), q.shape)
    steps = rng.standard_normal((runs, t_s.size - 1, q.size)) * np.sqrt(q * dt[:, None])
    x0 = rng.standard_normal((runs, 1, q.size)) * x0s
    return np.concatenate([x0, x0 + np.cumsum(steps, axis=1)], axis=1)


def gauss_markov(rng: np.random.Generator, t_s, sigma, tau_s, runs: int):
    """Stationary first-order Gauss-Markov process, exact for any step.

    Parameters
    ----------
    rng : numpy.random.Generator
    t_s : ndarray, shape (n,)
        Strictly increasing sample times (s).
    sigma : array_like, shape (k,)
        Stationary standard deviation per component.
    tau_s : array_like, shape (k,) or scalar
        Correlation time per component (s).
    runs : int

    Returns
    -------
    ndarray, shape (runs, n, k)
    """
    t_s, dt = _steps(t_s)
    sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
    tau = np.broadcast_to(np.asarray(tau_s, dtype=float), sigma.shape)
    if np.any(tau <= 0.0):
        raise ValueError("correlation times must be positive")
    n, k = t_s.size, sigma.size
    x = np.empty((runs, n, k))
    x[:, 0] = rng.standard_normal((runs, k)) * sigma
    if n == 1:
        return x
    z = rng.standard_normal((runs, n - 1, k))
    uniform = np.allclose(dt, dt[0], rtol=1e-9, atol=0.0)
    if uniform:
        for j in range(k):
            phi = np.exp(-dt[0] / tau[j])
            w = z[:, :, j] * sigma[j] * np.sqrt(1.0 - phi**2)
            # x_{i+1} = phi x_i + w_i, started from x_0 (initial condition of the filter).
            out, _ = lfilter([1.0], [1.0, -phi], w, axis=1, zi=phi * x[:, :1, j])
            x[:, 1:, j] = out
    else:
        phi = np.exp(-dt[:, None] / tau[None, :])  # (n-1, k)
        qs = sigma[None, :] * np.sqrt(1.0 - phi**2)
        for i in range(n - 1):
            x[:, i + 1] = phi[i] * x[:, i] + qs[i] * z[:, i]
    return x


def clock_two_state(rng: np.random.Generator, t_s, bias_psd, drift_psd, runs: int, bias0_sigma, drift0_sigma):
    """Receiver clock bias and drift (same units as the PSDs imply, e.g. m and m/s).

    Parameters
    ----------
    bias_psd : float  white-noise PSD on the bias (units^2 / s)
    drift_psd : float  white-noise PSD on the drift (units^2 / s^3)
    bias0_sigma, drift0_sigma : float  initial standard deviations

    Returns
    -------
    ndarray, shape (runs, n, 2): bias, drift
    """
    t_s, dt = _steps(t_s)
    n = t_s.size
    x = np.empty((runs, n, 2))
    x[:, 0, 0] = rng.standard_normal(runs) * bias0_sigma
    x[:, 0, 1] = rng.standard_normal(runs) * drift0_sigma
    if n == 1:
        return x
    q11 = bias_psd * dt + drift_psd * dt**3 / 3.0
    q12 = drift_psd * dt**2 / 2.0
    q22 = drift_psd * dt
    # Cholesky of each 2x2 Q.
    l11 = np.sqrt(q11)
    l21 = np.where(l11 > 0, q12 / np.where(l11 > 0, l11, 1.0), 0.0)
    l22 = np.sqrt(np.maximum(q22 - l21**2, 0.0))
    z = rng.standard_normal((runs, n - 1, 2))
    w_b = l11 * z[..., 0]
    w_d = l21 * z[..., 0] + l22 * z[..., 1]
    drift = x[:, :1, 1] + np.concatenate([np.zeros((runs, 1)), np.cumsum(w_d, axis=1)], axis=1)
    # b_{i+1} = b_i + d_i dt_i + w_b,i  (exact: the drift noise's effect on the bias is in w_b).
    db = drift[:, :-1] * dt + w_b
    x[:, :, 1] = drift
    x[:, :, 0] = x[:, :1, 0] + np.concatenate([np.zeros((runs, 1)), np.cumsum(db, axis=1)], axis=1)
    return x
