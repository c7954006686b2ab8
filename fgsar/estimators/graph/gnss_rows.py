"""The GNSS factors: pseudoranges with range errors (sgps, dgps), double differences (cpgps)."""

from __future__ import annotations

import functools

import numpy as np

from factors import gnss as fgnss
from factors import keys as K
from factors import linear
from factors import sar as fsar
from fgsar.estimators.graph.options import AMBIGUITY_LINK_SIGMA_CYCLES, ZERO_SIGMA
from fgsar.models import noise
from fgsar.models.attitude import skew
from fgsar.models.measurements import elevation, pseudorange
from fgsar.models.noise import new_arc_ambiguity_sigma_m

#: The jump test's threshold over ``gate_sigma`` white code sigmas (sqrt(2) for the difference):
#: a CHOICE, 1.0 (the statistic's largest clean value: 3.64 on tuning seeds, 4.22 on the
#: pre-registered check, ``benchmarks/results/dev-range-jumps-2.json``, against 5).
RANGE_JUMP_MARGIN = 1.0
#: The code level test (``_range_levels``, ``GraphOptions.range_level_test``): the epochs in each
#: of its two windows (a CHOICE: 5 s at 1 Hz, the difference of two means then 0.63 times one
#: residual's sigma, so a 5 m step on dgps is 5 of them; a step is found 3-5 epochs after it).
RANGE_LEVEL_WINDOW = 5


class GnssRows:
    """The builder's GNSS part (a mixin of :class:`GraphBuilder`)."""

    def gnss_noise(self, k, r_ant):
        """The GNSS noise the graph assumes at epoch ``k`` for the antenna at ``r_ant`` (3,):
        ``noise.gnss_noise``, the EKF's function, on a runs axis of one (the graph always has the
        station troposphere as a variable)."""
        g = self.m.gnss
        if not self.rx.differential:
            return noise.gnss_noise(self.s, self.rx, r_ant[None], g.rover.sv_position_e_m[k][None])
        return noise.gnss_noise(self.s, self.rx, r_ant[None], g.rover.sv_position_e_m[k][None],
                                g.base_position_e_m, g.base.sv_position_e_m[k][None])

    def arc_key(self, a):
        """The variable of ambiguity arc ``a`` at the latest epoch built (``K.N(a, copy)``)."""
        return K.N(a, self.arc_copy[a][0])

    def _ambiguity_span(self, k):
        """The span of epoch k for the arcs' ambiguity variables (``ambiguity_span_s``; 0 when off)."""
        span_s = self.opt.ambiguity_span_s
        if not span_s or span_s <= 0.0:
            return 0
        return int(np.floor((self.t[k] - self.t[0]) / span_s + 1e-9))

    def _range_error_link(self, k, j, key, sig2, graph, at, step_var=0.0):
        """The factor of channel j's range-error variable at epoch k: a prior at the satellite's
        budget when it is new, else the scaled Gauss-Markov step from its last variable, with
        ``step_var`` added (a range-error jump found at k, ``_range_jumps``)."""
        sat = int(self.m.gnss.sv_id[k, j])
        last = self.sat_last.get(sat)
        sigma = float(np.sqrt(sig2))
        if last is None or self.t[k] - self.t[last[0]] > self.link_horizon_s:
            graph.add(linear.prior(key(k, j), [0.0], [sigma], at))
        else:
            kl, _jl, sig2_last, key_last = last
            graph.add(linear.gauss_markov(key_last, key(k, j), self.t[k] - self.t[kl],
                                          self.s.pseudorange_correlation_time_s, sigma, at=at,
                                          scale=float(np.sqrt(sig2 / sig2_last)), step_var=step_var))
        self.sat_last[sat] = (k, j, float(sig2), key(k, j))

    def held_range_errors(self, k):
        """Keys of the satellites' last range-error variables a chain may still link to after
        epoch k (a satellite out of view for less than ``link_horizon_s``)."""
        return [key for kl, _j, _s2, key in self.sat_last.values() if self.t[k] - self.t[kl] <= self.link_horizon_s]

    def _screen(self, k, used, resid_m, sigma_m, pred_sigma_m):
        """The channels of ``used`` that pass the gross-error screen (``noise.gross_channels``
        with the prediction's sigma counted twice: a residual less the median holds the
        position error's projection on two lines of sight); the others are recorded. A screen
        that would leave out half the channels or more rejects none: the prediction is what is
        off (an IMU fault, a pulled trajectory), and leaving out the channels that would correct
        it makes every following epoch worse (a cascade; ``noise.minority``)."""
        if pred_sigma_m is None or used.size < 3:
            return used
        sig = np.sqrt(np.asarray(sigma_m) ** 2 + (2.0 * pred_sigma_m) ** 2)
        bad = noise.minority(noise.gross_channels(resid_m, sig, self.opt.gate_sigma))
        self.rejected.extend((k, "gnss", int(j)) for j in used[bad])
        return used[~bad]

    def _code_residuals(self, k, used, r_ant):
        """Epoch k's pseudoranges of channels ``used`` (station-corrected for dgps) less their
        geometric ranges from the antenna at ``r_ant``: the clock and the errors (m, (u,))."""
        g = self.m.gnss
        pr = g.rover.pseudorange_m[k, used]
        if self.rx.station_corrected:
            pr = noise.dgps_corrected(pr, g.base.pseudorange_m[k, used], g.base.sv_position_e_m[k, used],
                                      g.base_position_e_m)
        return pr - np.linalg.norm(g.rover.sv_position_e_m[k, used] - r_ant, axis=-1)

    def _clock_jump_m(self, k, nav_k, pred_sigma_m):
        """A receiver clock jump at epoch k (m; 0.0 for none; receivers step their clock by whole
        milliseconds, 300 km): the median over the channels (three or more) of the code residuals
        against the guess ``nav_k`` without the clock follows the clock; its second difference
        over epochs k-2, k-1, k (a clock's drift changes by millimetres a second) beyond
        ``gate_sigma`` times sqrt(6) times a median's sigma (the code noise, the station's too
        for dgps, and the guess's ``pred_sigma_m`` twice, as ``_screen``) is a jump of that size,
        removed from this and every later median (so k+1 does not see it again). Without it the clock factor held the
        clock and the least squares moved the trajectory instead (a 1 ms jump, sgps, 700 s: batch
        775 m RMS, iSAM2 659 m)."""
        g = self.m.gnss
        used = np.flatnonzero(g.sv_id[k] > 0)
        if used.size < 3 or self.opt.gate_sigma is None:
            return 0.0
        r_ant = nav_k.r_e + nav_k.C_eb @ self.s.gps_lever_arm_b_m
        med = float(np.median(self._code_residuals(k, used, r_ant)))
        med -= sum(j for _, j in self.clock_jumps)  # the jumps found before, removed
        hist, jump = self.clock_meds, 0.0
        if len(hist) >= 2 and hist[-1][0] == k - 1 and hist[-2][0] == k - 2 and pred_sigma_m is not None:
            second = med - 2.0 * hist[-1][1] + hist[-2][1]
            code = self.s.pseudorange_sigma_m * (np.sqrt(2.0) if self.rx.station_corrected else 1.0)
            sig = np.sqrt(6.0) * np.sqrt(code**2 + (2.0 * pred_sigma_m) ** 2)
            if abs(second) > self.opt.gate_sigma * sig:
                jump = second
                self.clock_jumps.append((k, jump))
        hist.append((k, med - jump))
        del hist[:-2]
        return jump

    def _range_jumps(self, k, used, resid, r_ant_prev, sig_pr):
        """Range-error jumps at epoch k among the channels ``used`` (those the code screen passed,
        ``resid`` their code residuals): returns ({channel: jump m} confirmed at k, channels held
        out at k).

        A satellite's code residual less the epoch's median changes from one epoch to the next by
        the code noise and the guess's error change over the interval (both small: a range error
        drifts over minutes); a step (a satellite clock jump, a multipath or tracking fault) under
        the gross-error screen's reach stays in every later epoch and, held by the range error's
        Gauss-Markov chain (a 0.1 m step sigma a second), pulls the trajectory (+30 m on one
        satellite, sgps, 600 s: batch 17 m RMS, iSAM2 19 m, neither rejecting anything). Test: each
        satellite's residual at k less its reference (its last measurement taken, at most two epochs
        back, against the best estimate of that epoch: ``r_ant_prev`` for k-1), less the median of
        that over the satellites (three or more; the clock's change), beyond ``gate_sigma`` times
        sqrt(2) times the white code sigma (``RANGE_JUMP_MARGIN`` more, a CHOICE), for a minority of
        them. A first failure holds the measurement out (an outlier or a step's first epoch:
        rejected); a second failure at the next epoch, against the same reference, confirms a step:
        ``_pseudoranges`` lets it through that channel's Gauss-Markov step (from the variable before
        the held-out epoch) with ``noise.JUMP_STEP_SIGMAS`` times its size as sigma. An outlier
        that does not persist costs its own measurement, not the chain (a jump let through at once
        cut the chain on every outlier: dgps with 5 % N(0, 30 m) outliers, batch 2.6 m RMS against
        0.9 m)."""
        g = self.m.gnss
        if self.opt.gate_sigma is None:
            return {}, []
        ref, pend = self.code_ref, self.range_pending
        last = self.code_taken
        if r_ant_prev is not None and last is not None and last[0] == k - 1 and last[1].size:
            if last[3] is not None and np.array_equal(r_ant_prev, last[2]):  # the batch: k-1's own guess
                res_prev = last[3]
            else:
                res_prev = self._code_residuals(k - 1, last[1], r_ant_prev)
            for j, rr in zip(last[1], res_prev):
                ref[int(g.sv_id[k - 1, j])] = (k - 1, float(rr))
        sats = [int(g.sv_id[k, j]) for j in used]
        cand = [n for n, sat in enumerate(sats) if sat in ref and ref[sat][0] >= k - 2]
        for sat in [sat for sat, kp in pend.items() if kp < k - 1]:
            del pend[sat]
        if len(cand) < 3:
            return {}, []
        d = np.array([resid[n] - ref[sats[n]][1] for n in cand])
        srt = np.sort(d)  # its median (np.median costs ten times more on a few values)
        d -= 0.5 * (srt[(d.size - 1) // 2] + srt[d.size // 2])
        stat = np.abs(d) / (np.sqrt(2.0) * sig_pr)
        self.range_jump_stat = max(self.range_jump_stat, float(stat.max()))
        bad = noise.minority(stat > self.opt.gate_sigma * RANGE_JUMP_MARGIN)
        jumps, held = {}, []
        for n, b, dn in zip(cand, bad, d):
            sat, j = sats[n], int(used[n])
            if b and sat in pend:
                jumps[j] = float(dn)
                del pend[sat]
            elif b:
                pend[sat] = k
                held.append(j)
            else:
                pend.pop(sat, None)
        self.rejected.extend((k, "gnss", j) for j in held)
        if self.range_level:
            self._range_levels(k, used, resid, sig_pr, jumps, held)
        return jumps, held

    def _range_levels(self, k, used, resid, sig_pr, jumps, held):
        """A step of one satellite's code under the jump test's reach: each satellite's residual
        less the median of the others' at the epoch (the clock taken out), its mean over the last
        ``RANGE_LEVEL_WINDOW`` epochs against the mean over as many before; beyond ``gate_sigma``
        times that difference's sigma (white code noise, the median's share counted), for the
        largest of them, a jump of that size at k (added to ``jumps``)."""
        g = self.m.gnss
        hist = self.code_level
        sats = [int(g.sv_id[k, j]) for j in used]
        if len(sats) < 4:
            hist.clear()
            return
        W = RANGE_LEVEL_WINDOW
        var_x = sig_pr**2 * (1.0 + np.pi / (2.0 * (len(sats) - 1)))
        sig_d = np.sqrt(2.0 * var_x / W)
        best = (0.0, None, 0.0)
        for n, sat in enumerate(sats):
            others = np.delete(resid, n)
            x = float(resid[n] - np.median(others))
            h = hist.get(sat)
            if h is None or h[-1][0] != k - 1 or int(used[n]) in held:
                h = hist[sat] = []
            h.append((k, x))
            del h[:-2 * W]
            if len(h) == 2 * W and int(used[n]) not in jumps:
                diff = np.mean([v for _, v in h[W:]]) - np.mean([v for _, v in h[:W]])
                stat = abs(diff) / sig_d
                self.range_level_stat = max(self.range_level_stat, stat)
                if stat > self.opt.gate_sigma and stat > best[0]:
                    best = (stat, n, diff)
        if best[1] is not None:
            n = best[1]
            jumps[int(used[n])] = float(best[2])
            self.range_level_jumps.append((k, int(used[n]), float(best[2])))
            self.range_pending.pop(sats[n], None)
            for sat in sats:  # every level moved with the median: start afresh
                hist.pop(sat, None)

    def _given_code_steps(self, k, used, jumps):
        """The code steps given to the build (``code_steps``; the batch's code level screen,
        ``code_levels``): a satellite's range-error link at the first epoch from the step's onset
        it is taken in is freed as a jump's is (added to ``jumps``)."""
        g = self.m.gnss
        for j in used:
            sat = int(g.sv_id[k, j])
            due = self.code_steps_due.get(sat)
            if due is not None and due[0] <= k:
                jumps.setdefault(int(j), due[1])
                self.code_steps_given.append((k, int(j), due[1]))
                del self.code_steps_due[sat]

    def _pseudoranges(self, k, r_ant, graph, extra, pred_sigma_m=None, r_ant_prev=None):
        s, g, opt = self.s, self.m.gnss, self.opt
        rx = self.rx
        nz = self.gnss_noise(k, r_ant)
        sig_pr = nz.code_sigma_m  # white equivalent of the correlated code noise
        ids = g.sv_id[k]
        used = np.flatnonzero(ids > 0)
        sig2 = nz.range_error_var_m2[0]
        jumps = {}
        if pred_sigma_m is not None and used.size >= 3:
            resid = self._code_residuals(k, used, r_ant)
            kept = self._screen(k, used, resid, np.sqrt(sig_pr**2 + sig2[used]), pred_sigma_m)
            if kept.size < used.size:  # (np.isin costs ten times more on a few channels)
                ks = set(kept.tolist())
                resid = resid[[j in ks for j in used.tolist()]]
            jumps, held = self._range_jumps(k, kept, resid, r_ant_prev, sig_pr)
            taken = [n for n, j in enumerate(kept.tolist()) if j not in held]
            used, resid = (kept, resid) if not held else (kept[taken], resid[taken])
            self.range_jumps.extend((k, j, v) for j, v in jumps.items())
            # the measurements taken, with the antenna and residuals they were tested at: the next
            # epoch's jump references
            self.code_taken = (k, used, r_ant, resid)
        else:
            self.code_taken = (k, used, r_ant, None) if used.size else None
        if self.code_steps_due:
            self._given_code_steps(k, used, jumps)
        # An unused slot (troposphere for sgps, range error when off) takes a variable held at
        # zero; one per epoch, so no variable links all epochs (which would make every iSAM2
        # update touch the whole tree).
        need_zero = not rx.differential or not opt.range_bias_states
        if need_zero and used.size:
            self._new(extra, K.Z(k), 0.0)
        if opt.range_bias_states:
            for j in used:
                self._new(extra, K.R(k, j), 0.0)
        if extra.size():
            self.values.insert(extra)
        at = self.values
        if need_zero and used.size:
            graph.add(linear.prior(K.Z(k), [0.0], [ZERO_SIGMA], at))
        for j in used:
            pr = g.rover.pseudorange_m[k, j]
            sv = g.rover.sv_position_e_m[k, j]
            mapping = 0.0
            if rx.station_corrected:
                pr = noise.dgps_corrected(pr, g.base.pseudorange_m[k, j], g.base.sv_position_e_m[k, j], g.base_position_e_m)
                mapping = float(nz.station_tropo_partial[0, j])
            rb_key = K.Z(k)
            if opt.range_bias_states:
                rb_key = K.R(k, j)
                self._range_error_link(k, j, K.R, sig2[j], graph, at,
                                       step_var=(noise.JUMP_STEP_SIGMAS * jumps[j]) ** 2 if j in jumps else 0.0)
            trop_key = K.W(k) if rx.station_corrected else K.Z(k)
            graph.add(fgnss.pseudorange(K.X(k), K.C(k), rb_key, trop_key, pr, sv, s.gps_lever_arm_b_m, mapping, sig_pr, r_ant,
                                        opt.huber_k))
        self.prev_ids = ids.copy()

    def _double_differences(self, k, r_ant, graph, extra, slip_geometry, pred_sigma_m=None):
        """cpgps: double differences with the EKF's atmosphere model.

        Per channel, the single-difference ionosphere ``I(k, j)`` (m; Gauss-Markov with
        the channel budget and the pseudorange correlation time, restarted with the
        satellite) and, for all channels, the station troposphere ``W(k)`` (m, zenith;
        mapping ``m_j`` at the station) enter the code as ``I + m_j W`` and the carrier
        as ``-I + m_j W``, as in the EKF. The built-in double-difference factors have no
        slot for them, so each channel has a carrier bias ``M(k, j) = N_a + (-I + m_j W) /
        lambda`` (cycles) and a code bias ``G(k, j) = I + m_j W`` (m), each tied to its
        parts by a linear factor of sigma 0.1 mm (a CHOICE: 40 times below the carrier
        noise, loose enough for the QR solvers), and the factors read ``M`` and ``G``.
        ``N_a`` stays one constant float ambiguity per tracking arc, held in one variable per
        ``ambiguity_span_s`` of the arc, each equated with the next (``AMBIGUITY_LINK_SIGMA_CYCLES``).

        The double differences of an epoch share the reference channel's single-difference
        noise (covariance ``sigma^2 (I + 1 1^T)``), while GTSAM's double-difference factors are
        one row each. The reference channel's carrier and code biases therefore carry that
        noise: their ties (or, without atmosphere variables, a per-epoch reference bias tied
        to the arc ambiguity) have the single-difference sigma, which, marginalized, gives
        each factor's row exactly the shared-reference covariance (the EKF's ``D D^T``).
        """
        s, g, opt = self.s, self.m.gnss, self.opt
        lam = s.wavelength_m
        base = g.base_position_e_m
        nz = self.gnss_noise(k, r_ant)
        sig_phase = nz.phase_sd_sigma_m  # single difference: rover and station phases
        sig_code = nz.code_sigma_m  # single difference, white equivalent of the correlated code noise
        tie_m = 1e-4
        ids = g.sv_id[k]
        used = np.flatnonzero(ids > 0)
        if pred_sigma_m is not None and used.size >= 3:  # the single-difference code residuals
            sd_pr = g.rover.pseudorange_m[k, used] - g.base.pseudorange_m[k, used]
            sd_rng = (np.linalg.norm(g.rover.sv_position_e_m[k, used] - r_ant, axis=-1)
                      - np.linalg.norm(g.base.sv_position_e_m[k, used] - base, axis=-1))
            keep = self._screen(k, used, sd_pr - sd_rng, np.sqrt(sig_code**2 + nz.range_error_var_m2[0, used]),
                                pred_sigma_m)
            if keep.size < used.size:  # a screened channel is untracked this epoch (its arc restarts)
                ids = ids.copy()
                ids[np.setdiff1d(used, keep)] = 0
                used = keep
        atm = opt.range_bias_states
        # With the atmosphere variables and without the Huber option, the epoch's double
        # differences are one linear factor on them (``_dd_rows``); else GTSAM's factors on the
        # carrier and code biases M and G (below).
        rows = atm and opt.huber_k is None and opt.dd_rows
        new_arcs = []
        slipped = self._cycle_slips(k, r_ant, ids, slip_geometry)

        def arc_value(j):  # channel j's arc ambiguity (cycles): new this epoch, or from before
            key = self.arc_key(int(self.arc[j]))
            return float((extra if extra.exists(key) else self.values).atDouble(key))

        span = self._ambiguity_span(k)
        links = []  # (previous span's variable, this span's) of the continuing arcs

        ref = -1
        if used.size >= 2:  # the highest satellite is the double differences' reference
            el = elevation(r_ant[None], g.rover.sv_position_e_m[k, used][None])[0]
            ref = int(used[int(np.argmax(el))])
        for j in used:
            if k == 0 or ids[j] != self.prev_ids[j] or j in slipped:
                self.arc[j] = self.next_arc
                self.arc_start[self.next_arc] = (k, int(j))
                self.next_arc += 1
                sd_cmc = (g.rover.carrier_phase_m[k, j] - g.base.carrier_phase_m[k, j]) - (
                    g.rover.pseudorange_m[k, j] - g.base.pseudorange_m[k, j]
                )
                self._new(extra, K.N(int(self.arc[j])), sd_cmc / lam)
                self.arc_copy[int(self.arc[j])] = (0, span)
                new_arcs.append((int(self.arc[j]), sd_cmc / lam))
            elif self.arc_copy[int(self.arc[j])][1] != span:  # a new span of a continuing arc
                a = int(self.arc[j])
                old = self.arc_key(a)
                copy = self.arc_copy[a][0] + 1
                self._new(extra, K.N(a, copy), self.values.atDouble(old))
                self.arc_copy[a] = (copy, span)
                links.append((old, K.N(a, copy)))
            if atm:
                self._new(extra, K.I(k, j), 0.0)
                if not rows:
                    self._new(extra, K.M(k, j), arc_value(j))
                    self._new(extra, K.G(k, j), 0.0)
        if atm:
            self._new(extra, K.W(k), 0.0)
        elif ref >= 0:  # the reference's noise: a carrier bias on its arc, a code bias, a zero slot
            self._new(extra, K.M(k, ref), arc_value(ref))
            if opt.dd_code:
                self._new(extra, K.G(k, ref), 0.0)
                self._new(extra, K.Z(k), 0.0)
        if extra.size():
            self.values.insert(extra)
        at = self.values
        # With double-difference code factors, the arc's prior only fixes the common part of the
        # single differences that no double difference sees (a gauge, AMBIGUITY_GAUGE_SIGMA_M);
        # the code information comes from the code factors. A prior at one epoch's code sigma
        # counted that epoch's code twice and took the arc start's ionosphere (code minus carrier
        # is 2 I off) as independent of the ionosphere variables: measured 2026-12-16, cpgps
        # batch position NEES over 30 runs of 650 s (seeds 1-30) 3.57 -> 3.24. Carrier only
        # (dd_code off, the paper's): the code-minus-carrier prior is the code information.
        sig_n = new_arc_ambiguity_sigma_m(s, opt.dd_code) / lam
        for a, n0 in new_arcs:
            graph.add(linear.prior(K.N(a), [n0], [sig_n], at))
        for old, new in links:
            graph.add(linear.scalar_factor([(new, 1.0), (old, -1.0)], 0.0, AMBIGUITY_LINK_SIGMA_CYCLES, at))
        if atm:
            m_trop = nz.station_tropo_partial[0]  # d(SD measurement)/d(station zenith), as the EKF
            sig2 = nz.range_error_var_m2[0]
            if k == 0:
                graph.add(linear.prior(K.W(0), [0.0], [nz.station_tropo_sigma_m], at))
            else:
                graph.add(linear.gauss_markov(K.W(k - 1), K.W(k), self.t[k] - self.t[k - 1], s.tropo_tau_s,
                                              nz.station_tropo_sigma_m, at=at))
            for j in used:
                self._range_error_link(k, j, K.I, sig2[j], graph, at)
                if rows:
                    continue
                mj = float(m_trop[j])
                tie_phase, tie_code = (sig_phase, sig_code) if j == ref else (tie_m, tie_m)
                graph.add(linear.four_key_factor([(K.M(k, j), lam), (self.arc_key(int(self.arc[j])), -lam), (K.I(k, j), 1.0),
                                                  (K.W(k), -mj)], 0.0, tie_phase, at))
                graph.add(linear.linear_factor([(K.G(k, j), [[1.0]], 1), (K.I(k, j), [[-1.0]], 1), (K.W(k), [[-mj]], 1)],
                                               [0.0], [tie_code], at))
        elif ref >= 0:
            graph.add(linear.linear_factor([(K.M(k, ref), [[lam]], 1), (self.arc_key(int(self.arc[ref])), [[-lam]], 1)],
                                           [0.0], [sig_phase], at))
            if opt.dd_code:
                graph.add(linear.prior(K.G(k, ref), [0.0], [sig_code], at))
                graph.add(linear.prior(K.Z(k), [0.0], [ZERO_SIGMA], at))
        if used.size >= 2:
            self.arcs_at[k] = tuple(int(self.arc[j]) for j in used)
            self.arc_keys_at[k] = tuple(self.arc_key(a) for a in self.arcs_at[k])
            self.channels_at[k] = tuple(int(j) for j in used)
            if rows:
                chans = np.concatenate([[ref], used[used != ref]])
                self.dd_made[k] = (chans, [self.arc_key(int(self.arc[j])) for j in chans], nz, None)
                self.dd_local = graph.size()
                graph.add(self._dd_rows(k, at))
                used = used[:0]  # the rows hold every double difference
            for j in used:
                if j == ref:
                    continue
                args = (
                    g.rover.sv_position_e_m[k, ref], g.rover.sv_position_e_m[k, j],
                    g.base.sv_position_e_m[k, ref], g.base.sv_position_e_m[k, j], base,
                )
                amb = (K.M(k, ref), K.M(k, j)) if atm else (K.M(k, ref), self.arc_key(int(self.arc[j])))
                graph.add(fgnss.dd_carrier_phase(
                    K.X(k), *amb, g.rover.carrier_phase_m[k, ref],
                    g.base.carrier_phase_m[k, ref], g.rover.carrier_phase_m[k, j], g.base.carrier_phase_m[k, j], *args,
                    lam, s.gps_lever_arm_b_m, sig_phase, r_ant))
                if opt.dd_code:
                    code = (g.rover.pseudorange_m[k, ref], g.base.pseudorange_m[k, ref], g.rover.pseudorange_m[k, j],
                            g.base.pseudorange_m[k, j])
                    bias_j = K.G(k, j) if atm else K.Z(k)
                    graph.add(fgnss.dd_pseudorange_biased(K.X(k), K.G(k, ref), bias_j, *code, *args,
                                                          s.gps_lever_arm_b_m, sig_code, r_ant,
                                                          opt.huber_k))
        self.prev_ids = ids.copy()

    def dd_factors_at(self, values):
        """Every epoch's double-difference rows linearized again at ``values``: yields (epoch, factor)."""
        for k in sorted(self.dd_made):
            yield k, self._dd_rows(k, values)

    def dd_offset(self, values):
        """Largest distance (m) of an antenna in ``values`` from where its double-difference rows
        were linearized."""
        lever = np.asarray(self.s.gps_lever_arm_b_m, dtype=float)
        out = 0.0
        for k, made in self.dd_made.items():
            p = values.atPose3(K.X(k))
            out = max(out, float(np.linalg.norm(np.asarray(p.translation()) + p.rotation().matrix() @ lever - made[3])))
        return out

    def _dd_rows(self, k, at):
        """Epoch k's double differences (carrier and, with ``dd_code``, code; the channels of
        ``dd_made[k]``, its reference first) as one linear factor on the pose, the arcs'
        ambiguities, the channels' ionosphere ``I(k, j)`` and the station troposphere ``W(k)``,
        linearized at ``at``.

        The model of the built-in path, without its bias variables: carrier ``DD(range) + lambda
        (N_j - N_ref) - (I_j - I_ref) + (m_j - m_ref) W``, code ``DD(range) + (I_j - I_ref) +
        (m_j - m_ref) W`` (m), the range from the antenna (the pose and the lever arm) to the
        Mission's satellite positions (receive-time ECEF: no Sagnac term). A kind's rows share
        the reference channel's single-difference noise (covariance ``sigma^2 (I + 1 1^T)``, the
        EKF's ``D D^T``) and are whitened together. The range is linear to 3e-8 m over a 1 m
        move of the antenna, but the rows are linear in ``Pose3``'s tangent, whose translation
        turns with the rotation (half the rotation offset times the translation offset: 1e-4 m
        of double difference at 1.3 m and 0.3 mrad from the guess, measured): the batch smoother
        builds them again at its solution (``dd_factors_at``, ``relin_dd_position_m``).
        """
        s, g = self.s, self.m.gnss
        chans, akeys, nz, _ = self.dd_made[k]
        lam = s.wavelength_m
        pose = at.atPose3(K.X(k))
        C = pose.rotation().matrix()
        lever = np.asarray(s.gps_lever_arm_b_m, dtype=float)
        r_ant = np.asarray(pose.translation()) + C @ lever
        self.dd_made[k] = (chans, akeys, nz, r_ant)
        sv_r, sv_b = g.rover.sv_position_e_m[k, chans], g.base.sv_position_e_m[k, chans]
        rho_r, e = pseudorange(r_ant, sv_r, 0.0)  # e: d range / d r_ant (m)
        rho_b = np.linalg.norm(sv_b - g.base_position_e_m, axis=-1)
        sd_range = rho_r - rho_b
        dd_range = sd_range[1:] - sd_range[0]
        dr_pose = np.hstack([-C @ skew(lever), C])  # d r_ant / d [omega_b, t_b]
        A_pose = (e[1:] - e[0]) @ dr_pose  # (n - 1, 6)
        m_trop = nz.station_tropo_partial[0, chans]
        dm = m_trop[1:] - m_trop[0]
        n = chans.size - 1
        ikeys = [K.I(k, int(j)) for j in chans]
        amb = np.array([at.atDouble(key) for key in akeys])
        iono = np.array([at.atDouble(key) for key in ikeys])
        w0 = at.atDouble(K.W(k))
        d_amb = amb[1:] - amb[0]
        d_iono = iono[1:] - iono[0]
        sel = np.hstack([-np.ones((n, 1)), np.eye(n)])  # (n, n + 1): channel minus reference
        L_inv = _shared_reference_whitening(n)
        sd_phase = g.rover.carrier_phase_m[k, chans] - g.base.carrier_phase_m[k, chans]
        kinds = [(sd_phase[1:] - sd_phase[0], dd_range + lam * d_amb - d_iono + dm * w0, lam, -1.0, nz.phase_sd_sigma_m,
                  A_pose, sel, dm, L_inv)]
        if self.opt.dd_code:
            sd_code = g.rover.pseudorange_m[k, chans] - g.base.pseudorange_m[k, chans]
            # the channels whose code is taken: a code step given to the build (the batch's
            # code level screen) leaves its satellite's code out from its onset on
            out = self.code_steps_out
            take = np.array([not (int(v) in out and out[int(v)] <= k) for v in g.sv_id[k, chans]]) if out else None
            if take is None or take.all():
                kinds.append((sd_code[1:] - sd_code[0], dd_range + d_iono + dm * w0, 0.0, 1.0, nz.code_sigma_m,
                              A_pose, sel, dm, L_inv))
            elif take.sum() >= 2:
                c = np.flatnonzero(take)  # positions in chans; the first taken is the code's reference
                sel_c = np.zeros((c.size - 1, n + 1))
                sel_c[:, c[0]] = -1.0
                sel_c[np.arange(c.size - 1), c[1:]] = 1.0
                dm_c = m_trop[c[1:]] - m_trop[c[0]]
                kinds.append((sd_code[c[1:]] - sd_code[c[0]],
                              sd_range[c[1:]] - sd_range[c[0]] + sel_c @ iono + dm_c * w0, 0.0, 1.0, nz.code_sigma_m,
                              (e[c[1:]] - e[c[0]]) @ dr_pose, sel_c, dm_c, _shared_reference_whitening(c.size - 1)))
        A_rows, b_rows = [], []
        for z, h, a_amb, a_iono, sigma, A_p, sel_k, dm_k, L_k in kinds:
            A = np.hstack([A_p, a_amb * sel_k, a_iono * sel_k, dm_k[:, None]])
            W_ = L_k / float(sigma)
            A_rows.append(W_ @ A)
            b_rows.append(W_ @ (z - h))
        A = np.vstack(A_rows)
        terms = ([(K.X(k), A[:, :6])] + [(key, A[:, 6 + i : 7 + i]) for i, key in enumerate(akeys)]
                 + [(key, A[:, 7 + n + i : 8 + n + i]) for i, key in enumerate(ikeys)] + [(K.W(k), A[:, -1:])])
        return fsar.collection_factor(terms, np.concatenate(b_rows), np.ones(A.shape[0]), at)

    def _cycle_slips(self, k, r_ant, ids, slip_geometry):
        """Channels whose carrier phase jumped since the previous epoch (cpgps).

        The test statistic of channel j is the epoch-to-epoch change of its
        single-difference carrier phase minus the change of its single-difference range
        over the antenna motion the INS predicts from the previous keyframe's guess (the
        previous estimate online, the initial trajectory in batch), less the median over
        the continuing channels (which removes the receivers' clock drift difference). A
        slip of one cycle moves it by a wavelength; carrier noise and the prediction error
        over one epoch by a few centimetres at most.
        Channels beyond ``options.slip_threshold_m`` restart their ambiguity arc
        (``noise.slipped_channels``). ``slip_geometry``: the antenna at the previous keyframe and
        as the INS predicts it at this one.
        """
        g = self.m.gnss
        prev = self._prev_phase
        lam = self.s.wavelength_m
        sd_phase = g.rover.carrier_phase_m[k] - g.base.carrier_phase_m[k]
        self._prev_phase = (k, ids.copy(), sd_phase)
        if prev is None or prev[0] != k - 1 or self.opt.slip_threshold_m is None:
            return set()
        _, ids0, phase0 = prev
        cont = np.flatnonzero((ids > 0) & (ids == ids0))
        if cont.size < 2:
            return set()
        r0, r1 = slip_geometry
        rb = g.base_position_e_m
        sd_range = lambda i, r: (np.linalg.norm(g.rover.sv_position_e_m[i, cont] - r, axis=1)  # noqa: E731
                                 - np.linalg.norm(g.base.sv_position_e_m[i, cont] - rb, axis=1))
        d = (sd_phase[cont] - phase0[cont]) - (sd_range(k, r1) - sd_range(k - 1, r0))
        hit, d = noise.slipped_channels(d, self.opt.slip_threshold_m)
        hit = cont[hit]
        for j in hit:
            self.slips.append((k, int(j), float(d[list(cont).index(j)] / lam)))
        return set(int(j) for j in hit)

    def _station_trop_sigma(self):
        return noise.station_tropo_sigma_m(self.s, self.m.gnss.base_position_e_m)


@functools.lru_cache(maxsize=16)
def _shared_reference_whitening(n):
    """``L^-1`` with ``L L^T = I + 1 1^T`` (n double differences sharing their reference), read-only."""
    out = np.linalg.inv(np.linalg.cholesky(np.eye(n) + np.ones((n, n))))
    out.flags.writeable = False
    return out

