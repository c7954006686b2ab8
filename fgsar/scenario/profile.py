"""A PROFGEN-like flight-profile generator: truth trajectory and ideal IMU.

A profile is a start state and a list of segments (straight and level,
coordinated turn, climb or descent, speed change). Three smooth controls are
built from the segments as functions of time:

- ground speed ``V(t)``,
- heading rate ``psi_dot(t)`` (the heading ``psi(t)`` is its exact integral),
- flight-path angle ``gamma(t)``.

Every change in a control is a quintic "smootherstep" ramp (``C2``), so the
acceleration, the body rates and the angular acceleration are continuous: an
IMU could produce them. Attitude follows from the controls: heading ``psi``,
pitch equal to the flight-path angle (zero angle of attack and sideslip, a
choice), roll equal to the coordinated-turn bank ``atan(V psi_dot / g0)``.

Latitude, longitude and height are integrated from the NED velocity with a
high-order adaptive integrator (DOP853, relative tolerance 1e-13) piece by
piece between the breakpoints of the controls, with dense output so the truth
can be evaluated at any time. Velocity, acceleration and rates are analytic.

The ideal IMU outputs follow exactly from the kinematics and the WGS-84 model
of :mod:`fgsar.models.earth`::

    f_ib_b     = C_be (a_e + 2 Omega_ie x v_e - g_e(r_e))
    omega_ib_b = C_bn (omega_ie_n + omega_en_n) + omega_nb_b

and the increments a real navigation-grade IMU reports (``dtheta_b =
integral of omega_ib_b``, ``dv_b = integral of f_ib_b`` over each sample
interval) are integrated with four-point Gauss-Legendre quadrature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from fgsar.models import earth
from fgsar.models.attitude import euler_to_dcm

SEGMENT_KINDS = ("straight", "turn", "climb", "speed")

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(4)


def _smootherstep(u):
    """Quintic ramp s(u) = 6u^5 - 15u^4 + 10u^3 on [0, 1], clipped; value, s', s'', integral."""
    u = np.asarray(u, dtype=float)
    uc = np.clip(u, 0.0, 1.0)
    inside = (u > 0.0) & (u < 1.0)
    s = uc**3 * (10.0 - 15.0 * uc + 6.0 * uc**2)
    ds = np.where(inside, 30.0 * uc**2 * (1.0 - uc) ** 2, 0.0)
    d2s = np.where(inside, 60.0 * uc * (1.0 - uc) * (1.0 - 2.0 * uc), 0.0)
    integral = np.where(u > 1.0, 0.5 + (u - 1.0), uc**4 * (2.5 - 3.0 * uc + uc**2))
    return s, ds, d2s, integral


def _pulse(t, t0_s, t1_s, ramp_s):
    """A plateau of height 1 on [t0 + ramp, t1 - ramp] with smootherstep edges.

    Returns value, first and second time derivatives and the integral from t0.
    """
    s1, ds1, d2s1, i1 = _smootherstep((t - t0_s) / ramp_s)
    s2, ds2, d2s2, i2 = _smootherstep((t - (t1_s - ramp_s)) / ramp_s)
    return (
        s1 - s2,
        (ds1 - ds2) / ramp_s,
        (d2s1 - d2s2) / ramp_s**2,
        ramp_s * (i1 - i2),
    )


@dataclass(frozen=True)
class InitialState:
    """Start of a profile: geodetic position, heading and ground speed (SI units)."""

    lat_rad: float
    lon_rad: float
    height_m: float
    heading_rad: float
    speed_mps: float


@dataclass(frozen=True)
class Segment:
    """One manoeuvre, in SI units.

    ``kind`` is one of ``straight``, ``turn``, ``climb``, ``speed``. ``value`` is
    the turn's heading rate (rad/s, positive right), the climb's flight-path
    angle (rad, positive up) or the speed change (m/s); unused for ``straight``.
    ``ramp_s`` is the duration of each smooth transition at the segment's ends
    (for ``speed`` the ramp spans the whole segment).
    """

    kind: str
    duration_s: float
    value: float = 0.0
    ramp_s: float = 10.0

    def __post_init__(self):
        if self.kind not in SEGMENT_KINDS:
            raise ValueError(f"segment kind {self.kind!r} is not one of {SEGMENT_KINDS}")
        if not self.duration_s > 0.0:
            raise ValueError(f"segment duration must be positive, got {self.duration_s}")
        if self.kind in ("turn", "climb") and not 0.0 < 2.0 * self.ramp_s <= self.duration_s:
            raise ValueError(
                f"{self.kind} segment of {self.duration_s} s needs 0 < 2 x ramp_s <= duration"
            )


def climb_angle_for_height_change(height_change_m, duration_s, ramp_s, speed_mps):
    """Flight-path angle (rad) whose smooth pulse gains ``height_change_m`` at constant speed."""
    n = 2001
    t = np.linspace(0.0, duration_s, n)
    shape = _pulse(t, 0.0, duration_s, ramp_s)[0]

    def gain(gamma_rad):
        return speed_mps * np.trapezoid(np.sin(gamma_rad * shape), t) - height_change_m

    limit = np.radians(60.0)
    if gain(limit) < 0.0 or gain(-limit) > 0.0:
        raise ValueError(
            f"a height change of {height_change_m:.1f} m in {duration_s} s needs a climb "
            "steeper than 60 deg"
        )
    return brentq(gain, -limit, limit, xtol=1e-15)


@dataclass
class Kinematics:
    """Truth at a set of times (arrays with the time on the first axis).

    Attributes
    ----------
    t_s : (n,)  time (s)
    lla : (n, 3)  geodetic latitude (rad), longitude (rad), height (m)
    r_e : (n, 3)  ECEF position (m)
    v_n, v_e : (n, 3)  velocity relative to the Earth in NED and ECEF (m/s)
    a_e : (n, 3)  acceleration relative to ECEF, d(v_e)/dt (m/s^2)
    euler_rad : (n, 3)  roll, pitch, heading (rad), body-to-NED
    C_nb, C_eb : (n, 3, 3)  body-to-NED and body-to-ECEF rotations
    f_ib_b : (n, 3)  ideal specific force (m/s^2)
    omega_ib_b : (n, 3)  ideal angular rate (rad/s)
    """

    t_s: np.ndarray
    lla: np.ndarray
    r_e: np.ndarray
    v_n: np.ndarray
    v_e: np.ndarray
    a_e: np.ndarray
    euler_rad: np.ndarray
    C_nb: np.ndarray
    C_eb: np.ndarray
    f_ib_b: np.ndarray
    omega_ib_b: np.ndarray


@dataclass
class IdealImu:
    """IMU increments over sample intervals ``(t_s[k-1], t_s[k]]``.

    ``t_s`` has ``n + 1`` entries (the first is the start of the first
    interval); ``dtheta_b`` and ``dv_b`` are ``(n, 3)``: integrated angular
    rate (rad) and integrated specific force (m/s) in the body frame.
    """

    t_s: np.ndarray
    dtheta_b: np.ndarray
    dv_b: np.ndarray


class FlightProfile:
    """Smooth truth trajectory built from an initial state and segments.

    Parameters
    ----------
    initial : InitialState
    segments : sequence of Segment
    """

    def __init__(self, initial: InitialState, segments):
        self.initial = initial
        self.segments = tuple(segments)
        if not self.segments:
            raise ValueError("a profile needs at least one segment")
        starts = np.concatenate([[0.0], np.cumsum([s.duration_s for s in self.segments])])
        self.segment_start_s = starts[:-1]
        self.duration_s = float(starts[-1])
        self._speed_ok()
        breaks = set(starts.tolist())
        for seg, t0 in zip(self.segments, self.segment_start_s):
            if seg.kind in ("turn", "climb"):
                breaks.update([t0 + seg.ramp_s, t0 + seg.duration_s - seg.ramp_s])
        self._breaks = np.array(sorted(breaks))
        self._solutions = []
        y = np.array([initial.lat_rad, initial.lon_rad, initial.height_m])
        for ta, tb in zip(self._breaks[:-1], self._breaks[1:]):
            sol = solve_ivp(
                self._rhs,
                (ta, tb),
                y,
                method="DOP853",
                rtol=1e-13,
                atol=[1e-15, 1e-15, 1e-9],
                dense_output=True,
            )
            if not sol.success:  # pragma: no cover - integrator failure is a bug
                raise RuntimeError(f"profile integration failed on [{ta}, {tb}]: {sol.message}")
            self._solutions.append(sol.sol)
            y = sol.y[:, -1]

    # ------------------------------------------------------------------ controls
    def _speed_ok(self):
        v = self.initial.speed_mps
        for seg in self.segments:
            if seg.kind == "speed":
                v += seg.value
            if v <= 0.0:
                raise ValueError("the profile's speed must stay positive")

    def controls(self, t):
        """Speed, heading, flight-path angle and their derivatives at ``t``.

        Returns a dict of arrays: ``V, V_dot, psi, psi_dot, psi_ddot, gamma,
        gamma_dot, gamma_ddot`` (SI units).
        """
        t = np.asarray(t, dtype=float)
        zero = np.zeros_like(t)
        V, V_dot = zero + self.initial.speed_mps, zero.copy()
        psi, psi_dot, psi_ddot = zero + self.initial.heading_rad, zero.copy(), zero.copy()
        gam, gam_dot, gam_ddot = zero.copy(), zero.copy(), zero.copy()
        for seg, t0 in zip(self.segments, self.segment_start_s):
            if seg.kind == "speed":
                s, ds, _, _ = _smootherstep((t - t0) / seg.duration_s)
                V = V + seg.value * s
                V_dot = V_dot + seg.value * ds / seg.duration_s
            elif seg.kind == "turn":
                p, dp, d2p, ip = _pulse(t, t0, t0 + seg.duration_s, seg.ramp_s)
                psi = psi + seg.value * ip
                psi_dot = psi_dot + seg.value * p
                psi_ddot = psi_ddot + seg.value * dp
            elif seg.kind == "climb":
                p, dp, d2p, _ = _pulse(t, t0, t0 + seg.duration_s, seg.ramp_s)
                gam = gam + seg.value * p
                gam_dot = gam_dot + seg.value * dp
                gam_ddot = gam_ddot + seg.value * d2p
        return dict(
            V=V, V_dot=V_dot, psi=psi, psi_dot=psi_dot, psi_ddot=psi_ddot,
            gamma=gam, gamma_dot=gam_dot, gamma_ddot=gam_ddot,
        )

    @staticmethod
    def _velocity_ned(c):
        cg, sg = np.cos(c["gamma"]), np.sin(c["gamma"])
        cp, sp = np.cos(c["psi"]), np.sin(c["psi"])
        V = c["V"]
        v_n = np.stack([V * cg * cp, V * cg * sp, -V * sg], axis=-1)
        dcg = -sg * c["gamma_dot"]
        dsg = cg * c["gamma_dot"]
        dcp = -sp * c["psi_dot"]
        dsp = cp * c["psi_dot"]
        dV = c["V_dot"]
        vdot_n = np.stack(
            [
                dV * cg * cp + V * dcg * cp + V * cg * dcp,
                dV * cg * sp + V * dcg * sp + V * cg * dsp,
                -dV * sg - V * dsg,
            ],
            axis=-1,
        )
        return v_n, vdot_n

    def _rhs(self, t, y):
        c = self.controls(np.array(t))
        v_n, _ = self._velocity_ned(c)
        r_n_m, r_e_m = earth.radii_of_curvature(y[0])
        return np.array(
            [v_n[0] / (r_n_m + y[2]), v_n[1] / ((r_e_m + y[2]) * np.cos(y[0])), -v_n[2]]
        )

    # --------------------------------------------------------------------- truth
    def _lla(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.size and (t.min() < -1e-9 or t.max() > self.duration_s + 1e-9):
            raise ValueError(f"times must lie in [0, {self.duration_s}] s")
        idx = np.clip(np.searchsorted(self._breaks, t, side="right") - 1, 0, len(self._solutions) - 1)
        out = np.empty((t.size, 3))
        for i in np.unique(idx):
            m = idx == i
            out[m] = self._solutions[i](t[m]).T
        return out

    def kinematics(self, t) -> Kinematics:
        """Full truth (position, velocity, attitude, ideal IMU rates) at times ``t`` (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        lla = self._lla(t)
        lat, h = lla[:, 0], lla[:, 2]
        c = self.controls(t)
        v_n, vdot_n = self._velocity_ned(c)

        # Attitude: roll = coordinated-turn bank, pitch = flight-path angle, yaw = heading.
        k = c["V"] * c["psi_dot"] / earth.G0_MPS2
        roll = np.arctan(k)
        kdot = (c["V_dot"] * c["psi_dot"] + c["V"] * c["psi_ddot"]) / earth.G0_MPS2
        roll_dot = kdot / (1.0 + k**2)
        pitch, pitch_dot = c["gamma"], c["gamma_dot"]
        yaw, yaw_dot = c["psi"], c["psi_dot"]
        euler = np.stack([roll, pitch, np.mod(yaw + np.pi, 2 * np.pi) - np.pi], axis=-1)
        C_nb = euler_to_dcm(roll, pitch, yaw)

        C_en = earth.ned_to_ecef_matrix(lat, lla[:, 1])
        C_eb = C_en @ C_nb
        r_e = earth.geodetic_to_ecef(lla)
        v_e = np.einsum("nij,nj->ni", C_en, v_n)
        w_en_n = earth.transport_rate_ned(lat, h, v_n)
        a_e = np.einsum("nij,nj->ni", C_en, vdot_n + np.cross(w_en_n, v_n))

        g_e = earth.gravity_ecef(r_e)
        f_e = a_e + 2.0 * np.cross(earth.OMEGA_IE_E, v_e) - g_e
        f_b = np.einsum("nji,nj->ni", C_eb, f_e)

        # omega_nb_b from ZYX Euler-angle rates.
        sr, cr = np.sin(roll), np.cos(roll)
        sp, cp = np.sin(pitch), np.cos(pitch)
        w_nb_b = np.stack(
            [
                roll_dot - yaw_dot * sp,
                pitch_dot * cr + yaw_dot * cp * sr,
                -pitch_dot * sr + yaw_dot * cp * cr,
            ],
            axis=-1,
        )
        w_in_n = earth.earth_rate_ned(lat) + w_en_n
        w_ib_b = np.einsum("nji,nj->ni", C_nb, w_in_n) + w_nb_b
        return Kinematics(
            t_s=t, lla=lla, r_e=r_e, v_n=v_n, v_e=v_e, a_e=a_e, euler_rad=euler,
            C_nb=C_nb, C_eb=C_eb, f_ib_b=f_b, omega_ib_b=w_ib_b,
        )

    def ideal_imu(self, rate_hz: float, t_end_s: float | None = None, chunk: int = 20000) -> IdealImu:
        """Exact IMU increments at ``rate_hz`` from time 0 to ``t_end_s`` (default: the end).

        Each increment is the four-point Gauss-Legendre quadrature of the
        analytic rate and specific force over its interval.
        """
        if not rate_hz > 0.0:
            raise ValueError("the IMU rate must be positive")
        t_end_s = self.duration_s if t_end_s is None else t_end_s
        n = int(np.floor(t_end_s * rate_hz + 1e-9))
        t = np.arange(n + 1) / rate_hz
        dtheta = np.empty((n, 3))
        dv = np.empty((n, 3))
        half = 0.5 / rate_hz
        for a in range(0, n, chunk):
            b = min(n, a + chunk)
            mid = 0.5 * (t[a:b] + t[a + 1 : b + 1])
            tq = (mid[:, None] + half * _GL_NODES[None, :]).ravel()
            kin = self.kinematics(np.clip(tq, 0.0, self.duration_s))
            w = (half * _GL_WEIGHTS)[None, :, None]
            dtheta[a:b] = np.sum(kin.omega_ib_b.reshape(b - a, 4, 3) * w, axis=1)
            dv[a:b] = np.sum(kin.f_ib_b.reshape(b - a, 4, 3) * w, axis=1)
        return IdealImu(t_s=t, dtheta_b=dtheta, dv_b=dv)
