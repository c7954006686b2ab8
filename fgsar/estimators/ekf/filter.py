"""The EKF's loop: propagation between events, updates, outputs; :func:`run`."""

from __future__ import annotations

import time

import numpy as np

from fgsar.data.estimate import Estimate, kinds_line
from fgsar.data.mission import Mission, validate_mission
from fgsar.errors import FgsarError
from fgsar.estimators.ekf.dynamics import Dynamics
from fgsar.estimators.ekf.gnss import GnssUpdates
from fgsar.estimators.ekf.imu_watch import ImuWatch
from fgsar.estimators.ekf.layout import _collection_slots, _Layout
from fgsar.estimators.ekf.options import (
    EkfOptions,
    imu_watch_attitude_first,
    imu_watch_code_steps,
    imu_watch_span_s,
)
from fgsar.estimators.ekf.replay import Replay, _Loop
from fgsar.estimators.ekf.updates import Updates
from fgsar.models import earth, imu_spikes, noise, strapdown
from fgsar.models.noise import level_flight_accel_bias_sigma_mps2


def _check_batch(missions):
    m0 = missions[0]
    for k, m in enumerate(missions[1:], 1):
        same = (
            m.receiver == m0.receiver
            and np.array_equal(m.imu.time_s, m0.imu.time_s)
            and np.array_equal(m.gnss.time_s, m0.gnss.time_s)
            and np.array_equal(m.gnss.sv_id, m0.gnss.sv_id)
            and np.array_equal(m.baro.time_s, m0.baro.time_s)
            and np.array_equal(m.sar.time_s, m0.sar.time_s)
            and np.array_equal(m.sar.target_id, m0.sar.target_id)
            and np.array_equal(m.sar.collections(), m0.sar.collections())
            and np.array_equal(m.targets.target_id, m0.targets.target_id)
        )
        if not same:
            raise FgsarError(f"mission {k} of the batch has other times, channels or looks than mission 0; run it separately")


def run(missions, options: EkfOptions = EkfOptions()):
    """Run the EKF on one Mission or a batch of Missions of the same structure.

    Returns an :class:`~fgsar.data.estimate.Estimate` (or a list, for a list input).
    """
    single = isinstance(missions, Mission)
    missions = [missions] if single else list(missions)
    for m in missions:
        validate_mission(m)
    _check_batch(missions)
    t_start = time.perf_counter()
    hint = "implausible measurements in the input? (an innovation gate, --gate-sigma, rejects outliers)"
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            ests = _Filter(missions, options).run()
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise FgsarError(f"ekf: the filter diverged ({exc}); {hint}") from None
    for e in ests:
        bad = ~np.all(np.isfinite(e.position_e_m), axis=1)
        if bad.any():
            raise FgsarError(f"ekf: the filter diverged at epoch {int(np.argmax(bad))} ({e.time_s[np.argmax(bad)]:g} s); {hint}")
    wall = time.perf_counter() - t_start
    for e in ests:
        e.compute_time_s = wall / len(ests)
    return ests[0] if single else ests

class _Filter(Dynamics, Updates, GnssUpdates, Replay):

    def __init__(self, missions, options):
        self.missions = missions
        self.opt = options
        m0 = missions[0]
        self.R = len(missions)
        self.receiver = m0.receiver
        self.rx = noise.receiver(m0.receiver)
        self.spec = m0.spec
        self.channels = m0.gnss.sv_id.shape[1]
        self.target_ids = list(m0.targets.target_id)
        # Per body axis, the variance of the accelerometer error that acts as a bias in level flight;
        # the vertical-accel state holds, without IMU-bias states, the z axis's (the scale factor
        # times g with the bias); with them, the body-frame bias states do.
        self.body_bias2 = level_flight_accel_bias_sigma_mps2(self.spec) ** 2
        self.fd_sigma2 = self.body_bias2[2] if not options.imu_bias_states else self.spec.accel_bias_sigma_mps2**2
        rb = options.range_bias_states
        sats = np.unique(m0.gnss.sv_id[m0.gnss.sv_id > 0])
        self.sat_slot = np.zeros(int(max(sats.max(initial=0), 0)) + 1, dtype=int)  # satellite id -> rbias slot
        self.sat_slot[sats] = np.arange(sats.size)
        self.n_sats = int(sats.size)
        if options.sar_bias not in ("full", "lumped"):
            raise FgsarError(f"ekf: sar_bias must be 'full' or 'lumped', got {options.sar_bias!r}")
        if options.prediction_inflation not in ("scaled", "added", "added-coast", "by-receiver"):
            raise FgsarError("ekf: prediction_inflation must be 'scaled', 'added', 'added-coast' or 'by-receiver', "
                             f"got {options.prediction_inflation!r}")
        if options.slip_reference not in ("corrected", "fed-back"):
            raise FgsarError(f"ekf: slip_reference must be 'corrected' or 'fed-back', got {options.slip_reference!r}")
        self.sar_coll = m0.sar.collections()
        self.coll_slot, n_slots = _collection_slots(m0.sar.time_s, self.sar_coll)
        self.sar_first = np.zeros(self.sar_coll.size, dtype=bool)  # the first sample of each collection
        self.sar_first[np.unique(self.sar_coll, return_index=True)[1]] = True
        self.L = _Layout(
            self.rx, self.channels, len(self.target_ids), options.imu_bias_states, rb, options.station_tropo_state,
            self.n_sats, 4 if options.sar_bias == "full" else 2, n_slots,
        )
        # Stacked data (runs first).
        self.dtheta = np.stack([m.imu.dtheta_b_rad for m in missions])
        self.dv = np.stack([m.imu.dv_b_mps for m in missions])
        # Spikes in the increments repaired before they are integrated (``imu_spikes``; with the gate).
        self.imu_repaired = np.zeros(len(missions), dtype=np.int64)
        if options.gate_sigma is not None:
            self.dtheta, self.dv, mask = imu_spikes.repaired(m0.imu.time_s, self.dtheta, self.dv, m0.spec)
            self.imu_repaired = mask.sum(axis=1)
        # Measurements stacked over runs once, not at every epoch.
        self.baro_z = np.stack([m.baro.altitude_m for m in missions])
        self.sar_z = np.stack([np.stack([m.sar.range_m, m.sar.range_rate_mps], -1) for m in missions])
        self.obs = {}
        for side in ("rover", "base"):
            if side == "base" and m0.gnss.base is None:
                continue
            for name in ("sv_position_e_m", "pseudorange_m", "carrier_phase_m"):
                self.obs[side, name] = np.stack([getattr(getattr(m.gnss, side), name) for m in missions])
        self.t_imu = m0.imu.time_s
        self._slip_prev = None  # cpgps: the last epoch's channels, SD phases and antenna (slip test)
        self.watch = None  # the IMU watch (``imu_watch``), made by run()
        self._taken = None  # (epoch, (R, C) channels whose code no screen left out), set by _gnss_update
        self._freed = None  # {GNSS epoch: (R, n, n) covariance added} while a replay runs (``Replay``)
        self._checkpoints = {}  # GNSS epoch -> the loop's state after it (``Replay``; with the watch)

    # ---------------------------------------------------------------- setup
    def _initial(self):
        L, R, s = self.L, self.R, self.spec
        al = [m.alignment for m in self.missions]
        nav = strapdown.NavState.from_ecef(
            self.t_imu[0],
            np.stack([a.position_e_m for a in al]),
            np.stack([a.velocity_e_mps for a in al]),
            np.stack([a.C_eb for a in al]),
        )
        x = np.zeros((R, L.n))
        P = np.zeros((R, L.n, L.n))
        d = np.zeros((R, L.n))
        d[:, L.p] = np.stack([a.position_sigma_m for a in al]) ** 2
        d[:, L.v] = np.stack([a.velocity_sigma_mps for a in al]) ** 2
        d[:, L.psi] = np.stack([a.attitude_sigma_rad for a in al]) ** 2
        d[:, L.baro] = s.baro_gm_sigma_m**2
        d[:, L.fd] = self.fd_sigma2
        if L.gb is not None:
            d[:, L.gb] = s.gyro_bias_sigma_rps**2
            d[:, L.ab] = self.body_bias2
        if L.clock is not None:
            k = self.rx.clock_scale  # dgps: rover minus station clock
            d[:, L.clock] = [k * s.clock_bias0_sigma_m**2, k * s.clock_drift0_sigma_mps**2]
        if L.trop is not None:
            d[:, L.trop] = self._station_tropo_sigma() ** 2
        P[:, np.arange(L.n), np.arange(L.n)] = d
        for j, sl in enumerate(L.targets):
            x[:, sl] = np.stack([m.targets.position_e_m[j] for m in self.missions])
            P[:, sl, sl] = np.stack([m.targets.covariance_e_m2[j] for m in self.missions])
        if self.opt.height_constraint:
            x, P = self._height_update(x, P)
        return nav, x, P

    def _event(self, st, i):
        """Propagate the loop's state ``st`` to IMU sample i and make the updates of its event
        (baro, GNSS, SAR). With ``_freed`` (a replay, ``Replay``), the navigation covariance of
        its runs grows at the GNSS epochs it names, after their propagation and before their updates."""
        L, R, s = self.L, self.R, self.spec
        events, dt_imu = self._events, self._dt_imu
        nav, x, P, i_prev, sub = st.nav, st.x, st.P, st.i_prev, st.sub
        if i > i_prev:
            sl = slice(i_prev, i)
            dth, dvv = self.dtheta[:, sl], self.dv[:, sl]
            # Compensate with the estimated biases (vertical aiding and, if on, IMU biases).
            dt_col = dt_imu[sl][None, :, None]
            c_be = np.swapaxes(nav.C_eb, -1, -2)
            lla = earth.ecef_to_geodetic(nav.r_e)
            c_en = earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])
            down_b = np.einsum("rij,rj->ri", c_be, c_en[:, :, 2])
            dvv = dvv - (x[:, L.fd.start][:, None] * down_b)[:, None, :] * dt_col
            if L.gb is not None:
                dth = dth - x[:, None, L.gb] * dt_col
                dvv = dvv - x[:, None, L.ab] * dt_col
            dt_prop = self.t_imu[i] - self.t_imu[i_prev]
            if sub is not None and sub[0] == i_prev:
                # A sub-step that a SAR sample makes inside a GNSS interval: F and Q of the
                # interval's first step, and the transition of a step of this length, are
                # reused (a CHOICE: F moves with the nominal state by under 1e-3 relative in a
                # second; a 10 Hz collection would otherwise cost ten discretizations a second).
                _, F, q, cache = sub
                key = round(float(dt_prop), 9)
                if key not in cache:
                    cache[key] = self._discretize(F, q, dt_prop)
                phi, Qd = cache[key]
            else:
                f_mean = dvv.sum(axis=1) / dt_prop
                w_mean = dth.sum(axis=1) / dt_prop
                F, q = self._F_Q(nav, f_mean, w_mean)
                phi, Qd = self._discretize(F, q, dt_prop)
                cache = {round(float(dt_prop), 9): (phi, Qd)}
            sub = (i, F, q, cache) if not ({"gnss", "baro"} & set(events[i])) else None
            nav = strapdown.integrate(nav, self.t_imu[i_prev : i + 1], dth, dvv)
            # The mechanization is compensated with the bias estimates, so the
            # predicted navigation errors stay zero; only total states evolve.
            x = np.einsum("rij,rj->ri", phi, x)
            x[:, : L.psi.stop] = 0.0
            P = phi @ P @ np.swapaxes(phi, -1, -2) + Qd
            if self.watch is not None:
                self.watch.propagate(phi, dvv, dt_prop)
            i_prev = i
        ev = events[i]
        if self._freed is not None and ev.get("gnss") in self._freed:
            P = P + self._freed[ev["gnss"]]
        if "baro" in ev:
            kb = ev["baro"]
            z = self.baro_z[:, kb]
            h_ins = earth.ecef_to_geodetic(nav.r_e)[:, 2]
            y = (z - (h_ins + x[:, L.baro.start]))[:, None]
            H = np.zeros((R, 1, L.n))
            H[:, 0, L.p.start + 2] = 1.0  # h_true = h_ins + dp_D
            H[:, 0, L.baro.start] = 1.0
            Rb = np.full((R, 1, 1), s.baro_noise_sigma_m**2)
            P, y, H, held = self._baro_jump(kb, P, y, H, Rb)
            x, P = self._update(x, P, y, H, Rb, kind="baro")
            if held.any():
                self.innov[-1][held] = np.nan  # held out: no innovation, as the gate's exclusions
            baro_taken = np.isfinite(self.innov[-1][:, 0])
            # Feed back after every update, so the next one is linearized at the
            # corrected solution with zero navigation error states.
            nav, x = self._feedback(nav, x)
        if "gnss" in ev:
            x, P = self._gnss_update(ev["gnss"], nav, x, P)
            nav, x = self._feedback(nav, x)
        # (A SAR-only event has no navigation errors to feed back: the propagation zeroed them.)
        if "sar" in ev:
            nav, x, P = self._sar_update(ev["sar"], nav, x, P)
        if "baro" in ev:  # the baro jump test's reference: the sample against this epoch's final solution
            self._remember_baro(kb, z, nav, x, baro_taken)
        st.nav, st.x, st.P, st.i_prev, st.sub = nav, x, P, i_prev, sub

    # ---------------------------------------------------------------- run
    def run(self):
        L, R = self.L, self.R
        m0 = self.missions[0]
        self.innov = []
        self.rejected = np.zeros(R, dtype=np.int64)  # measurement rows excluded by the gate, per run
        self.rejected_kind = {}  # the same by kind of update ("gnss", "baro", "sar", "height"), (R,) each
        self.clock_jumps = np.zeros(R, dtype=np.int64)  # receiver clock jumps repaired, per run
        self.range_jumps = np.zeros(R, dtype=np.int64)  # range-error jumps let through, per run
        # ``_range_jump``'s bookkeeping, per run and satellite slot: the epoch and post-fit residual
        # of the satellite's last row taken, a first failure held out, and the epoch of its last test.
        self._ref_epoch = np.full((R, self.n_sats), -(10**9))
        self._ref_val = np.zeros((R, self.n_sats))
        self._pend = np.zeros((R, self.n_sats), bool)
        self._pend_epoch = np.full((R, self.n_sats), -(10**9))
        self.range_jump_stat = np.zeros(R)  # the jump test's largest statistic, per run (clean-data checks)
        # ``_baro_jump``'s: the last baro sample taken and its post-fit residual, a first failure's sample.
        self._baro_ref_k, self._baro_ref = np.full(R, -(10**9)), np.zeros(R)
        self._baro_pend_k, self._baro_pend_d = np.full(R, -(10**9)), np.zeros(R)
        self.baro_jumps = np.zeros(R, dtype=np.int64)
        self.baro_jump_stat = np.zeros(R)
        nav, x, P = self._initial()
        span = imu_watch_span_s(self.opt, self.receiver)
        self.watch = ImuWatch(self, span, imu_watch_attitude_first(self.opt, self.receiver),
                              imu_watch_code_steps(self.opt, self.receiver)) \
            if span and self.opt.gate_sigma is not None else None
        self.slips = []  # cpgps: detected cycle slips (epoch, channel, run)
        self._slip_prev = None
        # Every feedback's antenna correction, summed (read only by slip_reference "fed-back")
        self._antenna_fed_back_e = np.zeros((R, 3))
        # cpgps, a majority slip verdict (``EkfOptions.slip_majority_deferred``): the epoch of the
        # last one, and of a first one still pending (its channels) per run
        self._slip_major_k, self._slip_pend_k = np.full(R, -(10**9)), np.full(R, -(10**9))
        self._slip_pend = np.zeros((R, self.channels), dtype=bool)
        self.prev_ids = np.zeros(self.channels, dtype=m0.gnss.sv_id.dtype)
        self.rbias_sigma2 = np.ones((R, self.n_sats))
        self.sat_seen = np.zeros(self.n_sats, dtype=bool)
        dt_imu = np.diff(self.t_imu)
        step = float(np.median(dt_imu))

        def sample_index(t):
            return int(np.clip(np.round((t - self.t_imu[0]) / step), 0, self.t_imu.size - 1))

        events = {}
        for k, t in enumerate(m0.gnss.time_s):
            events.setdefault(sample_index(t), {}).setdefault("gnss", k)
        for k, t in enumerate(m0.baro.time_s):
            events.setdefault(sample_index(t), {}).setdefault("baro", k)
        for j, t in enumerate(m0.sar.time_s):
            events.setdefault(sample_index(t), {}).setdefault("sar", []).append(j)
        order = sorted(events)
        n_out = m0.gnss.time_s.size
        T = len(self.target_ids)
        out_pos = np.zeros((R, n_out, 3))
        out_vel = np.zeros((R, n_out, 3))
        out_att = np.zeros((R, n_out, 3, 3))
        out_Pp = np.zeros((R, n_out, 3, 3))
        out_Pv = np.zeros((R, n_out, 3, 3))
        out_Pa = np.zeros((R, n_out, 3, 3))
        out_tp = np.zeros((R, n_out, T, 3))
        out_tP = np.zeros((R, n_out, T, 3, 3))
        epoch_time = np.zeros(n_out)
        self._events, self._order, self._dt_imu = events, order, dt_imu
        st = _Loop(nav, x, P)
        for n, i in enumerate(order):
            t0 = time.perf_counter()
            self._event(st, i)
            ev = events[i]
            if "gnss" in ev:
                k = ev["gnss"]
                if self.watch is not None:
                    taken = self._taken[1] if self._taken is not None and self._taken[0] == k else \
                        np.zeros((R, self.channels), dtype=bool)
                    self.watch.observe(k, n, st, taken)
                    self._checkpoint(n, k, st)
                nav, x, P = st.nav, st.x, st.P
                out_pos[:, k], out_vel[:, k], out_att[:, k] = nav.r_e, nav.v_e, nav.C_eb
                out_Pp[:, k] = P[:, L.p, L.p]
                out_Pv[:, k] = P[:, L.v, L.v]
                out_Pa[:, k] = P[:, L.psi, L.psi]
                for j, ts in enumerate(L.targets):
                    out_tp[:, k, j] = x[:, ts]
                    out_tP[:, k, j] = P[:, ts, ts]
                epoch_time[k] += time.perf_counter() - t0
        innov = [np.concatenate([w[r][np.isfinite(w[r])] for w in self.innov]) for r in range(R)] if self.innov else [np.zeros(0)] * R
        return [
            Estimate(
                # The default EKF without its IMU-bias states is the white-bias one (``white_bias_options``).
                estimator="ekf-white-bias" if L.gb is None and self.opt.name == "ekf" else self.opt.name,
                receiver=self.receiver,
                smoothed=0,
                time_s=m0.gnss.time_s.copy(),
                position_e_m=out_pos[r],
                velocity_e_mps=out_vel[r],
                C_eb=out_att[r],
                position_cov_n_m2=out_Pp[r],
                velocity_cov_n_m2ps2=out_Pv[r],
                attitude_cov_n_rad2=out_Pa[r],
                target_id=np.array(self.target_ids, dtype=np.int32),
                target_position_e_m=out_tp[r],
                target_cov_e_m2=out_tP[r],
                innovations_standardized=innov[r],
                compute_time_s=0.0,
                epoch_compute_time_s=epoch_time / R,
                state_count=L.n,
                rejected_measurements=int(self.rejected[r]),
                rejected_by_kind=kinds_line({**{k: v[r] for k, v in self.rejected_kind.items()},
                                             "clock jumps repaired": self.clock_jumps[r],
                                             "range-error jumps": self.range_jumps[r],
                                             "baro jumps": self.baro_jumps[r],
                                             "imu watch repairs": 0 if self.watch is None else self.watch.count[r],
                                             "imu watch code steps": 0 if self.watch is None else self.watch.code_steps[r],
                                             "imu samples repaired": self.imu_repaired[r]}),
                chi2_per_dof=float(np.mean(innov[r] ** 2)) if innov[r].size else float("nan"),
                chi2_dof=int(innov[r].size),
            )
            for r in range(R)
        ]
