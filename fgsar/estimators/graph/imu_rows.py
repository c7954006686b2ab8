"""The IMU factors: the Mission's increments compensated and preintegrated between keyframes."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from factors import imu as fimu
from factors import keys as K
from fgsar.estimators.graph.nav import Nav
from fgsar.models import earth
from fgsar.models.attitude import cross
from fgsar.models.noise import maneuver_imu_psd

#: An IMU interval a screen leaves out (the batch's, ``batch._imu_fault``; the online estimators',
#: ``imu_watch``) keeps its factor with the faulty sensor's noise scaled by this (a CHOICE: sigmas
#: 1e5 times the model's; the U-2's 1 s interval's velocity sigma, 3e-3 m/s, becomes 300 m/s, so a
#: 5 m/s fault weighs as 0.02 sigma; at 1e6, 3 m/s, it still pulled).
IMU_FAULT_SCALE = 1e10

# Intervals compensated in one vectorized pass (a CHOICE: 256 one-second intervals are about
# 26,000 samples, a few MB a pass; the whole mission in one pass held its transient arrays at
# once, 180 MiB at 3,700 s, measured).
PREPARE_INTERVALS = 256
#: An IMU factor is moved to a new trajectory by its gravity and Earth rate (``ImuRows._fold``)
#: while the new attitude at the interval's start is within this of the one its samples were
#: compensated with; farther, its samples are compensated and preintegrated again (a CHOICE: the
#: fold is first order in that rotation; what it leaves out, the rotation times the change of
#: the Coriolis acceleration within the interval and the manoeuvre noise's down direction, is
#: of order 1e-2 of the terms it moves at this bound. The smoother's trajectory differs from the
#: EKF's by 1e-4 to 1e-3 rad, where the fold and the full rebuild agreed to 0.06 mm, measured).
FOLD_MAX_ROTATION_RAD = 1e-2


class ImuRows:
    """The builder's IMU part (a mixin of :class:`GraphBuilder`).

    By default (``imu_block_samples`` 1) every IMU sample is compensated at the guess and
    preintegrated (:meth:`_compensate`). With blocks, the IMU factors are preintegrated from
    :func:`factors.imu.raw_blocks` of each interval's increments, computed once for a complete
    Mission (they do not depend on the guess), and compensated at each guess by :meth:`_coarse`
    (the Earth rate, the Coriolis acceleration and gravity, the part that does). The SAR rows
    place their samples with the per-sample compensation either way.
    """

    _raw_all = None  # RawBlocks of every interval of a complete Mission (``_raw``)

    def _raw(self, ks):
        """``(raw, first, count)``: RawBlocks holding intervals ``ks`` and each one's first block
        and block count in it."""
        ks = np.asarray(ks)
        if self.n_final > 0:
            if self._raw_all is None:
                self._raw_all = self._raw_blocks(np.arange(1, self.n))
            return self._raw_all, self._raw_all.first[ks - 1], self._raw_all.per_interval[ks - 1]
        raw = self._raw_blocks(ks)
        return raw, raw.first, raw.per_interval

    def _raw_blocks(self, ks):
        sidx, counts, dt = self._samples(ks)
        imu = self.m.imu
        dth, dv = imu.dtheta_b_rad[sidx], imu.dv_b_mps[sidx]
        return fimu.raw_blocks(dth, dv + 0.5 * cross(dth, dv), dt, counts, self.opt.imu_block_samples)

    def _samples(self, ks):
        """IMU sample indices of the intervals ending at keyframes ``ks``, their counts and steps."""
        starts, ends = self.idx[ks - 1], self.idx[ks]
        counts = ends - starts
        owner = np.repeat(np.arange(ks.size), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        sidx = np.arange(counts.sum()) - first + starts[owner]
        return sidx, counts, self.t_imu[sidx + 1] - self.t_imu[sidx]

    def _coarse(self, ks, C_prev, r_prev, v_prev):
        """The samples GTSAM preintegrates for the intervals ending at keyframes ``ks``, compensated
        at the guesses ``C_prev, r_prev, v_prev`` (len(ks), ...) at their starts (vectorized).

        Returns, per interval, (gravity_e, accel and gyro manoeuvre PSDs, (acc, gyro, dt)).
        """
        ks = np.asarray(ks)
        raw, first, count = self._raw(ks)
        sel = (slice(int(first[0]), int(first[0] + count[0])) if ks.size == 1
               else np.concatenate([np.arange(f, f + c) for f, c in zip(first, count)]))
        owner = np.repeat(np.arange(ks.size), count)
        C0 = np.asarray(C_prev)[owner]
        span = self.t[ks] - self.t[ks - 1]
        g_e = earth.gravity_ecef(np.asarray(r_prev) + 0.5 * span[:, None] * np.asarray(v_prev))
        C_st = C0 @ raw.rot_start[sel]
        w_s = np.einsum("nji,j->ni", C_st, earth.OMEGA_IE_E)
        v_mid = (np.asarray(v_prev)[owner] + np.einsum("nij,nj->ni", C0, raw.s_mid[sel])
                 + g_e[owner] * raw.t_mid[sel][:, None])
        c_b = np.einsum("nji,nj->ni", C_st, 2.0 * cross(earth.OMEGA_IE_E, v_mid))
        acc, gyro, dt, U = fimu.block_samples(raw, sel, w_s, c_b)
        # The manoeuvre noise of each interval, from its mean specific force and rate and the
        # local down direction in body axes at its start.
        n_out = np.add.reduceat(np.where(raw.two[sel], 2, 1), np.cumsum(count) - count)
        heads = np.cumsum(n_out) - n_out
        lla = earth.ecef_to_geodetic(np.asarray(r_prev))
        down_b = np.einsum("nji,nj->ni", np.asarray(C_prev), earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])[:, :, 2])
        acc_psd, gyr_psd = maneuver_imu_psd(self.s, np.add.reduceat(U, np.cumsum(count) - count) / span[:, None],
                                            np.add.reduceat(gyro * dt[:, None], heads) / span[:, None], down_b,
                                            self.opt.maneuver_noise_time_s)
        cuts = np.cumsum(n_out)[:-1]
        return list(zip(g_e, acc_psd, gyr_psd, zip(np.split(acc, cuts), np.split(gyro, cuts), np.split(dt, cuts))))

    def _compensate(self, ks, C_prev, r_prev, v_prev):
        """Earth-frame increments of the intervals ending at keyframes ``ks``, sample by sample
        (vectorized): the IMU factors' with ``imu_block_samples`` 1, and the SAR rows' placement
        of their samples.

        ``C_prev, r_prev, v_prev`` (len(ks), ...) are the guesses at the intervals' starts.
        Returns, per interval, (dtheta_e, dv_e, dt, gravity_e, accel and gyro manoeuvre PSDs,
        (the mean specific-force velocity since its start in start body axes, the mean time), the
        Coriolis term's parts for :meth:`_fold`, or None without ``keep_fold_parts``).
        """
        ks = np.asarray(ks)
        sidx, counts, dt = self._samples(ks)
        owner = np.repeat(np.arange(ks.size), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        imu = self.m.imu
        dth = imu.dtheta_b_rad[sidx]
        dv = imu.dv_b_mps[sidx]

        def excl_cumsum(x):  # per-interval cumulative sum before each sample
            c = np.cumsum(x, axis=0)
            start = (c - x)[first]
            return c - x - start

        rel = Rotation.from_rotvec(excl_cumsum(dth)).as_matrix()
        c_eb = np.asarray(C_prev)[owner] @ rel
        span = self.t[ks] - self.t[ks - 1]
        g_e = earth.gravity_ecef(np.asarray(r_prev) + 0.5 * span[:, None] * np.asarray(v_prev))
        # Velocity along the interval from the increments themselves (causal), for the Coriolis term.
        tau = excl_cumsum(dt[:, None])[:, 0] + 0.5 * dt
        dv_e = np.einsum("nij,nj->ni", c_eb, dv)
        v_e = np.asarray(v_prev)[owner] + excl_cumsum(dv_e) + 0.5 * dv_e + g_e[owner] * tau[:, None]
        dth_e, dv_c = fimu.earth_frame_increments(dth, dv, dt, c_eb, v_e, earth.OMEGA_IE_E)
        # The manoeuvre noise of each interval, from its mean specific force and rate and the
        # local down direction in body axes at its start.
        heads = np.cumsum(counts) - counts
        span_s = np.add.reduceat(dt, heads)[:, None]
        # The velocity's parts the Coriolis term saw, as means over the interval (``_fold``): the
        # specific force's velocity since the start (start body axes) and the time (gravity's);
        # only for a builder that keeps them (the online estimators compensate every epoch).
        parts = [None] * ks.size
        if self.keep_fold_parts:
            sf_b = np.einsum("nij,nj->ni", rel, dv)
            sf_mean = np.add.reduceat((excl_cumsum(sf_b) + 0.5 * sf_b) * dt[:, None], heads) / span_s
            parts = list(zip(sf_mean, np.add.reduceat(tau * dt, heads) / span_s[:, 0]))
        lla = earth.ecef_to_geodetic(np.asarray(r_prev))
        down_b = np.einsum("nji,nj->ni", np.asarray(C_prev), earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])[:, :, 2])
        acc, gyr = maneuver_imu_psd(self.s, np.add.reduceat(dv_c, heads) / span_s, np.add.reduceat(dth_e, heads) / span_s,
                                    down_b, self.opt.maneuver_noise_time_s)
        cuts = np.cumsum(counts)[:-1]
        return list(zip(np.split(dth_e, cuts), np.split(dv_c, cuts), np.split(dt, cuts), g_e, acc, gyr, parts))

    def _intervals(self, ks, C_prev, r_prev, v_prev):
        """Per interval ending at keyframes ``ks``: (gravity_e, accel and gyro manoeuvre PSDs,
        the samples GTSAM preintegrates as (acc, gyro, dt), the compensated increments or None,
        the Coriolis term's parts for :meth:`_fold` or None), at the guesses at the intervals'
        starts: every sample, compensated one by one (``imu_block_samples`` 1), or two per block
        from :meth:`_coarse` (not folded: rebuilt in full)."""
        if self.opt.imu_block_samples > 1:
            return [out + (None, None) for out in self._coarse(ks, C_prev, r_prev, v_prev)]
        # Every sample: the increments themselves too (the interval's SAR rows place their
        # samples with them, :meth:`compensation`).
        return [(g_e, acc, gyr, (dv_c / dt[:, None], dth_e / dt[:, None], dt), (dth_e, dv_c, dt, g_e), parts)
                for dth_e, dv_c, dt, g_e, acc, gyr, parts in self._compensate(ks, C_prev, r_prev, v_prev)]

    def prepare(self, guesses, ks):
        """Compensate the intervals ending at keyframes ``ks`` in one vectorized pass from
        ``guesses(k) -> Nav`` (the batch path); :meth:`preintegrate` takes them from here."""
        ks = np.asarray(ks)
        if ks.size:
            navs = [guesses(k - 1) for k in ks]
            out = self._intervals(ks, np.stack([g.C_eb for g in navs]), np.stack([g.r_e for g in navs]),
                                  np.stack([g.v_e for g in navs]))
            self._prepared = {int(k): (navs[i], out[i]) for i, k in enumerate(ks)}

    def preintegrate(self, k, nav_prev: Nav):
        """Preintegrated IMU measurements from keyframe k-1 to k, compensated with ``nav_prev``."""
        s = self.s
        hit = self._prepared.pop(k, None)
        if hit is not None and hit[0] is nav_prev:
            g_e, acc, gyr, samples, increments, parts = hit[1]
        else:
            g_e, acc, gyr, samples, increments, parts = self._intervals([k], nav_prev.C_eb[None], nav_prev.r_e[None],
                                                                        nav_prev.v_e[None])[0]
        if increments is not None and k in self.sar_at:
            self._sar_compensation[k] = (nav_prev, increments)
        scale = self.imu_fault_scale.get(k)
        if scale is None:
            p = fimu.plain_params(g_e, s.gyro_arw_rad_per_rts, s.accel_vrw_mps_per_rts, gyro_extra_psd=gyr,
                                  accel_extra_psd=acc)
        else:  # an interval the screen left out: the faulty sensor's noise (gyro, accelerometer) scaled
            lg, la = scale
            p = fimu.plain_params(g_e, s.gyro_arw_rad_per_rts * np.sqrt(lg), s.accel_vrw_mps_per_rts * np.sqrt(la),
                                  1e-6 * np.sqrt(la), None if gyr is None else gyr * lg,
                                  None if acc is None else acc * la)
        if parts is None:
            self._fold_parts.pop(k, None)
        else:
            self._fold_parts[k] = (p, nav_prev, g_e) + tuple(parts)
        return fimu.preintegrate_samples(p, *samples)

    def compensation(self, k, nav_prev: Nav):
        """The compensated increments of interval k at the guess ``nav_prev``, sample by sample:
        those the IMU factor was made with when it used the same guess (every-sample
        preintegration), else computed and kept (its SAR rows ask more than once)."""
        hit = self._sar_compensation.get(k)
        if hit is not None and (hit[0] is nav_prev or (np.array_equal(hit[0].r_e, nav_prev.r_e)
                                                       and np.array_equal(hit[0].v_e, nav_prev.v_e)
                                                       and np.array_equal(hit[0].C_eb, nav_prev.C_eb))):
            return hit[1]
        out = self._compensate([k], nav_prev.C_eb[None], nav_prev.r_e[None], nav_prev.v_e[None])[0][:4]
        self._sar_compensation[k] = (nav_prev, out)
        return out

    def _imu(self, k, pim):
        return fimu.imu_factor_shared_bias(K.X(k - 1), K.V(k - 1), K.X(k), K.V(k), K.B(int(self.seg[k - 1])), pim)

    def imu_factor(self, k, nav_prev: Nav):
        """The IMU factor from keyframe k-1 to k, compensated with ``nav_prev`` (for relinearizing)."""
        self.guess[k - 1] = nav_prev
        return self._imu(k, self.preintegrate(k, nav_prev))

    def imu_factors_at(self, values):
        """Every interval's IMU factor moved to the trajectory in ``values`` (the outer
        relinearization): folded in place where it can be (:meth:`_fold`: every graph holding the
        factor sees the change), else compensated and preintegrated again (``PREPARE_INTERVALS``
        at a time, :meth:`prepare`); yields ``(k, factor)`` for the intervals built again, whose
        new factors replace the old."""
        navs = [Nav.from_values(values, k) for k in range(self.n - 1)]
        again = self._fold(navs)
        for start in range(0, again.size, PREPARE_INTERVALS):
            block = again[start:start + PREPARE_INTERVALS]
            self.prepare(navs.__getitem__, block)
            for k in block:
                yield int(k), self.imu_factor(int(k), navs[k - 1])

    def prepare_block(self, guesses, k):
        """At the first interval of each block of ``PREPARE_INTERVALS``, compensate the block
        (:meth:`prepare`): the whole mission a block at a time (``build_all``)."""
        if (k - 1) % PREPARE_INTERVALS == 0:
            self.prepare(guesses, np.arange(k, min(k + PREPARE_INTERVALS, self.n)))

    def _fold(self, navs):
        """Move the IMU factors of intervals k = 1..n-1 to the start states ``navs[k - 1]`` without
        their samples: returns the intervals it could not move (array of k).

        A factor's samples were compensated at a guess (:meth:`_compensate`): the Earth rate and
        the Coriolis acceleration resolved in body axes by the guess's attitude, the Coriolis
        acceleration at the guess's velocity, and gravity at its midpoint (the factor's
        parameters). At a new start state, what changes is, to first order in the rotation ``D``
        from the old attitude to the new, constant over the interval in Earth axes: gravity at
        the new midpoint; the Coriolis acceleration, ``D c_old - c_new`` (its old part turned by
        ``D``, as the new attitude resolves the samples, less the new), with ``c`` the interval's
        mean of ``2 w_ie x v`` along the velocity the compensation used; and the Earth rate,
        ``w_ie - D w_ie`` left in the samples. GTSAM applies gravity and a navigation-frame rate
        (``omegaCoriolis``) when it evaluates the factor, from its parameters, so both are set
        there; the rate's own Coriolis terms (GTSAM's ``-2 w x v`` at the factor's start velocity)
        are taken back out of gravity at the new velocity. Against the full rebuild (sgps
        1,200 s, tuning seed 1001): 0.06 mm, where gravity and the velocity's change alone left
        53 mm (the attitude's Earth-rate term is the largest); the pre-registered
        ``benchmarks/probe_imu_fold.py`` (seed 6400, every receiver): within 7e-5 m. Not folded:
        the factors without the parts (blocks of samples, ``imu_block_samples``, or a builder
        without ``keep_fold_parts``) and those whose attitude turned by more than
        ``FOLD_MAX_ROTATION_RAD``. The manoeuvre noise stays at the old guess's."""
        ks = np.arange(1, self.n)
        parts = [self._fold_parts.get(int(k)) for k in ks]
        have = np.array([q is not None for q in parts], dtype=bool)
        if not have.any():
            return ks
        fk = ks[have]
        p, old, g_old, sf_mean, tau_mean = zip(*(parts[i] for i in np.flatnonzero(have)))
        C0 = np.stack([o.C_eb for o in old])
        v0 = np.stack([o.v_e for o in old])
        C1 = np.stack([navs[k - 1].C_eb for k in fk])
        r1 = np.stack([navs[k - 1].r_e for k in fk])
        v1 = np.stack([navs[k - 1].v_e for k in fk])
        sf_mean, tau_mean, g_old = np.stack(sf_mean), np.asarray(tau_mean), np.stack(g_old)
        span = self.t[fk] - self.t[fk - 1]
        g_new = earth.gravity_ecef(r1 + 0.5 * span[:, None] * v1)
        w = earth.OMEGA_IE_E
        c_old = 2.0 * cross(w, v0 + np.einsum("nij,nj->ni", C0, sf_mean) + g_old * tau_mean[:, None])
        c_new = 2.0 * cross(w, v1 + np.einsum("nij,nj->ni", C1, sf_mean) + g_new * tau_mean[:, None])
        D = np.einsum("nij,nkj->nik", C1, C0)
        w_left = w - D @ w
        gravity = g_new + np.einsum("nij,nj->ni", D, c_old) - c_new + 2.0 * cross(w_left, v1)
        turn = np.arccos(np.clip(0.5 * (np.trace(D, axis1=1, axis2=2) - 1.0), -1.0, 1.0))
        ok = turn <= FOLD_MAX_ROTATION_RAD
        for i in np.flatnonzero(ok):
            k = int(fk[i])
            p[i].n_gravity = gravity[i]
            p[i].setOmegaCoriolis(w_left[i])
            self.guess[k - 1] = navs[k - 1]
        return np.sort(np.concatenate([ks[~have], fk[~ok]]))
