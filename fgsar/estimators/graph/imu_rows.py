"""The IMU factors: the Mission's increments compensated and preintegrated between keyframes."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from factors import imu as fimu
from factors import keys as K
from fgsar.estimators.graph.nav import Nav
from fgsar.models import earth
from fgsar.models.noise import maneuver_imu_psd


class ImuRows:
    """The builder's IMU part (a mixin of :class:`GraphBuilder`)."""

    def _compensate(self, ks, C_prev, r_prev, v_prev):
        """Earth-frame increments of the intervals ending at keyframes ``ks`` (vectorized).

        ``C_prev, r_prev, v_prev`` (len(ks), ...) are the guesses at the intervals' starts.
        Returns, per interval, (dtheta_e, dv_e, dt, gravity_e, accel and gyro manoeuvre PSDs,
        the samples handed to GTSAM: ``factors.imu.coarse_samples``' (acc, gyro, dt)).
        """
        ks = np.asarray(ks)
        starts, ends = self.idx[ks - 1], self.idx[ks]
        counts = ends - starts
        owner = np.repeat(np.arange(ks.size), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        sidx = np.arange(counts.sum()) - first + starts[owner]
        imu = self.m.imu
        dt = self.t_imu[sidx + 1] - self.t_imu[sidx]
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
        lla = earth.ecef_to_geodetic(np.asarray(r_prev))
        down_b = np.einsum("nji,nj->ni", np.asarray(C_prev), earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])[:, :, 2])
        acc, gyr = maneuver_imu_psd(self.s, np.add.reduceat(dv_c, heads) / span_s, np.add.reduceat(dth_e, heads) / span_s,
                                    down_b, self.opt.maneuver_noise_time_s)
        cuts = np.cumsum(counts)[:-1]
        c_acc, c_gyr, c_dt, c_counts = fimu.coarse_samples(dth_e, dv_c, dt, counts, self.opt.imu_block_samples)
        c_cuts = np.cumsum(c_counts)[:-1]
        coarse = zip(np.split(c_acc, c_cuts), np.split(c_gyr, c_cuts), np.split(c_dt, c_cuts))
        return list(zip(np.split(dth_e, cuts), np.split(dv_c, cuts), np.split(dt, cuts), g_e, acc, gyr, coarse))

    def prepare(self, guesses):
        """Compensate every interval at once from ``guesses(k) -> Nav`` (the batch path)."""
        ks = np.arange(1, self.n)
        if ks.size:
            navs = [guesses(k - 1) for k in ks]
            out = self._compensate(ks, np.stack([g.C_eb for g in navs]), np.stack([g.r_e for g in navs]),
                                   np.stack([g.v_e for g in navs]))
            self._prepared = {int(k): (navs[i], out[i]) for i, k in enumerate(ks)}

    def preintegrate(self, k, nav_prev: Nav):
        """Preintegrated IMU measurements from keyframe k-1 to k, compensated with ``nav_prev``."""
        s = self.s
        hit = self._prepared.pop(k, None)
        if hit is not None and hit[0] is nav_prev:
            dth_e, dv_c, dt, g_e, acc, gyr, coarse = hit[1]
        else:
            dth_e, dv_c, dt, g_e, acc, gyr, coarse = self._compensate([k], nav_prev.C_eb[None], nav_prev.r_e[None],
                                                              nav_prev.v_e[None])[0]
        if k in self.sar_at:  # the interval's SAR rows place their samples with the same increments
            self._sar_compensation[k] = (nav_prev, (dth_e, dv_c, dt, g_e))
        p = fimu.plain_params(g_e, s.gyro_arw_rad_per_rts, s.accel_vrw_mps_per_rts, gyro_extra_psd=gyr,
                              accel_extra_psd=acc)
        return fimu.preintegrate_samples(p, *coarse)

    def compensation(self, k, nav_prev: Nav):
        """The compensated increments of interval k at the guess ``nav_prev``: those the IMU factor
        was made with when it used the same guess (SAR intervals keep them), else computed."""
        hit = self._sar_compensation.get(k)
        if hit is not None and (hit[0] is nav_prev or (np.array_equal(hit[0].r_e, nav_prev.r_e)
                                                       and np.array_equal(hit[0].v_e, nav_prev.v_e)
                                                       and np.array_equal(hit[0].C_eb, nav_prev.C_eb))):
            return hit[1]
        return self._compensate([k], nav_prev.C_eb[None], nav_prev.r_e[None], nav_prev.v_e[None])[0][:4]

    def _imu(self, k, pim):
        return fimu.imu_factor_shared_bias(K.X(k - 1), K.V(k - 1), K.X(k), K.V(k), K.B(int(self.seg[k - 1])), pim)

    def imu_factor(self, k, nav_prev: Nav):
        """The IMU factor from keyframe k-1 to k, compensated with ``nav_prev`` (for relinearizing)."""
        self.guess[k - 1] = nav_prev
        return self._imu(k, self.preintegrate(k, nav_prev))

    def imu_factors_at(self, values):
        """Every interval's IMU factor recompensated at the trajectory in ``values`` (all
        intervals compensated in one vectorized pass): yields ``(k, factor)`` for k = 1..n-1."""
        navs = [Nav.from_values(values, k) for k in range(self.n - 1)]
        self.prepare(navs.__getitem__)
        for k in range(1, self.n):
            yield k, self.imu_factor(k, navs[k - 1])
