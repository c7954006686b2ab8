"""The EKF's measurement update (Joseph form), feedback, the height pseudo-measurement and SAR."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from fgsar.models import earth, noise, strapdown
from fgsar.models.attitude import cross, skew
from fgsar.models.measurements import sar_bias_rows, sar_range, sar_range_rate, target_height, terrain_height
from fgsar.models.noise import sar_bias_prior_var, sar_sigmas

from .options import PREDICTION_INFLATION_BY_FILTER, PREDICTION_INFLATION_BY_RECEIVER


@lru_cache(maxsize=64)
def _gate_table(gate_sigma, rows):
    from scipy.stats import chi2, norm

    p = 1.0 - 2.0 * norm.sf(gate_sigma)  # the two-sided probability of a gate_sigma normal deviate
    return np.concatenate([[np.inf], chi2.ppf(p, df=np.arange(1, rows + 1))])


def gate_thresholds(gate_sigma, rows):
    """NIS gates for 0 .. ``rows`` degrees of freedom: the chi-square quantile with the
    probability of a ``gate_sigma`` normal deviate (index 0: no rows left, never rejected)."""
    return _gate_table(float(gate_sigma), int(rows))


def rows_out(y, H, Rm, keep):
    """An update's rows (R, k) without those not in ``keep`` (R, k) bool: their innovation and
    their row of ``H`` zeroed, their noise decoupled to 1 (so they whiten to exactly 0). Returns
    ``y, H, Rm`` and the pairs of kept rows (R, k, k)."""
    pair = keep[:, :, None] & keep[:, None, :]
    Rm = np.where(pair, Rm, 0.0) + np.eye(y.shape[1]) * (~keep)[:, :, None]
    return np.where(keep, y, 0.0), H * keep[:, :, None], Rm, pair


class Updates:
    """Updates and feedback (a mixin of the filter)."""

    def _height_update(self, x, P):
        """The terrain height at each target as a pseudo-measurement of its height (once: the
        target is static, so where in the filter's time it enters does not matter)."""
        L = self.L
        for j, sl in enumerate(L.targets):
            got = [terrain_height(m.targets, j) for m in self.missions]
            if any(g is None for g in got):
                continue
            z = np.array([g[0] for g in got])
            var = np.array([g[1] ** 2 for g in got])
            h, up = target_height(x[:, sl])
            H = np.zeros((self.R, 1, L.n))
            H[:, 0, sl] = up
            x, P = self._update(x, P, (z - h)[:, None], H, var[:, None, None], kind="height")
        return x, P

    def _update(self, x, P, y, H, Rm, minority=False, kind="other"):
        """Joseph-form update of all runs. y (R, k), H (R, k, n), Rm (R, k, k).

        With ``gate_sigma`` (the default), rows are screened first: while a run's normalized
        innovation squared (NIS) exceeds the chi-square gate for its remaining rows, the row with
        the largest w-test statistic ``|(S^-1 y)_i| / sqrt((S^-1)_ii)`` (the most likely single
        outlier, Baarda's test) is excluded (its row of ``H`` and ``y`` zeroed, its noise row
        decoupled), so one bad pseudorange costs its own row, not the epoch's update.
        ``minority`` (the GNSS updates): at most a minority of the rows is excluded; a run whose
        update still fails the gate then keeps all its rows, as the graph's screen
        (``noise.minority``): the prediction is what is off, and excluding the rows that would
        correct it makes every following epoch worse (a cascade). ``kind``: the update's kind,
        for the rejections' count by kind.
        """
        keep = None
        S = H @ P @ np.swapaxes(H, -1, -2) + Rm
        Lc = np.linalg.cholesky(S)
        w = np.linalg.solve(Lc, y[..., None])[..., 0]  # whitened innovations
        if self.opt.gate_sigma is not None:
            keep = np.ones(y.shape, bool)
            # The NIS is |w|^2; only an update that fails the gate is screened (and solved again).
            if np.any(np.sum(w**2, axis=1) > gate_thresholds(self.opt.gate_sigma, y.shape[1])[y.shape[1]]):
                y, H, Rm, keep, whole = self._screen(P, y, H, Rm, minority)
                if whole.any():
                    P, coast = self._inflated(P, y, H, Rm, whole)
                    if coast.any():  # no widening explains the update ("added-coast"): skip it
                        keep = np.where(coast[:, None], False, keep)
                        y, H, Rm, _ = rows_out(y, H, Rm, keep)
                S = H @ P @ np.swapaxes(H, -1, -2) + Rm
                Lc = np.linalg.cholesky(S)
                w = np.linalg.solve(Lc, y[..., None])[..., 0]
        PHt = P @ np.swapaxes(H, -1, -2)
        K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PHt, -1, -2)), -1, -2)  # P H' S^-1
        x = x + np.einsum("rnk,rk->rn", K, y)
        IKH = np.eye(self.L.n) - K @ H
        # P = (I - K H) P (I - K H)' + K R K'
        P = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ Rm @ np.swapaxes(K, -1, -2)
        P = 0.5 * (P + np.swapaxes(P, -1, -2))
        if keep is not None:
            w = np.where(keep, w, np.nan)  # excluded rows: whitened to exactly 0, not innovations
            n_out = np.count_nonzero(~keep, axis=1)
            self.rejected += n_out
            self.rejected_kind[kind] = self.rejected_kind.get(kind, 0) + n_out
        self.innov.append(w)
        return x, P

    def _baro_jump(self, kb, P, y, H, Rm):
        """A step of the baro error at baro sample ``kb``, as the graph's (``GraphBuilder._baro_jump``):
        the innovation less the post-fit residual of the last sample taken (at most two back),
        beyond ``gate_sigma`` times the sigma of that difference (white noise twice, the baro error's
        Gauss-Markov change over the interval), with the innovation within the gate with the baro
        error's whole sigma added (a larger one is the gate's). A first failure holds the sample out
        (zeroed, counted as a baro rejection); a second at the next sample, of the same size within
        the test's reach, confirms a step (one that grows is a pulled prediction, an INS fault: the
        sample is taken and the gate judges it): the baro error's variance grows by
        (``noise.JUMP_STEP_SIGMAS`` times the jump) squared; counted per run (``baro_jumps``). Without it a +20 m baro step (sgps, 600 s) gave the EKF 6.4 m RMS
        against 2.9 m clean. Returns ``P, y, H, held (R, 1)``."""
        s = self.spec
        held = np.zeros(y.shape, bool)
        if self.opt.gate_sigma is None:
            return P, y, H, held
        ok = self._baro_ref_k >= kb - 2
        if not ok.any():
            return P, y, H, held
        t = self.missions[0].baro.time_s
        dt = t[kb] - t[np.clip(self._baro_ref_k, 0, kb)]
        sig = np.sqrt(2.0 * s.baro_noise_sigma_m**2 + 2.0 * s.baro_gm_sigma_m**2 * (1.0 - np.exp(-dt / s.baro_gm_tau_s)))
        d = y[:, 0] - self._baro_ref
        stat = np.where(ok, np.abs(d) / sig, 0.0)
        self.baro_jump_stat = np.maximum(self.baro_jump_stat, stat)
        bad = stat > self.opt.gate_sigma
        if bad.any():
            S = np.einsum("rin,rnm,rim->ri", H, P, H)[:, 0] + Rm[:, 0, 0] + s.baro_gm_sigma_m**2
            bad &= np.abs(y[:, 0]) <= self.opt.gate_sigma * np.sqrt(S)
        was = self._baro_pend_k >= kb - 1
        # a step holds its size against the same reference; a prediction pulled by an INS fault
        # does not (its error grows): then neither held nor confirmed, the gate judges the sample
        same = np.abs(d - self._baro_pend_d) <= self.opt.gate_sigma * sig
        confirm, first = bad & was & same, bad & ~was
        self._baro_pend_k = np.where(first, kb, np.where(ok & ~first, -(10**9), self._baro_pend_k))
        self._baro_pend_d = np.where(first, d, self._baro_pend_d)
        if confirm.any():
            P = P.copy()
            i = self.L.baro.start
            P[confirm, i, i] += (noise.JUMP_STEP_SIGMAS * d[confirm]) ** 2
            self.baro_jumps += confirm
        if first.any():
            held[:, 0] = first
            y, H = np.where(held, 0.0, y), np.where(held[..., None], 0.0, H)
            self.rejected += first
            self.rejected_kind["baro"] = self.rejected_kind.get("baro", 0) + first.astype(np.int64)
        return P, y, H, held

    def _remember_baro(self, kb, z, nav, x, taken):
        """Baro sample ``kb`` (``z``, (R,)) against the epoch's final solution (after every update
        at its time: a GNSS update after it can move the height by metres when the prediction was
        off), where it was taken (``taken`` (R,): not held out, not excluded by the gate):
        ``_baro_jump``'s reference."""
        if self.opt.gate_sigma is None:
            return
        resid = z - (earth.ecef_to_geodetic(nav.r_e)[:, 2] + x[:, self.L.baro.start] + x[:, self.L.p.start + 2])
        self._baro_ref_k = np.where(taken, kb, self._baro_ref_k)
        self._baro_ref = np.where(taken, resid, self._baro_ref)

    def _screen(self, P, y, H, Rm, minority=False):
        """Fault detection and exclusion (see :meth:`_update`); returns the masked ``y, H, Rm``,
        the kept rows ``(R, k)`` and the runs given back every row ``(R,)`` (``minority``)."""
        R, k = y.shape
        y0, H0, Rm0 = y, H, Rm
        keep = np.ones((R, k), bool)
        thr = gate_thresholds(self.opt.gate_sigma, k)
        HPHt0 = HPHt = H @ P @ np.swapaxes(H, -1, -2)
        cap = (k - 1) // 2 if minority else k  # rows a run may lose
        whole = np.zeros(R, bool)  # runs given back every row
        for _ in range(k):
            S = HPHt + Rm
            Sinv = np.linalg.inv(S)
            a = np.einsum("rij,rj->ri", Sinv, y)
            nis = np.einsum("ri,ri->r", y, a)
            bad = (nis > thr[np.count_nonzero(keep, axis=1)]) & ~whole
            back = bad & (np.count_nonzero(~keep, axis=1) >= cap)
            if back.any():  # a majority failing (``minority``): those runs keep every row
                whole |= back
                bad &= ~back
                keep[back] = True
                y = np.where(back[:, None], y0, y)
                H = np.where(back[:, None, None], H0, H)
                Rm = np.where(back[:, None, None], Rm0, Rm)
                HPHt = np.where(back[:, None, None], HPHt0, HPHt)
            if not bad.any():
                break
            wtest = np.where(keep, np.abs(a) / np.sqrt(np.diagonal(Sinv, axis1=1, axis2=2)), -1.0)
            worst = np.argmax(wtest, axis=1)
            keep[np.flatnonzero(bad), worst[bad]] = False
            y, H, Rm, pair = rows_out(y, H, Rm, keep)
            HPHt = np.where(pair, HPHt, 0.0)
        return y, H, Rm, keep, whole

    def _inflated(self, P, y, H, Rm, runs):
        """``P`` with the predicted covariance of the strapdown's position, velocity and attitude
        errors and of the receiver clock (the states a fault in the prediction lives in: an IMU
        fault, a clock jump) widened by the factor ``f`` that brings the update's normalized
        innovation squared down to its mean (the row count), in ``runs`` (R,) bool: the runs whose
        update a majority of rows failed (:meth:`_screen`, ``minority``). By
        ``EkfOptions.prediction_inflation``: "scaled", ``D P D`` with ``D`` the square root of
        ``f`` on those states and 1 elsewhere (their correlations with the rest keep their
        coefficients); "added", ``P + (f - 1) P_ff`` with ``P_ff`` those states' block of ``P``
        (a positive semi-definite addition: process noise of the fault's shape, independent of
        the other states, whose covariances with them are kept). Either keeps ``P`` positive
        definite. The factor is found by bisection on its logarithm, between 1 and 1e6 (a CHOICE:
        sigmas at most 1,000 times the prediction's). "added-coast": "added", but a run whose NIS
        still exceeds the row count at that cap is not widened, and is returned in ``coast``
        (:meth:`_update` then leaves out all its rows: a prediction fault does not explain the
        update, so neither the widening nor the rows are trusted). "by-receiver":
        ``options.PREDICTION_INFLATION_BY_FILTER``'s form for the filter and the Mission's receiver,
        where it has one, else ``options.PREDICTION_INFLATION_BY_RECEIVER``'s.
        Returns ``(P, coast (R,) bool)``."""
        L, k = self.L, y.shape[1]
        form = self.opt.prediction_inflation
        if form == "by-receiver":
            form = PREDICTION_INFLATION_BY_FILTER.get((self.opt.name, self.receiver), PREDICTION_INFLATION_BY_RECEIVER[self.receiver])
        states = np.zeros(L.n, bool)
        for sl in (L.p, L.v, L.psi, L.clock):
            if sl is not None:
                states[sl] = True
        r = np.flatnonzero(runs)
        Pr, Hr, Rr, yr = P[r], H[r], Rm[r], y[r]
        if form in ("added", "added-coast"):
            Pff = np.where(states[:, None] & states[None, :], Pr, 0.0)

            def scaled(log_f):
                return Pr + np.expm1(log_f)[:, None, None] * Pff
        else:

            def scaled(log_f):
                d = np.where(states, np.exp(0.5 * log_f)[:, None], 1.0)  # (len(r), n)
                return Pr * d[:, :, None] * d[:, None, :]

        def nis(log_f):
            S = Hr @ scaled(log_f) @ np.swapaxes(Hr, -1, -2) + Rr
            return np.einsum("ri,ri->r", yr, np.linalg.solve(S, yr[..., None])[..., 0])

        lo, hi = np.zeros(r.size), np.full(r.size, np.log(1e6))
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            high = nis(mid) > k
            lo, hi = np.where(high, mid, lo), np.where(high, hi, mid)
        coast = np.zeros(P.shape[0], bool)
        if form == "added-coast":
            at_cap = nis(np.full(r.size, np.log(1e6))) > k
            coast[r[at_cap]] = True
            hi = np.where(at_cap, 0.0, hi)
        P = P.copy()
        P[r] = scaled(hi)
        return P, coast

    def _feedback(self, nav, x):
        """Correct the strapdown with the estimated navigation errors and reset them; with
        ``slip_reference="fed-back"`` the antenna's correction is summed into
        ``_antenna_fed_back_e`` (the slip test's reference, which moves with every correction so
        that what it measures is the mechanization's motion alone)."""
        L = self.L
        lla = earth.ecef_to_geodetic(nav.r_e)
        c_en = earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])
        r_e = nav.r_e - np.einsum("rij,rj->ri", c_en, x[:, L.p])
        v_e = nav.v_e - np.einsum("rij,rj->ri", c_en, x[:, L.v])
        corr_n = Rotation.from_rotvec(x[:, L.psi]).as_matrix()  # C_nb_true = (I + [psi x]) C_nb_ins
        C_eb = c_en @ corr_n @ np.swapaxes(c_en, -1, -2) @ nav.C_eb
        if self.opt.slip_reference == "fed-back":
            self._antenna_fed_back_e = self._antenna_fed_back_e + (r_e - nav.r_e) + np.einsum(
                "rij,j->ri", C_eb - nav.C_eb, self.spec.gps_lever_arm_b_m)
        if self.watch is not None:
            self.watch.fed_back(x)
        x = x.copy()
        x[:, L.p] = 0.0
        x[:, L.v] = 0.0
        x[:, L.psi] = 0.0
        return strapdown.NavState(nav.t_s, r_e, v_e, C_eb, nav.dtheta_prev_b, nav.dv_prev_b), x

    def _antenna(self, nav, lever_b):
        """Antenna position, NED lever arm, C_en, C_ne at the nominal state."""
        lla = earth.ecef_to_geodetic(nav.r_e)
        c_en = earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])
        c_ne = np.swapaxes(c_en, -1, -2)
        l_e = np.einsum("rij,j->ri", nav.C_eb, lever_b)
        l_n = np.einsum("rij,rj->ri", c_ne, l_e)
        return nav.r_e + l_e, l_n, c_en, c_ne

    def _H_position(self, d_r_e, l_n, c_ne):
        """Rows for the nav errors of a measurement with dh/dr_ant = d_r_e (R, k, 3)."""
        d_n = np.einsum("rij,rkj->rki", c_ne, d_r_e)
        Hp = -d_n
        Hpsi = -np.einsum("rki,rij->rkj", d_n, skew(l_n))
        return Hp, Hpsi

    # ---------------------------------------------------------------- SAR
    def _sar_update(self, js, nav, x, P):
        L, s, R = self.L, self.spec, self.R
        m0 = self.missions[0]
        full = self.opt.sar_bias == "full"
        for j in js:
            tid = int(m0.sar.target_id[j])
            ts = L.targets[self.target_ids.index(tid)]
            sb = L.sar_slots[self.coll_slot[j]]
            r_a, l_n, c_en, c_ne = self._antenna(nav, s.sar_lever_arm_b_m)
            # Antenna velocity: IMU velocity plus the lever-arm term from the last IMU rate.
            w_ib_b = nav.dtheta_prev_b * s.imu_rate_hz
            w_eb_b = w_ib_b - np.einsum("rji,j->ri", nav.C_eb, earth.OMEGA_IE_E)
            v_a = nav.v_e + np.einsum("rij,rj->ri", nav.C_eb, cross(w_eb_b, s.sar_lever_arm_b_m))
            r_t = x[:, ts]
            rho, dra, drt = sar_range(r_a, r_t, 0.0)
            rhod, drra, drva, drrt = sar_range_rate(r_a, v_a, r_t, 0.0)
            if self.sar_first[j]:
                x, P = self._new_collection(x, P, sb, rho, rhod)
            # h, dh/drho, dh/drhodot and the bias rows (sar_collection_model).
            h, gr, grr, Hb = sar_bias_rows(rho, rhod, x[:, sb], full)
            y = self.sar_z[:, j] - h
            H = np.zeros((R, 2, L.n))
            Hp, Hpsi = self._H_position(np.stack([gr[:, None] * dra, grr[:, None] * drra], 1), l_n, c_ne)
            H[:, :, L.p], H[:, :, L.psi] = Hp, Hpsi
            H[:, 1, L.v] = -np.einsum("rij,rj->ri", c_ne, grr[:, None] * drva)
            H[:, :, sb] = Hb
            H[:, 0, ts] = gr[:, None] * drt
            H[:, 1, ts] = grr[:, None] * drrt
            sig_r, sig_rr = sar_sigmas(s)
            Rm = np.zeros((R, 2, 2))
            Rm[:, 0, 0] = sig_r**2
            Rm[:, 1, 1] = sig_rr**2
            x, P = self._update(x, P, y, H, Rm, kind="sar")
            nav, x = self._feedback(nav, x)
        return nav, x, P

    def _new_collection(self, x, P, sb, rho, rhod):
        """Start a collection's SAR bias states: zero, uncorrelated, at their prior variance."""
        var = sar_bias_prior_var(self.spec, rho, rhod, self.opt.sar_bias == "full")
        x[:, sb] = 0.0
        P[:, sb, :] = 0.0
        P[:, :, sb] = 0.0
        i = np.arange(sb.start, sb.stop)
        P[:, i, i] = var
        return x, P
