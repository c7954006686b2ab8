"""The SAR factors: a collection's samples between two keyframes as one pre-linearized factor."""

from __future__ import annotations

import gtsam
import numpy as np
from scipy.spatial.transform import Rotation

from factors import keys as K
from factors import linear, sar
from fgsar.estimators.graph.nav import Nav
from fgsar.models import earth, noise
from fgsar.models.attitude import skew
from fgsar.models.measurements import sar_bias_rows, sar_range, sar_range_rate


class SarRows:
    """The builder's SAR part (a mixin of :class:`GraphBuilder`)."""

    def _sar(self, k, nav_prev, graph, vals, targets=None, prev_sigmas=None):
        """The SAR factors of the samples assigned to epoch k (one per collection present),
        linearized at ``nav_prev`` (keyframe k-1; k = 0: keyframe 0), the targets' values (or
        ``targets``: id -> ECEF guess) and the collections' bias values. ``prev_sigmas``: the 3-D
        position (m) and velocity (m/s) sigmas of ``nav_prev``, for the screen (None: its
        absolute test off)."""
        js = self.sar_at.get(k)
        if not js:
            return
        if k in self.imu_fault_scale:  # an interval left out: its samples' antenna is predicted through it
            self.rejected.extend((k, "sar", int(j)) for j in js)
            return
        js = np.asarray(js)
        new = gtsam.Values()
        for c in np.unique(self.sar_coll[js]):
            c = int(c)
            if c not in self.sar_started:
                sig = np.sqrt(noise.sar_bias_prior_var(self.s, 0.0, 0.0, True))
                new.insert(K.S(c), np.zeros(sig.size))
                self.values.insert(K.S(c), np.zeros(sig.size))
                graph.add(linear.prior(K.S(c), np.zeros(sig.size), sig, self.values))
                self.sar_started.add(c)
        if new.size():
            vals.insert(new)
        for c in np.unique(self.sar_coll[js]):
            sel = js[self.sar_coll[js] == c]
            tid = int(self.m.sar.target_id[sel[0]])
            t_lin = (targets or {}).get(tid)
            if t_lin is None:
                t_lin = self.values.atPoint3(K.T(tid))
            self.sar_lin_targets[tid] = np.asarray(t_lin, dtype=float)
            b_lin = self.values.atVector(K.S(int(c)))
            terms, residual, sigmas, at = self.sar_rows(k, int(c), sel, nav_prev, np.asarray(t_lin), b_lin)
            keep = self._sar_screen(k, sel, residual, sigmas, terms, prev_sigmas)
            if not keep.all():  # the block's rows without the gross samples' (two rows a sample)
                sel, rows = sel[keep], np.repeat(keep, 2)
                if not sel.size:
                    continue
                terms, residual, sigmas = [(key, a[rows]) for key, a in terms], residual[rows], sigmas[rows]
            f = sar.collection_factor(terms, residual, sigmas, at)
            self.sar_local.append(graph.size())
            self.sar_blocks.append((k, int(c), sel))
            self.sar_keys.append(list(f.keys()))
            graph.add(f)

    def _sar_screen(self, k, js, residual, sigmas, terms=None, prev_sigmas=None):
        """The gross-error screen of one collection's samples at epoch k (``GraphOptions.gate_sigma``;
        None: off); a sample failing either test in either row is left out (both rows) and
        counted in ``rejected``. Returns the (len(js),) bool of the samples kept.

        1. Against the block (three samples or more), as the code screen (``noise.gross_channels``):
           the range and the range-rate residuals at the linearization point, each less its
           median over the block (what a target, bias or aircraft error puts in them changes by
           well under a sigma over the block's second: a 30 m target offset moves the range by
           0.15 m and the range rate by 1e-3 m/s a second at the U-2's 40 km), beyond
           ``gate_sigma`` measurement sigmas.
        2. Against the prediction (with ``prev_sigmas``; any block size, so also the blocks of one
           or two samples of a collection at 2 Hz or below): a residual beyond ``gate_sigma``
           times a bound on its predicted sigma. The bound: the row's gains on the aircraft
           position, velocity and target times their 3-D sigmas (``prev_sigmas``; the target's
           prior, which its estimate only tightens), added as if fully correlated (so it holds
           whatever their correlation, Cauchy-Schwarz), with the bias priors' and the noise's
           variances added to it. The attitude's part (through the 2 m lever arm and the
           integrated specific force over the block's second, millimetres) is left out.
        """
        if self.opt.gate_sigma is None:
            return np.ones(len(js), bool)
        g = self.opt.gate_sigma
        d, sig = np.reshape(residual, (-1, 2)), np.reshape(sigmas, (-1, 2))
        bad = noise.gross_channels(d[:, 0], sig[:, 0], g) | noise.gross_channels(d[:, 1], sig[:, 1], g)
        if prev_sigmas is not None and all(np.isfinite(prev_sigmas)):
            bad |= np.any(np.abs(d) > g * self._sar_predicted_sigma(js, terms, prev_sigmas), axis=1)
        self.rejected.extend((k, "sar", int(j)) for j in np.asarray(js)[bad])
        return ~bad

    def _sar_predicted_sigma(self, js, terms, prev_sigmas):
        """The bound on the predicted sigma of each row of :meth:`sar_rows` (``_sar_screen``, 2),
        (len(js), 2): range (m), range rate (m/s)."""
        (_, A_pose), (_, A_vel), (_, A_tgt), (_, A_b) = terms
        tid = int(self.m.sar.target_id[js[0]])
        j = int(np.flatnonzero(self.m.targets.target_id == tid)[0])
        sig_t = float(np.sqrt(np.trace(self.m.targets.covariance_e_m2[j])))
        sig_r, sig_v = (float(x) for x in prev_sigmas)
        pred = (np.linalg.norm(A_pose[:, 3:], axis=1) * sig_r + np.linalg.norm(A_vel, axis=1) * sig_v
                + np.linalg.norm(A_tgt, axis=1) * sig_t)
        bias_sig = np.sqrt(noise.sar_bias_prior_var(self.s, 0.0, 0.0, True))  # (4,), the variables' units
        meas = np.reshape(np.broadcast_to(noise.sar_sigmas(self.s), (len(js), 2)), -1)
        return np.sqrt(pred**2 + np.sum((A_b * bias_sig) ** 2, axis=1) + meas**2).reshape(-1, 2)

    def sar_factor(self, k, c, js, nav_prev: Nav, t_lin, b_lin):
        """The linear factor of SAR samples ``js`` (one collection, all in (t_(k-1), t_k]) at
        keyframe ``max(k - 1, 0)``, linearized at ``nav_prev``, target ``t_lin``, biases ``b_lin``."""
        terms, residual, sigmas, at = self.sar_rows(k, c, js, nav_prev, t_lin, b_lin)
        return sar.collection_factor(terms, residual, sigmas, at)

    def sar_rows(self, k, c, js, nav_prev: Nav, t_lin, b_lin):
        """The linearized rows of :meth:`sar_factor`: ``(terms [(key, d h / d delta)], measured minus
        predicted, sigmas, linearization point)``, rows ordered (range, range rate) per sample."""
        m, s = self.m, self.s
        kk = max(k - 1, 0)
        times = m.sar.time_s[js]
        r_a, v_a, J_rw, J_vw, tau = self._sar_kinematics(k, nav_prev, times)
        tid = int(m.sar.target_id[js[0]])
        t_lin = np.asarray(t_lin, dtype=float)
        rho, u, _ = sar_range(r_a, t_lin, 0.0)
        rhod, d_ra, d_va, _ = sar_range_rate(r_a, v_a, t_lin, 0.0)
        h, g_r, g_rr, Hb = sar_bias_rows(rho, rhod, np.broadcast_to(b_lin, (rho.size, np.size(b_lin))), True)
        n = rho.size
        R_prev = nav_prev.C_eb
        # d r_a / d delta and d v_a / d delta of [omega_b, t_b] (pose), v (velocity).
        dr_pose = np.concatenate([J_rw, np.broadcast_to(R_prev, (n, 3, 3))], axis=2)  # (n, 3, 6)
        dv_pose = np.concatenate([J_vw, np.zeros((n, 3, 3))], axis=2)
        # Velocity: d r / d v0 = tau (I - [w x] tau), d v / d v0 = I - 2 [w x] tau (the Coriolis term).
        eye = np.eye(3)
        w_x = skew(earth.OMEGA_IE_E[None])[0]
        dr_vel = tau[:, None, None] * eye - tau[:, None, None] ** 2 * w_x
        dv_vel = eye - 2.0 * tau[:, None, None] * w_x
        A_pose = np.empty((n, 2, 6))
        A_vel = np.empty((n, 2, 3))
        A_pose[:, 0] = g_r[:, None] * np.einsum("ni,nij->nj", u, dr_pose)
        A_pose[:, 1] = g_rr[:, None] * (np.einsum("ni,nij->nj", d_ra, dr_pose) + np.einsum("ni,nij->nj", u, dv_pose))
        A_vel[:, 0] = g_r[:, None] * np.einsum("ni,nij->nj", u, dr_vel)
        A_vel[:, 1] = g_rr[:, None] * (np.einsum("ni,nij->nj", d_ra, dr_vel) + np.einsum("ni,nij->nj", u, dv_vel))
        A_tgt = np.stack([-g_r[:, None] * u, -g_rr[:, None] * d_ra], 1)
        z = np.stack([m.sar.range_m[js], m.sar.range_rate_mps[js]], -1)
        sig = np.broadcast_to(noise.sar_sigmas(s), (n, 2))
        at = gtsam.Values()
        at.insert(K.X(kk), gtsam.Pose3(gtsam.Rot3(nav_prev.C_eb), nav_prev.r_e))
        at.insert(K.V(kk), np.asarray(nav_prev.v_e, dtype=float))
        at.insert(K.T(tid), gtsam.Point3(*t_lin))
        at.insert(K.S(c), np.asarray(b_lin, dtype=float))
        terms = [(K.X(kk), A_pose.reshape(2 * n, 6)), (K.V(kk), A_vel.reshape(2 * n, 3)),
                 (K.T(tid), A_tgt.reshape(2 * n, 3)), (K.S(c), Hb.reshape(2 * n, -1))]
        return terms, (z - h).reshape(-1), sig.reshape(-1), at

    def _sar_kinematics(self, k, nav_prev: Nav, times):
        """Antenna position and velocity at SAR sample ``times`` in (t_(k-1), t_k] from the guess
        ``nav_prev`` at keyframe k-1 and the IMU increments between (the preintegration's
        kinematics: Earth-rate and Coriolis compensated increments, gravity at the interval),
        with their Jacobians wrt the attitude perturbation at k-1, and the time from it.

        The attitude error's effect through the integrated specific force is kept (first order);
        gravity's and the Coriolis term's change with the state over a second are neglected
        (below 1e-6 m).
        """
        lever = np.asarray(self.s.sar_lever_arm_b_m, dtype=float)
        C0, r0, v0 = nav_prev.C_eb, np.asarray(nav_prev.r_e, float), np.asarray(nav_prev.v_e, float)
        n = times.size
        if k == 0:
            w_eb = self.m.imu.dtheta_b_rad[0] / (self.t_imu[1] - self.t_imu[0]) - C0.T @ earth.OMEGA_IE_E
            rel = np.broadcast_to(np.eye(3), (n, 3, 3))
            w = np.broadcast_to(w_eb, (n, 3))
            dr_sf = dv_sf = np.zeros((n, 3))
            r, v, tau = np.broadcast_to(r0, (n, 3)), np.broadcast_to(v0, (n, 3)), np.zeros(n)
        else:
            dth_e, dv_c, dt, g_e = self.compensation(k, nav_prev)
            cum = np.vstack([np.zeros(3), np.cumsum(dth_e, axis=0)])
            rel_b = Rotation.from_rotvec(cum).as_matrix()  # (N+1, 3, 3): body at each boundary
            dv_e = np.einsum("ij,njk,nk->ni", C0, rel_b[:-1], dv_c)  # specific-force increments, ECEF
            tb = np.concatenate([[0.0], np.cumsum(dt)])
            vsf = np.vstack([np.zeros(3), np.cumsum(dv_e, axis=0)])  # integrated specific force
            rsf = np.vstack([np.zeros(3), np.cumsum(0.5 * (vsf[:-1] + vsf[1:]) * dt[:, None], axis=0)])
            tau = times - self.t[k - 1]
            i = np.clip(np.searchsorted(tb, tau - 1e-12) - 1, 0, dt.size - 1)  # the sample holding each time
            frac = tau - tb[i]
            a_sf = dv_e[i] / dt[i][:, None]
            dv_sf = vsf[i] + a_sf * frac[:, None]
            dr_sf = rsf[i] + vsf[i] * frac[:, None] + 0.5 * a_sf * frac[:, None] ** 2
            rel = rel_b[i]
            w = dth_e[i] / dt[i][:, None]
            r = r0 + v0 * tau[:, None] + 0.5 * g_e * tau[:, None] ** 2 + dr_sf
            v = v0 + g_e * tau[:, None] + dv_sf
        l_b = np.einsum("nij,j->ni", rel, lever)  # lever arm in the body axes of k-1
        wl_b = np.einsum("nij,nj->ni", rel, np.cross(w, lever))
        r_a = r + l_b @ C0.T
        v_a = v + wl_b @ C0.T
        # What turns with the attitude is the specific force; the Coriolis part of the compensated
        # increments (-2 omega_ie x v per second, removed in body axes of the same attitude) does not.
        cor = 2.0 * np.cross(earth.OMEGA_IE_E, v0)
        sf_v = dv_sf + cor * tau[:, None]
        sf_r = dr_sf + 0.5 * cor * tau[:, None] ** 2
        J_rw = -np.einsum("ij,njk->nik", C0, skew(l_b + sf_r @ C0))
        J_vw = -np.einsum("ij,njk->nik", C0, skew(wl_b + sf_v @ C0))
        return r_a, v_a, J_rw, J_vw, tau

    def sar_factors_at(self, values):
        """Every SAR factor built again at the solution in ``values``: yields (block number, factor)."""
        for i, (k, c, js) in enumerate(self.sar_blocks):
            if i in self.sar_dropped:  # left out by the online IMU watch
                continue
            tid = int(self.m.sar.target_id[js[0]])
            nav = Nav.from_values(values, max(k - 1, 0))
            t_lin = np.asarray(values.atPoint3(K.T(tid)))
            self.sar_lin_targets[tid] = t_lin
            yield i, self.sar_factor(k, c, js, nav, t_lin, values.atVector(K.S(c)))

    def sar_offset(self, values):
        """Largest distance (m) of a target in ``values`` from where its SAR factors were last linearized."""
        return max((float(np.linalg.norm(values.atPoint3(K.T(t)) - p)) for t, p in self.sar_lin_targets.items()),
                   default=0.0)
