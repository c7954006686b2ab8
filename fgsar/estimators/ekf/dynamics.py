"""The EKF's error dynamics: continuous F and Q at the nominal state, discretized by van Loan."""

from __future__ import annotations

import numpy as np

from fgsar.models import earth
from fgsar.models.attitude import cross, skew
from fgsar.models.noise import bias_instability_psd, maneuver_imu_psd


def _expm(A, order=8):
    """Batched matrix exponential: scaling and squaring with a Taylor series.

    scipy.linalg.expm loops over a batch in Python (1.4 ms per 48 x 48 matrix
    here); this is all batched matmuls. With ||A / 2^s||_1 <= 0.5 the order-8
    truncation error is below 0.5^9 / 9! ~ 5e-9 relative, far below the
    modelling error of any process-noise choice.
    """
    norm = np.max(np.sum(np.abs(A), axis=-2), axis=-1).max()
    s = max(0, int(np.ceil(np.log2(max(norm, 1e-300) / 0.5))))
    X = A / 2.0**s
    n = A.shape[-1]
    out = np.broadcast_to(np.eye(n), A.shape).copy()
    term = out.copy()
    for k in range(1, order + 1):
        term = term @ X / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out

class Dynamics:
    """F, Q and their discretization (a mixin of the filter)."""

    def _F_Q(self, nav, f_b_mean, w_ib_b_mean):
        """Continuous-time F and Q (runs, n, n) at the current nominal state."""
        L, R, s = self.L, self.R, self.spec
        lla = earth.ecef_to_geodetic(nav.r_e)
        lat, h = lla[:, 0], lla[:, 2]
        c_en = earth.ned_to_ecef_matrix(lat, lla[:, 1])
        c_ne = np.swapaxes(c_en, -1, -2)
        v_n = np.einsum("rij,rj->ri", c_ne, nav.v_e)
        c_nb = c_ne @ nav.C_eb
        f_n = np.einsum("rij,rj->ri", c_nb, f_b_mean)
        rn, re = earth.radii_of_curvature(lat)
        rn, re = rn + h, re + h
        w_ie = earth.earth_rate_ned(lat)
        w_en = earth.transport_rate_ned(lat, h, v_n)
        w_in = w_ie + w_en
        F = np.zeros((R, L.n, L.n))
        I3 = np.eye(3)
        F[:, L.p, L.v] = I3
        # Velocity error: f x psi, Coriolis/transport, vertical gravity gradient.
        F[:, L.v, L.psi] = skew(f_n)
        F[:, L.v, L.v] = -skew(2 * w_ie + w_en)
        # d(omega_en)/d(dv): M dv
        M = np.zeros((R, 3, 3))
        M[:, 0, 1] = 1.0 / re
        M[:, 1, 0] = -1.0 / rn
        M[:, 2, 1] = -np.tan(lat) / re
        F[:, L.v, L.v] += skew(v_n) @ M
        g = earth.normal_gravity(lat, h)
        F[:, L.v.start + 2, L.p.start + 2] = 2.0 * g / earth.A_M
        F[:, L.v.start + 2, L.fd.start] = 1.0
        # d(omega_ie)/dL * dL, dL = dp_N / rn
        dwie = np.stack([-earth.OMEGA_IE_RPS * np.sin(lat), np.zeros(R), -earth.OMEGA_IE_RPS * np.cos(lat)], -1) / rn[:, None]
        F[:, L.v, L.p.start] += 2.0 * cross(v_n, dwie)  # -(2 d omega_ie) x v
        # Attitude error: -omega_in x psi + d(omega_in) - C_nb d(omega_ib)
        F[:, L.psi, L.psi] = -skew(w_in)
        F[:, L.psi, L.v] = M
        F[:, L.psi, L.p.start] += dwie
        # Baro and vertical aiding: Gauss-Markov.
        F[:, L.baro.start, L.baro.start] = -1.0 / s.baro_gm_tau_s
        F[:, L.fd.start, L.fd.start] = -1.0 / s.accel_bias_tau_s
        q = np.zeros((R, L.n))
        T = self.opt.bias_noise_time_s
        if L.gb is not None:
            F[:, L.psi, L.gb] = -c_nb
            F[:, L.v, L.ab] = c_nb
            idx = np.arange(L.gb.start, L.ab.stop)
            F[:, idx, idx] = np.concatenate([np.full(3, -1.0 / s.gyro_bias_tau_s), np.full(3, -1.0 / s.accel_bias_tau_s)])
            # Gauss-Markov at the bias's drift (noise.bias_instability_psd); their priors hold the
            # level-flight scale factor and misalignment too, random constants.
            q[:, L.gb], q[:, L.ab] = bias_instability_psd(s)
            q[:, L.v] = s.accel_vrw_mps_per_rts**2
            q[:, L.psi] = s.gyro_arw_rad_per_rts**2
        else:
            q[:, L.v] = s.accel_vrw_mps_per_rts**2 + s.accel_bias_sigma_mps2**2 * T
            q[:, L.psi] = s.gyro_arw_rad_per_rts**2 + s.gyro_bias_sigma_rps**2 * T
        qv, qpsi = self._maneuver_psd(c_nb, f_b_mean, w_ib_b_mean, w_in, L.gb is None)
        q[:, L.v] += qv
        q[:, L.psi] += qpsi
        q[:, L.baro] = 2 * s.baro_gm_sigma_m**2 / s.baro_gm_tau_s
        # Gauss-Markov with the accel bias's drift (its prior's scale-factor part is a random
        # constant; the bias's correlation time for all, a CHOICE).
        q[:, L.fd] = bias_instability_psd(s)[1]
        if L.clock is not None:
            k = self.rx.clock_scale
            F[:, L.clock.start, L.clock.start + 1] = 1.0
            q[:, L.clock] = [k * s.clock_bias_psd_m2ps, k * s.clock_drift_psd_m2ps3]
        if L.amb is not None:
            q[:, L.amb] = self.opt.ambiguity_psd_m2ps
        if L.trop is not None:
            F[:, L.trop.start, L.trop.start] = -1.0 / s.tropo_tau_s
            q[:, L.trop] = 2 * self._station_tropo_sigma() ** 2 / s.tropo_tau_s
        if L.rbias is not None:
            tau = s.pseudorange_correlation_time_s
            F[:, L.rbias, L.rbias] = -np.eye(self.n_sats) / tau
            q[:, L.rbias] = 2 * self.rbias_sigma2 / tau
        return F, q

    def _maneuver_psd(self, c_nb, f_b, w_ib_b, w_in_n, reduced):
        """White-noise PSD (velocity, attitude; NED) of the IMU errors the filter has no states
        for that act only while the aircraft manoeuvres (see ``EkfOptions``)."""
        T = self.opt.bias_noise_time_s
        c_bn = np.swapaxes(c_nb, -1, -2)
        acc, gyr = maneuver_imu_psd(self.spec, f_b, w_ib_b, c_bn[:, :, 2], self.opt.maneuver_noise_time_s)
        qv = np.einsum("rij,rj,rij->ri", c_nb, acc, c_nb)
        qpsi = np.einsum("rij,rj,rij->ri", c_nb, gyr, c_nb)
        if reduced:
            # A body-frame bias held in level flight as an apparent tilt (bias / g) and in the
            # vertical-accel state turns with the aircraft: over the horizon T it moves by about
            # min(|w_nb| T, 2) times its size, a tilt error; random-walk noise of that size over
            # T (PSD = size^2 / T).
            w_nb = w_ib_b - np.einsum("rij,rj->ri", c_bn, w_in_n)
            rot = np.minimum(np.linalg.norm(w_nb, axis=-1) * T, 2.0)
            tilt2 = rot**2 * self.body_bias2.sum() / 3.0 / earth.G0_MPS2**2 / T
            qpsi = qpsi + tilt2[:, None] * np.array([1.0, 1.0, 0.0])
        return qv, qpsi

    @staticmethod
    def _discretize(F, q, dt):
        """Phi = expm(F dt) and Qd = integral of Phi Q Phi' (batched; Q = diag(q)).

        The states whose F row and column have no off-diagonal entry (Gauss-Markov and constant
        states: baro, range errors, station troposphere, ambiguities, SAR biases, targets) are
        discretized in closed form, ``exp(f dt)`` and ``q (exp(2 f dt) - 1) / (2 f)`` (``q dt``
        for ``f = 0``); van Loan's method runs on the coupled rest only (the navigation errors,
        vertical aiding, IMU biases, clock). Exact either way; the van Loan matrix of a 30-state
        filter shrinks from 60 x 60 to about 24 x 24 (measured: the EKF's discretization was a
        sixth of its time with the whole matrix).
        """
        R, n, _ = F.shape
        off = F != 0.0
        diag = np.arange(n)
        off[:, diag, diag] = False
        coupled = np.any(off, axis=(0, 1)) | np.any(off, axis=(0, 2))
        c, d = np.flatnonzero(coupled), np.flatnonzero(~coupled)
        phi = np.zeros((R, n, n))
        Qd = np.zeros((R, n, n))
        if d.size:
            f = F[:, d, d]
            phi[:, d, d] = np.exp(f * dt)
            rate = np.divide(np.expm1(2.0 * f * dt), 2.0 * f, out=np.full(f.shape, float(dt)), where=f != 0.0)
            Qd[:, d, d] = q[:, d] * rate
        if c.size:
            phi_c, Qd_c = _van_loan(F[:, c[:, None], c], q[:, c], dt)
            phi[:, c[:, None], c] = phi_c
            Qd[:, c[:, None], c] = Qd_c
        return phi, Qd


def _van_loan(F, q, dt):
    """Van Loan: Phi = expm(F dt), Qd = integral of Phi Q Phi' (batched)."""
    R, n, _ = F.shape
    A = np.zeros((R, 2 * n, 2 * n))
    A[:, :n, :n] = -F * dt
    A[:, :n, n:] = np.einsum("ri,ij->rij", q, np.eye(n)) * dt
    A[:, n:, n:] = np.swapaxes(F, -1, -2) * dt
    B = _expm(A)
    phi = np.swapaxes(B[:, n:, n:], -1, -2)
    Qd = phi @ B[:, :n, n:]
    return phi, 0.5 * (Qd + np.swapaxes(Qd, -1, -2))
