"""The EKF's GNSS rows: pseudoranges (sgps, dgps) and double differences (cpgps), with the shared noise."""

from __future__ import annotations

import numpy as np

from fgsar.estimators.ekf.updates import rows_out
from fgsar.models import noise
from fgsar.models.measurements import double_difference_matrix, elevation, pseudorange
from fgsar.models.noise import new_arc_ambiguity_sigma_m


class GnssUpdates:
    """The GNSS rows and channel bookkeeping (a mixin of the filter)."""

    # ---------------------------------------------------------- GNSS model
    def _station_tropo_sigma(self):
        return noise.station_tropo_sigma_m(self.spec, self.missions[0].gnss.base_position_e_m)

    def _rb(self, ids):
        """State index of each channel's satellite range error (empty channels: the first slot)."""
        return self.L.rbias.start + self.sat_slot[np.maximum(ids, 0)]

    def gnss_noise(self, k, r_ant):
        """The GNSS noise the filter assumes at epoch ``k`` for antenna positions ``r_ant`` (R, 3):
        ``noise.gnss_noise``, the graph's function; without a station-troposphere state its
        variance goes to the channels' range-error budget."""
        g0 = self.missions[0].gnss
        if not self.rx.differential:
            return noise.gnss_noise(self.spec, self.rx, r_ant, self.obs["rover", "sv_position_e_m"][:, k])
        return noise.gnss_noise(self.spec, self.rx, r_ant, self.obs["rover", "sv_position_e_m"][:, k],
                                g0.base_position_e_m, self.obs["base", "sv_position_e_m"][:, k],
                                station_in_channels=self.L.trop is None)

    def _white_range_error(self, var, used):
        """Without range-error states: ``white_range_error_scale`` times the budget's variance
        ``var`` (R, m) on the used channels' diagonal, (R, u, u); 0 (or None for cpgps) when not
        asked for."""
        scale = self.opt.white_range_error_scale
        if self.L.rbias is not None or scale is None:
            return None if self.rx.carrier else 0.0
        sig2 = var[:, used]
        out = np.zeros(sig2.shape + (sig2.shape[-1],))
        i = np.arange(sig2.shape[-1])
        out[:, i, i] = scale * sig2
        return out

    def _pseudorange_rows(self, x, measured, r_ant, sv_r, l_n, c_ne, ids, used):
        """Innovations and H of (corrected) pseudoranges: geometry + clock + range bias."""
        L = self.L
        h, d = pseudorange(r_ant[:, None, :], sv_r, x[:, L.clock.start][:, None])
        if L.rbias is not None:
            h = h + x[:, self._rb(ids)]
        y = (measured - h)[:, used]
        Hp, Hpsi = self._H_position(d[:, used], l_n, c_ne)
        H = np.zeros((self.R, used.size, L.n))
        H[:, :, L.p], H[:, :, L.psi] = Hp, Hpsi
        H[:, :, L.clock.start] = 1.0
        if L.rbias is not None:
            H[:, np.arange(used.size), self._rb(ids)[used]] = 1.0
        return y, H

    def _clock_jump(self, x, P, y, H, Rm):
        """A receiver clock jump (receivers step their clock by whole milliseconds, 300 km): when
        the median of an epoch's pseudorange innovations (three channels or more) exceeds
        ``gate_sigma`` times the largest innovation sigma, the common part is the clock's, not
        the channels': the clock bias state takes the median and its variance that sigma squared
        (a CHOICE: the repair known to one innovation's sigma), and the innovations lose it;
        counted per run (``clock_jumps``). Without it the gate excluded every row of the epoch
        and the next ones (a 1 ms jump, sgps, 700 s: 213 m RMS, 1,538 rows rejected)."""
        if self.opt.gate_sigma is None or y.shape[1] < 3:
            return x, P, y
        S = H @ P @ np.swapaxes(H, -1, -2) + Rm
        sig = np.sqrt(np.max(np.diagonal(S, axis1=1, axis2=2), axis=1))  # (R,)
        med = np.median(y, axis=1)
        jump = np.abs(med) > self.opt.gate_sigma * sig
        if not jump.any():
            return x, P, y
        c = self.L.clock.start
        x, P = x.copy(), P.copy()
        x[jump, c] += med[jump]
        P[jump, c, c] += sig[jump] ** 2
        self.clock_jumps += jump
        return x, P, np.where(jump[:, None], y - med[:, None], y)

    def _range_jump(self, k, ids, used, P, y, H, Rm, code_sigma_m, range_error_var):
        """Range-error jumps, as the graph's (``GnssRows._range_jumps``): a satellite's innovation
        less its reference (its post-fit residual at its last epoch taken, at most two back), less
        the median of that over the satellites (three or more; the clock's change), beyond
        ``gate_sigma`` times sqrt(2) times the white code sigma, for a minority of them, and with
        the innovation within the gate with the satellite's whole range-error budget
        ``range_error_var`` (R, m) added to its variance (as the graph's screen; a larger one is
        the gate's). A first failure holds the row out (zeroed, counted as rejected); a second at
        the next epoch confirms a step: the satellite's range-error variance grows by
        (``noise.JUMP_STEP_SIGMAS`` times the jump) squared, as the graph's link, and the row is
        taken; counted per run (``range_jumps``). Without it a +10 m step on one satellite (sgps,
        600 s) gave 5.9 m RMS against 2.9 m clean. Returns ``P, y, H, held (R, u)``."""
        held = np.zeros(y.shape, bool)
        if self.opt.gate_sigma is None or self.L.rbias is None or used.size < 3:
            return P, y, H, held
        slots = self.sat_slot[ids[used]]
        # a failure two or more epochs old is forgotten (the satellite was not tested since)
        self._pend &= self._pend_epoch >= k - 1
        ok = self._ref_epoch[:, slots] >= k - 2  # (R, u): a reference at most two epochs back
        n_ok = np.count_nonzero(ok, axis=1)
        if n_ok.max() < 3:
            return P, y, H, held
        d = np.where(ok, y - self._ref_val[:, slots], np.nan)
        srt = np.sort(d, axis=1)  # NaN last: the median of each run's finite entries
        rows = np.arange(d.shape[0])
        lo, hi = np.maximum(n_ok - 1, 0) // 2, np.maximum(n_ok, 1) // 2
        d = d - 0.5 * (srt[rows, lo] + srt[rows, hi])[:, None]
        sig = np.sqrt(2.0) * code_sigma_m
        stat = np.where(ok, np.abs(d), 0.0) / sig
        self.range_jump_stat = np.maximum(self.range_jump_stat, stat.max(axis=1))
        bad = (stat > self.opt.gate_sigma) & (n_ok >= 3)[:, None]
        bad &= (np.count_nonzero(bad, axis=1) <= (n_ok - 1) // 2)[:, None]
        self._pend_epoch[:, slots] = np.where(ok, k, self._pend_epoch[:, slots])
        if not bad.any():
            self._pend[:, slots] &= ~ok
            return P, y, H, held
        s_diag = np.einsum("rin,rnm,rim->ri", H, P, H) + np.diagonal(Rm, axis1=1, axis2=2) + range_error_var[:, used]
        bad &= np.abs(y) <= self.opt.gate_sigma * np.sqrt(s_diag)
        was = self._pend[:, slots]
        confirm, held = bad & was, bad & ~was
        self._pend[:, slots] = np.where(ok, held, was)
        if confirm.any():
            P = P.copy()
            r, c = np.nonzero(confirm)
            i = self.L.rbias.start + slots[c]
            P[r, i, i] += (noise.JUMP_STEP_SIGMAS * d[r, c]) ** 2
            self.range_jumps += np.count_nonzero(confirm, axis=1)
            if self.watch is not None:  # the satellite's range error stepped, not the antenna
                self.watch.forget(r, slots[c])
        if held.any():
            y, H = np.where(held, 0.0, y), np.where(held[..., None], 0.0, H)
            n_out = np.count_nonzero(held, axis=1)
            self.rejected += n_out
            self.rejected_kind["gnss"] = self.rejected_kind.get("gnss", 0) + n_out
        return P, y, H, held

    def _remember_post_fit(self, ids, used, k, x_before, x, y, H, held):
        """The post-fit residuals ``y - H dx`` of epoch k's rows taken (not excluded by the gate,
        not held out by ``_range_jump``), by satellite: the references of the next epochs'
        ``_range_jump``."""
        if self.L.rbias is None or self.opt.gate_sigma is None:
            return
        post = y - np.einsum("run,rn->ru", H, x - x_before)
        w = self.innov[-1]
        if held.any():
            w[held] = np.nan  # held rows: no innovation, as the gate's exclusions
        taken = np.isfinite(w)
        slots = self.sat_slot[ids[used]]
        r, c = np.nonzero(taken)
        self._ref_epoch[r, slots[c]] = k
        self._ref_val[r, slots[c]] = post[r, c]

    def _code_taken(self, k, used, taken_used):
        """Epoch k's channels ``used`` whose rows were taken (``taken_used`` (R, u)), for the IMU
        watch (``imu_watch``)."""
        taken = np.zeros((self.R, self.channels), dtype=bool)
        taken[:, used] = taken_used
        self._taken = (k, taken)

    def _gnss_update(self, k, nav, x, P):
        L, s, R = self.L, self.spec, self.R
        g0 = self.missions[0].gnss
        ids = g0.sv_id[k]
        used = np.flatnonzero(ids > 0)
        r_ant, l_n, c_en, c_ne = self._antenna(nav, s.gps_lever_arm_b_m)
        sv_r = self.obs["rover", "sv_position_e_m"][:, k]  # (R, m, 3)
        pr_r = self.obs["rover", "pseudorange_m"][:, k]
        nz = self.gnss_noise(k, r_ant)
        if not self.rx.differential:
            self._channel_changes(ids, x, P, nz.range_error_var_m2)
            y, H = self._pseudorange_rows(x, pr_r, r_ant, sv_r, l_n, c_ne, ids, used)
            Rm = np.broadcast_to(np.eye(used.size) * nz.code_sigma_m**2, (R, used.size, used.size)).copy()
            Rm = Rm + self._white_range_error(nz.range_error_var_m2, used)
            x, P, y = self._clock_jump(x, P, y, H, Rm)
            P, y, H, held = self._range_jump(k, ids, used, P, y, H, Rm, nz.code_sigma_m, nz.range_error_var_m2)
            x1, P1 = self._update(x, P, y, H, Rm, minority=True, kind="gnss")
            self._remember_post_fit(ids, used, k, x, x1, y, H, held)
            self._code_taken(k, used, np.isfinite(self.innov[-1]))
            return x1, P1
        r_base = g0.base_position_e_m
        sv_b = self.obs["base", "sv_position_e_m"][:, k]
        pr_b = self.obs["base", "pseudorange_m"][:, k]
        if self.rx.station_corrected:
            self._channel_changes(ids, x, P, nz.range_error_var_m2)
            corrected = noise.dgps_corrected(pr_r, pr_b, sv_b, r_base)
            y, H = self._pseudorange_rows(x, corrected, r_ant, sv_r, l_n, c_ne, ids, used)
            if L.trop is not None:
                mt = nz.station_tropo_partial
                y = y - (mt * x[:, L.trop])[:, used]
                H[:, :, L.trop.start] = mt[:, used]
            Rm = np.broadcast_to(np.eye(used.size) * nz.code_sigma_m**2, (R, used.size, used.size)).copy()
            Rm = Rm + self._white_range_error(nz.range_error_var_m2, used)
            x, P, y = self._clock_jump(x, P, y, H, Rm)
            P, y, H, held = self._range_jump(k, ids, used, P, y, H, Rm, nz.code_sigma_m, nz.range_error_var_m2)
            x1, P1 = self._update(x, P, y, H, Rm, minority=True, kind="gnss")
            self._remember_post_fit(ids, used, k, x, x1, y, H, held)
            self._code_taken(k, used, np.isfinite(self.innov[-1]))
            return x1, P1
        # cpgps: double differences against the highest satellite of the epoch.
        cp_r = self.obs["rover", "carrier_phase_m"][:, k]
        cp_b = self.obs["base", "carrier_phase_m"][:, k]
        epoch = k  # (k is reused below for the row count)
        cmc = cp_r - cp_b - (pr_r - pr_b)
        slipped, no_phase = self._cycle_slips(epoch, ids, r_ant, sv_r, sv_b, r_base, cp_r - cp_b,
                                              (c_en, P[:, L.v, L.v], nz.phase_sd_sigma_m))
        self._channel_changes(ids, x, P, nz.range_error_var_m2, cmc)
        for r, j in zip(*np.nonzero(slipped)):  # restart the ambiguity, keep the ionosphere
            i = L.amb.start + j
            P[r, i, :] = 0.0
            P[r, :, i] = 0.0
            x[r, i] = cmc[r, j]
            P[r, i, i] = self._new_ambiguity_var()
        self.slips.extend((int(epoch), int(j), int(r)) for r, j in zip(*np.nonzero(slipped)))
        if used.size < 2:  # no double difference (an outage, or one satellite left): coast
            self._slip_prev = None
            return x, P
        el = elevation(r_ant[:1], sv_r[:1, used])[0]
        ref = int(np.argmax(el))
        D = double_difference_matrix(used.size, ref)
        geom_r = np.linalg.norm(r_ant[:, None, :] - sv_r, axis=-1)
        geom_b = np.linalg.norm(sv_b - r_base, axis=-1)
        _, d = pseudorange(r_ant[:, None, :], sv_r, 0.0)
        sd_geom = (geom_r - geom_b)[:, used]
        Hp1, Hpsi1 = self._H_position(d[:, used], l_n, c_ne)
        Hp, Hpsi = np.einsum("ij,rjk->rik", D, Hp1), np.einsum("ij,rjk->rik", D, Hpsi1)
        iono = x[:, self._rb(ids)[used]] if L.rbias is not None else 0.0
        trop = nz.station_tropo_partial[:, used] * x[:, L.trop] if L.trop is not None else 0.0
        amb = x[:, L.amb][:, used] - iono + trop
        y_phase = np.einsum("ij,rj->ri", D, (cp_r - cp_b)[:, used] - sd_geom - amb)
        y_code = np.einsum("ij,rj->ri", D, (pr_r - pr_b)[:, used] - sd_geom - trop - iono)
        nd = used.size - 1
        k = 2 * nd if self.opt.dd_code else nd
        H = np.zeros((R, k, L.n))
        H[:, :, L.p] = np.concatenate([Hp, Hp], 1)[:, :k]
        H[:, :, L.psi] = np.concatenate([Hpsi, Hpsi], 1)[:, :k]
        H[:, :nd, L.amb.start + used] = D
        if L.rbias is not None:
            # Single-difference ionosphere (code delay): advances the phase, delays the code.
            H[:, :nd, self._rb(ids)[used]] = -D
            if self.opt.dd_code:
                H[:, nd:, self._rb(ids)[used]] = D
        if L.trop is not None:
            mt = nz.station_tropo_partial[:, used]
            H[:, :, L.trop.start] = np.tile(np.einsum("ij,rj->ri", D, mt), (1, k // nd))
        Rm = np.zeros((R, k, k))
        DDt = D @ D.T
        Rm[:, :nd, :nd] = DDt * nz.phase_sd_sigma_m**2  # rover and station phases
        W = self._white_range_error(nz.range_error_var_m2, used)
        if W is not None:
            W = np.einsum("ij,rjk,lk->ril", D, W, D)
            Rm[:, :nd, :nd] += W
        if self.opt.dd_code:
            Rm[:, nd:, nd:] = DDt * nz.code_sigma_m**2
            if W is not None:
                Rm[:, nd:, nd:] += W
            y = np.concatenate([y_phase, y_code], axis=1)
        else:
            y = y_phase
        if no_phase.any():  # a first majority slip verdict: this epoch's carrier rows left out
            keep = np.ones(y.shape, bool)
            keep[no_phase, :nd] = False
            y, H, Rm, _ = rows_out(y, H, Rm, keep)
        x, P = self._update(x, P, y, H, Rm, minority=True, kind="gnss")
        # the channels whose code (or, without double-difference code, phase) rows were taken: a
        # non-reference channel by its row, the reference by any
        fin = np.isfinite(self.innov[-1][:, nd:] if self.opt.dd_code else self.innov[-1][:, :nd])
        rows_taken = np.ones((R, used.size), dtype=bool)
        rows_taken[:, [j for j in range(used.size) if j != ref]] = fin
        rows_taken[:, ref] = fin.any(axis=1)
        self._code_taken(epoch, used, rows_taken)
        if self.opt.slip_reference == "fed-back":
            # This epoch's antenna before its update, and the corrections fed back so far: the
            # next test moves it by every correction since (this update's, the baro's and SAR's).
            self._slip_prev = (epoch, ids.copy(), cp_r - cp_b, r_ant.copy(), self._antenna_fed_back_e.copy())
        else:
            # The corrected antenna position (the error state's position part is fed back next).
            self._slip_prev = (epoch, ids.copy(), cp_r - cp_b, r_ant - np.einsum("rij,rj->ri", c_en, x[:, L.p]), None)
        return x, P

    def _cycle_slips(self, k, ids, r_ant, sv_r, sv_b, r_base, sd_phase, prior):
        """Channels whose carrier phase jumped since the previous epoch: ``(restart (R, m) bool,
        no_phase (R,) bool)``, the second the runs whose carrier rows this epoch's update leaves out.

        The statistic: each channel's change of single-difference phase less the change of
        single-difference range over the antenna's motion, less the median over the channels
        (``noise.slipped_channels``). The motion's reference (``EkfOptions.slip_reference``):
        "fed-back", the previous epoch's antenna moved by every correction fed back since, so
        that the motion is the mechanization's alone; "corrected", the previous epoch's corrected
        antenna (the baro update at this epoch and the SAR updates between then count as motion).
        ``prior`` = (C_en, the velocity covariance (R, 3, 3) before this update, the
        single-difference phase sigma): with ``slip_gate_sigma`` the threshold is the larger of
        ``slip_threshold_m`` and that many sigmas of the statistic as the prediction gives it,
        ``dt^2 g' P_v g + 2 sigma_sd^2`` with ``g`` the line of sight less the mean over the
        continuing channels (the mean standing in for the median, a CHOICE).

        A verdict on half or more of three or more channels is the prediction's error with
        ``slip_majority_restarts_none`` (none restarts). With ``slip_majority_deferred`` too, a
        first such verdict (none at the previous epoch) leaves the run's carrier rows out of this
        epoch's update; the next epoch tells a step from a prediction error: a clean verdict then
        (the phases continue from the jumped values) restarts the channels flagged before (true
        slips at once), another majority keeps them (the prediction is off, and the carrier rows,
        used again, correct it). A pending verdict whose next epoch has no test (a gap, fewer
        than two continuing channels) restarts (a CHOICE: the safe side)."""
        out = np.zeros(sd_phase.shape, dtype=bool)
        no_phase = np.zeros(out.shape[0], dtype=bool)
        due = self._slip_pend_k == k - 1  # a first majority at the previous epoch, judged now
        prev = self._slip_prev
        if prev is None or prev[0] != k - 1 or self.opt.slip_threshold_m is None:
            return out | (self._slip_pend & due[:, None]), no_phase
        _, ids0, phase0, r0, fed0 = prev
        if fed0 is not None:
            r0 = r0 + (self._antenna_fed_back_e - fed0)
        cont = np.flatnonzero((ids > 0) & (ids == ids0))
        if cont.size < 2:
            return out | (self._slip_pend & due[:, None]), no_phase
        sv_r0 = self.obs["rover", "sv_position_e_m"][:, k - 1]
        sv_b0 = self.obs["base", "sv_position_e_m"][:, k - 1]

        def sd_range(sv_rover, sv_base, r):
            return (np.linalg.norm(sv_rover[:, cont] - r[:, None, :], axis=-1)
                    - np.linalg.norm(sv_base[:, cont] - r_base, axis=-1))

        d = (sd_phase[:, cont] - phase0[:, cont]) - (sd_range(sv_r, sv_b, r_ant) - sd_range(sv_r0, sv_b0, r0))
        deferred = self.opt.slip_majority_restarts_none and self.opt.slip_majority_deferred
        threshold = self.opt.slip_threshold_m
        if self.opt.slip_gate_sigma is not None:
            c_en, P_v, sigma_sd = prior
            P_v_e = c_en @ P_v @ np.swapaxes(c_en, -1, -2)
            t = self.missions[0].gnss.time_s
            los = sv_r[:, cont] - r_ant[:, None, :]
            los = los / np.linalg.norm(los, axis=-1, keepdims=True)
            g = los - los.mean(axis=1, keepdims=True)
            var = (t[k] - t[k - 1]) ** 2 * np.einsum("rci,rij,rcj->rc", g, P_v_e, g) + 2.0 * sigma_sd**2
            threshold = np.maximum(threshold, self.opt.slip_gate_sigma * np.sqrt(var))
        hit, _ = noise.slipped_channels(d, threshold,
                                        False if deferred else self.opt.slip_majority_restarts_none)
        out[:, cont] = hit
        if not deferred:
            return out, no_phase
        most = noise.slip_majority(hit)
        first = most & (self._slip_major_k != k - 1)
        step = due & ~most  # the previous epoch's first majority, clean now: slips
        restart = np.where(most[:, None], False, out) | (self._slip_pend & step[:, None])
        self._slip_pend = np.where(first[:, None], out, False)
        self._slip_pend_k = np.where(first, k, -(10**9))
        self._slip_major_k = np.where(most, k, self._slip_major_k)
        return restart, first

    def _channel_changes(self, ids, x, P, range_error_var, code_minus_carrier=None):
        """Per-satellite range errors and per-channel ambiguities at this epoch's channels (in place);
        ``range_error_var`` (R, m): the channels' budgets (``gnss_noise``)."""
        L = self.L
        prev = self.prev_ids
        changed = np.flatnonzero(ids != prev)
        if L.rbias is not None:
            # Each satellite's error is a unit Gauss-Markov process scaled by its budget, which
            # changes with elevation and baseline: a satellite tracked before (at the last epoch
            # or earlier) keeps its state, which with its covariance rows scales with the
            # budget's sigma; a satellite seen for the first time starts from its budget.
            sig2 = range_error_var
            used = np.flatnonzero(ids > 0)
            slots = self.sat_slot[ids[used]]
            seen = self.sat_seen[slots]
            old, new = slots[seen], slots[~seen]
            ratio = np.sqrt(sig2[:, used[seen]] / self.rbias_sigma2[:, old])  # (R, c)
            i = L.rbias.start + old
            x[:, i] *= ratio
            P[:, i, :] *= ratio[:, :, None]
            P[:, :, i] *= ratio[:, None, :]
            i = L.rbias.start + new
            x[:, i] = 0.0
            P[:, i, :] = 0.0
            P[:, :, i] = 0.0
            P[:, i, i] = sig2[:, used[~seen]]
            self.rbias_sigma2[:, slots] = sig2[:, used]
            self.sat_seen[slots] = True
        if L.amb is not None:
            for j in changed:  # a new arc: a new ambiguity
                i = L.amb.start + j
                P[:, i, :] = 0.0
                P[:, :, i] = 0.0
                if ids[j] > 0:
                    x[:, i] = code_minus_carrier[:, j]  # SD carrier minus SD code
                P[:, i, i] = self._new_ambiguity_var()
        self.prev_ids = ids.copy()

    def _new_ambiguity_var(self):
        """Prior variance (m^2) of a new arc's ambiguity (``noise.new_arc_ambiguity_sigma_m``)."""
        return new_arc_ambiguity_sigma_m(self.spec, self.opt.dd_code) ** 2
