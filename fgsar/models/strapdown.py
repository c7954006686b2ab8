"""Strapdown INS mechanization in an Earth-centred inertial frame, output in ECEF.

The navigation equations are integrated in an inertial frame ``i`` that
coincides with ECEF at the start of each call, where they are simplest::

    C_ib(t_k)  = C_ib(t_0) exp(alpha_1) ... exp(alpha_k)
    v_i(t_k)   = v_i(t_{k-1}) + C_ib(t_{k-1}) dv_sf_k + integral of gamma(r_i) dt
    r_i(t_k)   = r_i(t_{k-1}) + integral of v_i dt

with no Coriolis or transport-rate terms: the gyros sense ``omega_ib`` and the
J2 gravitation field ``gamma`` is symmetric about the polar axis, so it has
the same form in this frame as in ECEF. The results are rotated back to ECEF
(``C_ei(t) = R_z(-omega_ie (t - t_0))``) for output.

- Attitude: two-sample coning correction, ``alpha_k = dtheta_k + dtheta_{k-1}
  x dtheta_k / 12`` (Savage, *Strapdown Analytics*, sec. 7.1.1), composed as
  quaternions with a parallel prefix product (vectorized over samples).
- Velocity: the specific-force increment resolved at the start of the
  interval, with the exact rotation correction for a constant body rate and the
  two-sample sculling term ``(dtheta_{k-1} x dv_k + dv_{k-1} x dtheta_k) / 12``
  (Savage sec. 7.2.2).
- Gravitation and position: trapezoidal integration; the implicit dependence
  of gravitation on position is solved by fixed-point (Picard) iteration on
  blocks of at most ``block_s`` seconds, vectorized over samples. The unstable
  vertical channel makes the iteration contract by about ``(T / 571 s)^2`` per
  pass for a block of ``T`` seconds, so a few passes reach round-off.

Every array carries a leading batch axis (Monte Carlo runs): states are
``(runs, 3)`` and increments ``(runs, n, 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from fgsar.models import earth
from fgsar.models.attitude import cross

#: Convergence threshold of the gravitation fixed point (m): far below the
#: round-off of an ECEF position (about 1e-9 m at 6,400 km).
PICARD_TOL_M = 1e-10
PICARD_MAX_ITER = 30


@dataclass(frozen=True)
class NavState:
    """Strapdown navigation state at time ``t_s`` for a batch of runs.

    Attributes
    ----------
    t_s : float  time (s)
    r_e : (runs, 3)  ECEF position of the IMU (m)
    v_e : (runs, 3)  velocity relative to ECEF, resolved in ECEF (m/s)
    C_eb : (runs, 3, 3)  body-to-ECEF rotation
    dtheta_prev_b, dv_prev_b : (runs, 3)  the previous IMU increments (rad, m/s),
        kept for the two-sample coning and sculling terms (zeros at start)
    """

    t_s: float
    r_e: np.ndarray
    v_e: np.ndarray
    C_eb: np.ndarray
    dtheta_prev_b: np.ndarray
    dv_prev_b: np.ndarray

    @classmethod
    def from_ecef(cls, t_s, r_e, v_e, C_eb):
        """A state from position, velocity and attitude; a missing batch axis is added."""
        r_e = np.atleast_2d(np.asarray(r_e, dtype=float))
        v_e = np.atleast_2d(np.asarray(v_e, dtype=float))
        C_eb = np.asarray(C_eb, dtype=float)
        if C_eb.ndim == 2:
            C_eb = C_eb[None]
        zeros = np.zeros_like(r_e)
        return cls(float(t_s), r_e, v_e, C_eb, zeros, zeros.copy())


@dataclass
class NavHistory:
    """Strapdown output at every IMU sample time.

    ``t_s`` (n,), ``r_e`` and ``v_e`` (runs, n, 3), ``C_eb`` (runs, n, 3, 3).
    """

    t_s: np.ndarray
    r_e: np.ndarray
    v_e: np.ndarray
    C_eb: np.ndarray


def _prefix_product(C):
    """Inclusive prefix product along axis 1 of matrices (runs, n, 3, 3): out[:, k] = C[:, 0] C[:, 1]
    ... C[:, k], in log2(n) batched products (a quaternion scan with its conversions cost 2.4
    times as much at 100 samples, measured 2026-12-17)."""
    out = C.copy()
    n = C.shape[1]
    s = 1
    while s < n:
        out[:, s:] = out[:, :-s] @ out[:, s:]
        s *= 2
    return out


def _rot_z(angle_rad):
    """Rotation matrices about z, shape (n, 3, 3): R_z(a) v rotates v by +a."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    m = np.zeros(np.shape(angle_rad) + (3, 3))
    m[..., 0, 0] = c
    m[..., 0, 1] = -s
    m[..., 1, 0] = s
    m[..., 1, 1] = c
    m[..., 2, 2] = 1.0
    return m


def _body_velocity_increment(dtheta, dv, dtheta_prev, dv_prev):
    """Specific-force increment resolved in the body frame at the interval start.

    ``[I + (1-cos a)/a^2 [alpha x] + (a - sin a)/a^3 [alpha x]^2] dv`` (exact for a
    constant rate and specific force) plus the two-sample sculling term.
    """
    a2 = np.sum(dtheta * dtheta, axis=-1, keepdims=True)
    # Series for small angles (a < 1e-2 rad per sample is the normal case).
    c1 = 0.5 - a2 / 24.0 + a2**2 / 720.0
    c2 = 1.0 / 6.0 - a2 / 120.0 + a2**2 / 5040.0
    txv = cross(dtheta, dv)
    rot = dv + c1 * txv + c2 * cross(dtheta, txv)
    scull = (cross(dtheta_prev, dv) + cross(dv_prev, dtheta)) / 12.0
    return rot + scull


def integrate(state: NavState, t_s, dtheta_b, dv_b, history: bool = False, block_s: float = 60.0):
    """Integrate IMU increments from ``state``.

    Parameters
    ----------
    state : NavState
        State at ``t_s[0]``.
    t_s : ndarray, shape (n + 1,)
        Sample times; increment ``k`` covers ``(t_s[k], t_s[k + 1]]``.
    dtheta_b, dv_b : ndarray, shape (runs, n, 3)
        Angular-rate and specific-force increments (rad, m/s).
    history : bool
        Also return the state at every sample time.
    block_s : float
        Longest block (s) solved by one fixed-point iteration.

    Returns
    -------
    NavState, or (NavState, NavHistory) when ``history`` is true.
    """
    t_s = np.asarray(t_s, dtype=float)
    dtheta_b = np.asarray(dtheta_b, dtype=float)
    dv_b = np.asarray(dv_b, dtype=float)
    if dtheta_b.ndim == 2:
        dtheta_b, dv_b = dtheta_b[None], dv_b[None]
    n = dtheta_b.shape[1]
    if t_s.shape != (n + 1,):
        raise ValueError(f"t_s must have shape ({n + 1},), got {t_s.shape}")
    if abs(t_s[0] - state.t_s) > 1e-9:
        raise ValueError(f"increments start at {t_s[0]} s but the state is at {state.t_s} s")
    if n == 0:
        if not history:
            return state
        runs = state.r_e.shape[0]
        return state, NavHistory(t_s[:0], np.zeros((runs, 0, 3)), np.zeros((runs, 0, 3)), np.zeros((runs, 0, 3, 3)))

    pieces = []
    start = 0
    while start < n:
        stop = int(np.searchsorted(t_s, t_s[start] + block_s, side="right")) - 1
        stop = min(max(stop, start + 1), n)
        state, piece = _integrate_block(state, t_s[start : stop + 1], dtheta_b[:, start:stop], dv_b[:, start:stop], history)
        pieces.append(piece)
        start = stop
    if not history:
        return state
    hist = NavHistory(
        t_s=t_s[1:],
        r_e=np.concatenate([p[0] for p in pieces], axis=1),
        v_e=np.concatenate([p[1] for p in pieces], axis=1),
        C_eb=np.concatenate([p[2] for p in pieces], axis=1),
    )
    return state, hist


def _integrate_block(state, t_s, dtheta, dv, history):
    runs, n, _ = dtheta.shape
    dt = np.diff(t_s)  # (n,)
    # Previous increments for the two-sample terms.
    dtheta_prev = np.concatenate([state.dtheta_prev_b[:, None], dtheta[:, :-1]], axis=1)
    dv_prev = np.concatenate([state.dv_prev_b[:, None], dv[:, :-1]], axis=1)

    # Attitude: C_ib(k) = C_ib(0) * prod exp(alpha_j).
    alpha = dtheta + cross(dtheta_prev, dtheta) / 12.0
    C_inc = Rotation.from_rotvec(alpha.reshape(-1, 3)).as_matrix().reshape(runs, n, 3, 3)
    C_rel = _prefix_product(C_inc)
    C_ib0 = state.C_eb  # the inertial frame coincides with ECEF at t_0
    C_ib = C_ib0[:, None] @ C_rel  # at t_1 .. t_n
    C_ib_start = np.concatenate([C_ib0[:, None], C_ib[:, :-1]], axis=1)  # at t_0 .. t_{n-1}

    dv_sf_b = _body_velocity_increment(dtheta, dv, dtheta_prev, dv_prev)
    dv_sf_i = (C_ib_start @ dv_sf_b[..., None])[..., 0]
    cum_dv_sf = np.cumsum(dv_sf_i, axis=1)

    r0 = state.r_e
    v0 = state.v_e + cross(earth.OMEGA_IE_E, r0)  # inertial velocity at t_0
    half_dt = (0.5 * dt)[None, :, None]
    g0 = earth.gravitation_ecef(r0)
    g = np.broadcast_to(g0[:, None], (runs, n, 3)).copy()  # first guess: constant
    r = None
    for _ in range(PICARD_MAX_ITER):
        g_prev = np.concatenate([g0[:, None], g[:, :-1]], axis=1)
        v = v0[:, None] + cum_dv_sf + np.cumsum(half_dt * (g_prev + g), axis=1)
        v_prev = np.concatenate([v0[:, None], v[:, :-1]], axis=1)
        r_new = r0[:, None] + np.cumsum(half_dt * (v_prev + v), axis=1)
        change = np.inf if r is None else np.max(np.abs(r_new - r))
        r = r_new
        if change < PICARD_TOL_M:
            break
        g = earth.gravitation_ecef(r)
    else:  # pragma: no cover - only for pathological inputs
        raise RuntimeError("strapdown gravitation fixed point did not converge")

    # Back to ECEF (at every sample for a history, else at the last).
    if not history:
        r, v, C_ib = r[:, -1:], v[:, -1:], C_ib[:, -1:]
        C_ei = _rot_z(-earth.OMEGA_IE_RPS * (t_s[-1:] - t_s[0]))  # (1, 3, 3)
    else:
        C_ei = _rot_z(-earth.OMEGA_IE_RPS * (t_s[1:] - t_s[0]))  # (n, 3, 3)
    r_e = (C_ei @ r[..., None])[..., 0]
    v_e = (C_ei @ (v - cross(earth.OMEGA_IE_E, r))[..., None])[..., 0]
    C_eb = C_ei @ C_ib
    new_state = replace(
        state,
        t_s=float(t_s[-1]),
        r_e=r_e[:, -1].copy(),
        v_e=v_e[:, -1].copy(),
        C_eb=C_eb[:, -1].copy(),
        dtheta_prev_b=dtheta[:, -1].copy(),
        dv_prev_b=dv[:, -1].copy(),
    )
    return new_state, ((r_e, v_e, C_eb) if history else None)
