"""The mission graph, built one epoch at a time (:class:`GraphBuilder`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import gtsam
import numpy as np

from factors import baro as fbaro
from factors import keys as K
from factors import linear, sar
from fgsar.constants import C_MPS
from fgsar.data.estimate import Estimate, kinds_line
from fgsar.data.mission import ImuData, Mission, validate_mission
from fgsar.errors import FgsarError
from fgsar.estimators.graph.gnss_rows import GnssRows
from fgsar.estimators.graph.imu_rows import ImuRows
from fgsar.estimators.graph.imu_watch import ImuWatch
from fgsar.estimators.graph.nav import Nav
from fgsar.estimators.graph.options import GraphOptions, range_level_test
from fgsar.estimators.graph.sar_rows import SarRows
from fgsar.models import earth, imu_spikes, noise
from fgsar.models.measurements import target_height, terrain_height
from fgsar.models.noise import bias_instability_psd, level_flight_accel_bias_sigma_mps2

#: The baro jump test's threshold over ``gate_sigma`` sigmas of the residual's change (a CHOICE).
BARO_JUMP_MARGIN = 1.0
#: A receiver clock jump found at an epoch (``_clock_jump_m``) is let through the clock factor of
#: its interval with this many times its size as the bias step's sigma (a CHOICE: the step then
#: weighs as a tenth of a sigma).
CLOCK_JUMP_SIGMAS = 10.0


@dataclass
class MissionGraph:
    graph: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    n_epochs: int
    builder: GraphBuilder = field(repr=False, default=None)


def _pose_prior_cov(c_nb, pos_sigma_n, att_sigma_n):
    """Pose3 prior covariance (tangent [rot_b, trans_b]) from NED sigmas."""
    c_bn = c_nb.T
    cov = np.zeros((6, 6))
    cov[:3, :3] = c_bn @ np.diag(att_sigma_n**2) @ c_nb
    cov[3:, 3:] = c_bn @ np.diag(pos_sigma_n**2) @ c_nb
    return cov


class GraphBuilder(ImuRows, SarRows, GnssRows):
    """Builds the mission graph one epoch at a time.

    ``first(nav0)`` returns the factors and new values of epoch 0 (priors
    included); ``step(k, nav_prev, nav_k=None, bias=None)`` those of epoch
    ``k``: the IMU factor from ``k - 1``, the process-model steps, and the
    measurements at ``k``. ``nav_prev`` is the guess of the state at ``k - 1``
    used to compensate the increments; ``nav_k`` the guess at ``k`` (None:
    predicted by the preintegration from ``nav_prev`` and ``bias``). Every
    value ever inserted is kept in ``self.values`` (the initial values of a
    batch solve).
    """

    def __init__(self, mission: Mission, options: GraphOptions = GraphOptions(), target_init: dict | None = None,
                 link_horizon_s: float = np.inf, complete: bool = False, imu_faults: dict | None = None,
                 keep_fold_parts: bool = False, watch_imu: bool = False, code_steps=()):
        self.m = mission
        self.rx = noise.receiver(mission.receiver)
        self.opt = options
        #: IMU samples whose spikes were repaired before integration (``imu_spikes``; with the gate).
        #: The live estimator screens the samples it is fed and adds its count here.
        self.imu_repaired = 0
        if options.gate_sigma is not None:
            imu = mission.imu
            dth, dv, mask = imu_spikes.repaired(imu.time_s, imu.dtheta_b_rad, imu.dv_b_mps, mission.spec)
            if mask.any():
                self.m = replace(mission, imu=ImuData(imu.time_s, dth, dv))
            self.imu_repaired = int(mask.sum())
        self.s = s = mission.spec
        g = mission.gnss
        self.t = g.time_s
        self.n = self.t.size
        t_imu = mission.imu.time_s
        if self.t[0] < t_imu[0] - 1e-9 or self.t[-1] > t_imu[-1] + 1e-9:
            raise FgsarError(
                f"mission: GNSS epochs span {self.t[0]:.3f}..{self.t[-1]:.3f} s but the IMU only "
                f"{t_imu[0]:.3f}..{t_imu[-1]:.3f} s; the graph needs IMU data between all keyframes"
            )
        self.t_imu = t_imu
        self.idx = np.searchsorted(t_imu, self.t - 1e-9)
        off = np.abs(t_imu[np.clip(self.idx, 0, t_imu.size - 1)] - self.t)
        if np.any(off > 1e-6):
            k = int(np.argmax(off))
            raise FgsarError(
                f"mission: GNSS epoch {k} at {self.t[k]:.6f} s falls between IMU samples; the graph keyframes "
                f"at IMU sample times (resample the GNSS epochs, or the IMU, so they coincide)"
            )
        if abs(mission.alignment.time_s - self.t[0]) > 1e-6:
            raise FgsarError(
                f"mission: the alignment is at {mission.alignment.time_s:.6f} s but the first GNSS epoch at "
                f"{self.t[0]:.6f} s; the graph's priors sit on the first keyframe"
            )
        self.seg = np.floor((self.t - self.t[0]) / options.bias_segment_s + 1e-9).astype(int)
        self.values = gtsam.Values()
        # Measurements at each keyframe.
        self.baro_at = self._assign(mission.baro.time_s, "baro")
        self.sar_at = self._assign_sar(mission.sar.time_s)
        self.sar_coll = mission.sar.collections()
        self.sar_started = set()  # collections whose bias variable exists
        #: Each SAR factor made: (epoch k, collection, sample indices); ``sar_local`` the indices of
        #: those of the last first()/step() in the graph it returned.
        self.sar_blocks = []
        self.sar_keys = []  # each block's factor's keys (the fixed-lag smoother finds it by them)
        self.sar_local = []
        self.sar_lin_targets = {}  # target id -> the point its newest SAR factors are linearized at
        self.target_init = {} if target_init is None else dict(target_init)  # id -> initial value
        self._baro_seen = mission.baro.time_s.size  # samples already assigned (streaming, extend())
        self._sar_seen = mission.sar.time_s.size
        #: Measurements the gross-error screen left out (``GraphOptions.gate_sigma``):
        #: (epoch, "baro", "gnss", "sar" or "imu", sample, channel or interval index).
        self.rejected = []
        #: IMU intervals the batch's screen left out (``batch._imu_fault``): interval k (keyframe
        #: k-1 to k) -> (gyro, accelerometer) noise scale of its factor; its SAR samples left out.
        self.imu_fault_scale = dict(imu_faults or {})
        self.rejected.extend((k, "imu", k) for k in sorted(self.imu_fault_scale))
        # IMU noise.
        self.gyro_rw_psd, self.acc_rw_psd = bias_instability_psd(s)
        # GNSS bookkeeping (channel arcs), advanced by the steps in order.
        m = g.sv_id.shape[1]
        self.prev_ids = np.zeros(m, dtype=g.sv_id.dtype)
        self.clock_meds = []  # (epoch, median code residual less the clock jumps found, m): ``_clock_jump_m``
        self.clock_jumps = []  # (epoch, jump m) of the receiver clock jumps found
        self.range_jumps = []  # (epoch, channel, jump m) of the range-error jumps found (``_range_jumps``)
        self.code_ref = {}  # satellite -> (epoch, code residual) of its last measurement taken (``_range_jumps``)
        self.range_pending = {}  # satellite -> epoch of a first failure, held out
        self.code_taken = None  # (epoch, channels, antenna, residuals) of the last epoch's pseudoranges taken
        # The baro jump test (``_baro_jump``): the last sample taken (epoch, sample), its reference
        # residual (epoch, m), a first failure (epoch, m), the samples held out, the jumps confirmed.
        self.baro_taken, self.baro_ref, self.baro_pending, self.baro_held, self.baro_jumps = None, None, None, set(), []
        self.baro_jump_stat = 0.0
        self.range_jump_stat = 0.0  # the jump test's largest statistic, in white-code sigmas of a difference
        self.range_level = range_level_test(options, mission.receiver) and options.gate_sigma is not None
        self.code_level = {}  # satellite -> [(epoch, level m)] of the level test (``_range_levels``)
        self.range_level_jumps = []  # (epoch, channel, jump m) the level test found
        self.range_level_stat = 0.0  # the level test's largest statistic, in its sigmas
        #: Code steps given to the build (the batch's code level screen, ``code_levels``): satellite ->
        #: (onset epoch, step m) still to be let through; (epoch, channel, step m) let through; cpgps
        #: (no range-error chain to free): satellite -> the onset its code rows are left out from.
        steps = {int(sat): (int(k), float(v)) for sat, k, v in code_steps}
        self.code_steps_out = {sat: kv[0] for sat, kv in steps.items()} if self.rx.carrier else {}
        self.code_steps_due, self.code_steps_given = ({} if self.rx.carrier else steps), []
        # Each satellite's correlated range error is one Gauss-Markov chain across its tracked
        # epochs, through channel changes and gaps (a satellite that comes back brings back its
        # error): satellite id -> (last epoch, channel, budget variance, variable key). A gap
        # longer than ``link_horizon_s`` starts the chain again (the fixed-lag smoother holds a
        # satellite's last variable in its window that long, see ``held_range_errors``).
        self.sat_last = {}
        self.link_horizon_s = float(link_horizon_s)
        self.arc = np.zeros(m, dtype=int)
        self.next_arc = 0
        self.arcs_at = {}  # cpgps: epoch -> ambiguity arcs of its double differences
        self.arc_start = {}  # cpgps: arc -> (first epoch, channel)
        self.arc_copy = {}  # cpgps: arc -> (its current variable's copy number, that variable's span)
        self.arc_keys_at = {}  # cpgps: epoch -> the variables of arcs_at's arcs at that epoch
        self.channels_at = {}  # cpgps: epoch -> channels of arcs_at
        self.slips = []  # cpgps: detected cycle slips (epoch, channel, size in cycles)
        self.k_clk = self.rx.clock_scale  # dgps: the rover-minus-station clock
        if self.rx.station_corrected:
            self.trop_sigma_m = self._station_trop_sigma()
        self._prev_phase = None  # cpgps: (epoch, channel ids, SD carrier phases) for the slip test
        self._next = 0
        #: The mission's epoch count when the Mission is complete (batch and replay), else -1 (live).
        self.n_final = self.n if complete else -1
        #: Index in the whole graph of each epoch's IMU factor and of each SAR block (``build_all``).
        self.imu_index = np.full(self.n, -1)
        self.sar_index = []
        self.imu_local = -1  # index of the IMU factor in the graph returned by the last step()
        #: cpgps double-difference rows (``GnssRows._dd_rows``): epoch -> (channels, reference
        #: first; their ambiguity variables; the noise; the antenna position they were linearized
        #: at); ``dd_local`` the index of the last first()/step()'s rows in the graph it returned
        #: (-1: none); ``dd_index`` epoch -> index in the whole graph (``build_all``).
        self.dd_made: dict = {}
        self.dd_local = -1
        self.dd_index: dict = {}
        self.guess: dict[int, Nav] = {}  # the state guess each IMU factor k+1 was compensated with
        self._prepared: dict = {}
        #: SAR intervals: epoch -> (guess, compensated increments) of its newest IMU factor.
        self._sar_compensation: dict = {}
        #: Epoch -> (its IMU factor's parameters, guess, gravity, Coriolis parts), for ``ImuRows._fold``;
        #: kept only with ``keep_fold_parts`` (the estimators that relinearize: the batch and iSAM2's
        #: smoothed answer; the others would compute and hold them for nothing, a live run for hours).
        self._fold_parts: dict = {}
        self.keep_fold_parts = keep_fold_parts
        #: The online estimators' IMU-interval screen (``imu_watch``; ``watch_imu``, with the gate
        #: and ``GraphOptions.imu_watch_span_s``); ``imu_replaced`` the factors of the last step()
        #: that replace an interval's factor made before: [(interval k, factor)].
        self.imu_watch = (ImuWatch(self, options.imu_watch_span_s)
                          if watch_imu and options.gate_sigma is not None and options.imu_watch_span_s else None)
        self.imu_replaced = []
        #: SAR blocks (numbers in ``sar_blocks``) the watch left out, their samples' antenna placed
        #: through a repaired interval (as the batch leaves them out); ``sar_dropped_now`` those of
        #: the last step() that a solver holds already.
        self.sar_dropped = set()
        self.sar_dropped_now = []

    def extend(self, mission: Mission):
        """Streaming: ``mission`` holds the data received so far, one GNSS epoch more than before.

        Baro and SAR samples received since the last epoch are attached to the new epoch
        (a live feed cannot wait for the nearest one), moved to it as in :meth:`_measurements`.
        """
        k = mission.gnss.time_s.size - 1
        if k != self.n:
            raise RuntimeError(f"extend(): expected {self.n + 1} epochs, got {k + 1}")
        t_k = float(mission.gnss.time_s[k])
        if t_k <= self.t[-1]:
            raise FgsarError(f"online: GNSS epoch at {t_k:.6f} s does not follow the last one ({self.t[-1]:.6f} s)")
        t_imu = mission.imu.time_s
        i = int(np.searchsorted(t_imu, t_k - 1e-9))
        if i >= t_imu.size or abs(t_imu[i] - t_k) > 1e-6:
            raise FgsarError(f"online: GNSS epoch at {t_k:.6f} s has no IMU sample at its time (IMU up to "
                             f"{t_imu[-1]:.6f} s); feed the IMU up to each epoch first")
        spacing = t_k - self.t[-1]
        for what, times, seen, at in (("baro", mission.baro.time_s, "_baro_seen", self.baro_at),
                                      ("sar", mission.sar.time_s, "_sar_seen", self.sar_at)):
            for j in range(getattr(self, seen), times.size):
                if not (t_k - spacing - 1e-9 < times[j] <= t_k + 1e-9):
                    raise FgsarError(f"online: {what} sample at {times[j]:.3f} s is not between the last epoch "
                                     f"and the one at {t_k:.3f} s")
                at.setdefault(k, []).append(j)
            setattr(self, seen, times.size)
        self.m, self.t, self.n, self.t_imu = mission, mission.gnss.time_s, k + 1, t_imu
        self.sar_coll = mission.sar.collections()
        self.idx = np.append(self.idx, i)
        self.seg = np.append(self.seg, int(np.floor((t_k - self.t[0]) / self.opt.bias_segment_s + 1e-9)))

    def _assign_sar(self, times):
        """Map each SAR sample to the epoch k with t_(k-1) < t <= t_k (k = 0: at t_0): its factor
        is linearized at keyframe k-1, the samples placed by the IMU increments in between."""
        out: dict[int, list[int]] = {}
        k = np.searchsorted(self.t, times - 1e-9)
        for j, (kk, tt) in enumerate(zip(k, times)):
            if kk >= self.n:
                raise FgsarError(f"mission: sar record {j} at {tt:.3f} s is after the last GNSS epoch "
                                 f"({self.t[-1]:.3f} s); the graph places SAR samples between keyframes")
            if kk == 0 and tt < self.t[0] - 1e-9:
                raise FgsarError(f"mission: sar record {j} at {tt:.3f} s is before the first GNSS epoch")
            out.setdefault(int(kk), []).append(j)
        return out

    def _assign(self, times, what):
        """Map each sample time to its keyframe (the nearest epoch, within half an epoch)."""
        out: dict[int, list[int]] = {}
        if times.size == 0:
            return out
        k = np.clip(np.searchsorted(self.t, times), 1, self.n - 1) if self.n > 1 else np.zeros(times.size, int)
        if self.n > 1:
            k = np.where(np.abs(self.t[k - 1] - times) <= np.abs(self.t[k] - times), k - 1, k)
        spacing = np.median(np.diff(self.t)) if self.n > 1 else 1.0
        for j, (kk, tt) in enumerate(zip(k, times)):
            if abs(self.t[kk] - tt) > 0.5 * spacing + 1e-9:
                raise FgsarError(
                    f"mission: {what} record {j} at {tt:.3f} s is more than half an epoch from any GNSS epoch; "
                    f"the graph places {what} measurements at keyframes"
                )
            out.setdefault(int(kk), []).append(j)
        return out

    # ------------------------------------------------------------ helpers
    def _new(self, values, key, x):
        linear.insert_double(values, key, x)

    def _commit(self, values):
        self.values.insert(values)

    # -------------------------------------------------------------- epoch 0
    def first(self, nav0: Nav, pred_sigma_m: float | None = None, prev_sigmas: tuple | None = None):
        """Epoch 0's variables and factors; ``pred_sigma_m`` and ``prev_sigmas`` as :meth:`step`'s
        (None: the alignment's)."""
        if self._next != 0:
            raise RuntimeError("first() must be called once, before step()")
        s, m = self.s, self.m
        graph = gtsam.NonlinearFactorGraph()
        vals = gtsam.Values()
        vals.insert(K.X(0), gtsam.Pose3(gtsam.Rot3(nav0.C_eb), nav0.r_e))
        vals.insert(K.V(0), np.asarray(nav0.v_e, dtype=float))
        vals.insert(K.B(0), gtsam.imuBias.ConstantBias())
        self._new(vals, K.H(0), 0.0)
        for j, tid in enumerate(m.targets.target_id):
            vals.insert(K.T(int(tid)), np.asarray(self.target_init.get(int(tid), m.targets.position_e_m[j]), dtype=float))
        rx = self.rx
        if rx.has_clock:
            self._new(vals, K.C(0), 0.0)
            self._new(vals, K.D(0), 0.0)
            if rx.station_corrected:
                self._new(vals, K.W(0), 0.0)
        self._commit(vals)
        at = self.values
        # The priors are the Mission's alignment (the EKF's initial state and covariance),
        # whatever guess ``nav0`` the values start from.
        al = m.alignment
        lla0 = earth.ecef_to_geodetic(al.position_e_m)
        c_en0 = earth.ned_to_ecef_matrix(lla0[0], lla0[1])
        c_nb0 = c_en0.T @ al.C_eb
        graph.add(gtsam.PriorFactorPose3(K.X(0), gtsam.Pose3(gtsam.Rot3(al.C_eb), al.position_e_m),
                                         gtsam.noiseModel.Gaussian.Covariance(
                                             _pose_prior_cov(c_nb0, al.position_sigma_m, al.attitude_sigma_rad))))
        vcov = c_en0 @ np.diag(al.velocity_sigma_mps**2) @ c_en0.T
        graph.add(gtsam.PriorFactorVector(K.V(0), np.asarray(al.velocity_e_mps, float),
                                          gtsam.noiseModel.Gaussian.Covariance(vcov)))
        # Body-frame accel prior: the bias with what acts as one in level flight (scale factor x g on
        # z, misalignment x g on x, y); these are random constants, so the random walk stays the bias's.
        bias_sig = np.concatenate([level_flight_accel_bias_sigma_mps2(s), np.full(3, s.gyro_bias_sigma_rps)])
        graph.add(gtsam.PriorFactorConstantBias(K.B(0), gtsam.imuBias.ConstantBias(), linear.diagonal(bias_sig)))
        graph.add(linear.prior(K.H(0), [0.0], [s.baro_gm_sigma_m / C_MPS], at))
        for j, tid in enumerate(m.targets.target_id):
            graph.add(gtsam.PriorFactorPoint3(K.T(int(tid)), m.targets.position_e_m[j],
                                              gtsam.noiseModel.Gaussian.Covariance(m.targets.covariance_e_m2[j])))
        if self.opt.height_constraint:
            for j, tid in enumerate(m.targets.target_id):
                got = terrain_height(m.targets, j)
                if got is not None:
                    t0 = m.targets.position_e_m[j]
                    h0, up = target_height(t0)
                    graph.add(sar.height_factor(K.T(int(tid)), t0, up, float(h0), got[0], got[1]))
        if rx.has_clock:
            graph.add(linear.prior(K.C(0), [0.0], [np.sqrt(self.k_clk) * s.clock_bias0_sigma_m / C_MPS], at))
            graph.add(linear.prior(K.D(0), [0.0], [np.sqrt(self.k_clk) * s.clock_drift0_sigma_mps / C_MPS], at))
            if rx.station_corrected:
                graph.add(linear.prior(K.W(0), [0.0], [self.trop_sigma_m], at))
        if pred_sigma_m is None:  # the alignment's position uncertainty
            pred_sigma_m = float(np.linalg.norm(m.alignment.position_sigma_m))
        if rx.has_clock:
            self._clock_jump_m(0, nav0, pred_sigma_m)  # the first median of the jump test's history
        if prev_sigmas is None:
            prev_sigmas = (pred_sigma_m, float(np.linalg.norm(m.alignment.velocity_sigma_mps)))
        self.dd_local = -1
        extra = self._measurements(0, nav0, graph, None, pred_sigma_m)
        if extra.size():
            vals.insert(extra)
        self.sar_local = []
        self._sar(0, nav0, graph, vals, None, prev_sigmas)
        self._next = 1
        return graph, vals

    def step(self, k, nav_prev: Nav, nav_k: Nav | None = None, bias: gtsam.imuBias.ConstantBias | None = None,
             targets: dict | None = None, pred_sigma_m: float | None = None, prev_sigmas: tuple | None = None):
        """Epoch k's variables and factors. ``pred_sigma_m``: the 3-D position sigma (m) of the
        guess ``nav_k`` (or of the prediction from ``nav_prev``), for the gross-error screen
        (None: no screen this epoch); ``prev_sigmas``: the 3-D position (m) and velocity (m/s)
        sigmas of ``nav_prev``, for the SAR screen's test against the prediction (None: not made)."""
        if k != self._next:
            raise RuntimeError(f"step({k}) out of order: expected epoch {self._next}")
        s = self.s
        graph = gtsam.NonlinearFactorGraph()
        vals = gtsam.Values()
        pim = self.preintegrate(k, nav_prev)
        self.guess[k - 1] = nav_prev
        pred = None
        rx = self.rx
        if nav_k is None or rx.carrier:
            pred = pim.predict(gtsam.NavState(gtsam.Rot3(nav_prev.C_eb), nav_prev.r_e, nav_prev.v_e),
                               gtsam.imuBias.ConstantBias() if bias is None else bias)
        if nav_k is None:
            nav_k = Nav(pred.attitude().matrix(), pred.position(), pred.velocity())
        slip_geometry = None
        if rx.carrier:  # the antenna one epoch apart, as the INS moves it (cycle-slip detection)
            lever = s.gps_lever_arm_b_m
            slip_geometry = (nav_prev.r_e + nav_prev.C_eb @ lever,
                                   pred.position() + pred.attitude().matrix() @ lever)
        vals.insert(K.X(k), gtsam.Pose3(gtsam.Rot3(nav_k.C_eb), nav_k.r_e))
        vals.insert(K.V(k), np.asarray(nav_k.v_e, dtype=float))
        new_seg = self.seg[k] != self.seg[k - 1]
        if new_seg:
            vals.insert(K.B(int(self.seg[k])), gtsam.imuBias.ConstantBias() if bias is None else bias)
        self._new(vals, K.H(k), 0.0)
        if rx.has_clock:
            self._new(vals, K.C(k), 0.0)
            self._new(vals, K.D(k), 0.0)
            if rx.station_corrected:
                self._new(vals, K.W(k), 0.0)
        self._commit(vals)
        at = self.values
        dtk = float(self.t[k] - self.t[k - 1])
        if new_seg:
            rw = np.sqrt(np.concatenate([np.full(3, self.acc_rw_psd), np.full(3, self.gyro_rw_psd)])
                         * self.opt.bias_segment_s)
            graph.add(gtsam.BetweenFactorConstantBias(K.B(int(self.seg[k - 1])), K.B(int(self.seg[k])),
                                                      gtsam.imuBias.ConstantBias(), linear.diagonal(rw)))
        self.imu_local = graph.size()
        graph.add(self._imu(k, pim))
        baro_jump_m = 0.0
        if self.baro_at.get(k) and pred_sigma_m is not None and self.opt.gate_sigma is not None:
            if pred is None:  # the batch: the IMU's prediction from k-1, not the guess (an EKF's steps at its updates)
                pred = pim.predict(gtsam.NavState(gtsam.Rot3(nav_prev.C_eb), nav_prev.r_e, nav_prev.v_e),
                                   gtsam.imuBias.ConstantBias() if bias is None else bias)
            nav_pred = Nav(pred.attitude().matrix(), pred.position(), pred.velocity())
            baro_jump_m = self._baro_jump(k, nav_k, nav_pred, nav_prev, pred_sigma_m)
        graph.add(linear.gauss_markov(K.H(k - 1), K.H(k), dtk, s.baro_gm_tau_s, s.baro_gm_sigma_m / C_MPS, at=at,
                                      step_var=(noise.JUMP_STEP_SIGMAS * baro_jump_m / C_MPS) ** 2))
        if rx.has_clock:
            jump_m = self._clock_jump_m(k, nav_k, pred_sigma_m)  # a step the clock factor lets through
            for f in linear.clock(K.C(k - 1), K.D(k - 1), K.C(k), K.D(k), dtk, self.k_clk * s.clock_bias_psd_m2ps / C_MPS**2,
                                  self.k_clk * s.clock_drift_psd_m2ps3 / C_MPS**2, at,
                                  bias_step_var=self.k_clk * (CLOCK_JUMP_SIGMAS * jump_m / C_MPS) ** 2):
                graph.add(f)
            if rx.station_corrected:
                graph.add(linear.gauss_markov(K.W(k - 1), K.W(k), dtk, s.tropo_tau_s, self.trop_sigma_m, at=at))
        self.dd_local = -1
        new_vals = self._measurements(k, nav_k, graph, slip_geometry, pred_sigma_m, nav_prev)
        if new_vals.size():
            vals.insert(new_vals)
        self.sar_local = []
        self._sar(k, nav_prev, graph, vals, targets, prev_sigmas)
        self.imu_replaced, self.sar_dropped_now = [], []
        if self.imu_watch is not None and prev_sigmas is not None:
            for f in self.imu_watch.observe(k, pim, gtsam.imuBias.ConstantBias() if bias is None else bias, nav_prev,
                                            prev_sigmas[1]):
                if self.imu_watch.needs(f):
                    self.imu_watch.repair(k, f, graph)
        self._next = k + 1
        return graph, vals, nav_k

    def _baro_alt(self, j, k, nav_k: Nav, lla):
        """Baro sample j moved to keyframe k with the guessed vertical speed."""
        alt = self.m.baro.altitude_m[j]
        dt = self.m.baro.time_s[j] - self.t[k]
        if dt != 0.0:
            up = np.array([np.cos(lla[0]) * np.cos(lla[1]), np.cos(lla[0]) * np.sin(lla[1]), np.sin(lla[0])])
            alt = alt - float(up @ nav_k.v_e) * dt
        return alt

    def _baro_screened_out(self, k, alt, lla, pred_sigma_m):
        """The baro screen: against the guessed height and baro error (the error's own sigma: its budget)."""
        s = self.s
        resid = alt - lla[2] - C_MPS * self.values.atDouble(K.H(k))
        sig = np.sqrt(s.baro_noise_sigma_m**2 + s.baro_gm_sigma_m**2 + pred_sigma_m**2)
        return abs(resid) > self.opt.gate_sigma * sig

    def _baro_jump(self, k, nav_k: Nav, nav_pred: Nav, nav_prev: Nav, pred_sigma_m):
        """A step of the baro error at epoch k (m; 0.0 for none), as the range-error jumps
        (``GnssRows._range_jumps``): the baro residual against the IMU's prediction ``nav_pred``
        from ``nav_prev`` (its first sample at k that the screen, against the guess ``nav_k``,
        passes) less the last sample taken (at most two epochs back) against the best estimate of
        its epoch (not the batch's EKF guess at k: its steps at the updates, up to 2 m in height,
        failed the test on clean data), beyond ``gate_sigma`` times the sigma of that difference
        (white noise twice, the Gauss-Markov change over the interval; ``BARO_JUMP_MARGIN`` more,
        a CHOICE from clean data). A first failure holds the sample out (``baro_held``), a second at
        the next epoch of the same size (within the test's reach; one that grows is a prediction
        pulled by an INS fault, taken) confirms a step, let through the baro error's Gauss-Markov
        step from k-1 with ``noise.JUMP_STEP_SIGMAS`` times its size as sigma. Without it a +20 m
        step of the baro (sgps, 600 s) gave batch 6.7 m RMS, iSAM2 8.3 m (clean 2.9)."""
        s, opt = self.s, self.opt
        samples = self.baro_at.get(k, ())
        if opt.gate_sigma is None or pred_sigma_m is None or not np.isfinite(pred_sigma_m) or not samples:
            return 0.0
        lla = earth.ecef_to_geodetic(nav_k.r_e)
        j = next((j for j in samples if not self._baro_screened_out(k, self._baro_alt(j, k, nav_k, lla), lla,
                                                                   pred_sigma_m)), None)
        last = self.baro_taken
        if j is None or last is None or last[0] < k - 2:
            return 0.0
        if last[0] == k - 1:  # the reference: the last sample taken, against the best estimate of its epoch
            lla_p = earth.ecef_to_geodetic(nav_prev.r_e)
            self.baro_ref = (k - 1, self._baro_alt(last[1], k - 1, nav_prev, lla_p) - lla_p[2])
        if self.baro_ref is None or self.baro_ref[0] != last[0]:
            return 0.0
        lla_k = earth.ecef_to_geodetic(nav_pred.r_e)
        d = self._baro_alt(j, k, nav_pred, lla_k) - lla_k[2] - self.baro_ref[1]
        dt = float(self.t[k] - self.t[self.baro_ref[0]])
        sig = np.sqrt(2.0 * s.baro_noise_sigma_m**2 + 2.0 * s.baro_gm_sigma_m**2 * (1.0 - np.exp(-dt / s.baro_gm_tau_s)))
        self.baro_jump_stat = max(self.baro_jump_stat, abs(d) / sig)
        thr = opt.gate_sigma * BARO_JUMP_MARGIN * sig
        pending, self.baro_pending = self.baro_pending, None
        if abs(d) <= thr:
            return 0.0
        if pending is not None and pending[0] >= k - 1:
            if abs(d - pending[1]) <= thr:  # a step holds its size; a growing one is a pulled prediction
                self.baro_jumps.append((k, d))
                return d
            return 0.0
        self.baro_pending = (k, d)
        self.baro_held.add((k, j))
        return 0.0

    def rejected_by_kind(self) -> str:
        """``rejected`` counted by kind, for the Estimate (``"gnss 3, sar 10, imu 1"``), and the
        clock jumps let through."""
        counts = {}
        for r in self.rejected:
            counts[r[1]] = counts.get(r[1], 0) + 1
        counts["clock jumps repaired"] = len(self.clock_jumps)
        counts["range-error jumps"] = len(self.range_jumps)
        counts["range-error jumps by level"] = len(self.range_level_jumps)
        counts["code steps by level"] = len(self.code_steps_given) + len(self.code_steps_out)
        counts["baro jumps"] = len(self.baro_jumps)
        counts["imu samples repaired"] = self.imu_repaired
        return kinds_line(counts)

    # --------------------------------------------------------- measurements
    def _measurements(self, k, nav_k: Nav, graph, slip_geometry, pred_sigma_m=None, nav_prev: Nav | None = None):
        """Baro and GNSS factors of epoch k; returns the values of variables they add.

        ``pred_sigma_m`` (m, 3-D) is the guess's uncertainty for the gross-error screen (None,
        or ``gate_sigma`` None: no screen)."""
        s, opt = self.s, self.opt
        extra = gtsam.Values()
        lla = earth.ecef_to_geodetic(nav_k.r_e)
        screen = opt.gate_sigma is not None and pred_sigma_m is not None and np.isfinite(pred_sigma_m)
        for j in self.baro_at.get(k, ()):
            alt = self._baro_alt(j, k, nav_k, lla)
            if screen and self._baro_screened_out(k, alt, lla, pred_sigma_m):
                self.rejected.append((k, "baro", int(j)))
                continue
            if (k, j) in self.baro_held:  # a first jump failure (``_baro_jump``)
                self.rejected.append((k, "baro", int(j)))
                continue
            self.baro_taken = (k, j)
            graph.add(fbaro.baro_factor(K.X(k), K.H(k), alt, lla[0], s.baro_noise_sigma_m, opt.huber_k))
        r_ant = nav_k.r_e + nav_k.C_eb @ s.gps_lever_arm_b_m
        if self.rx.carrier:
            self._double_differences(k, r_ant, graph, extra, slip_geometry, pred_sigma_m if screen else None)
        else:
            r_prev = None if nav_prev is None else nav_prev.r_e + nav_prev.C_eb @ s.gps_lever_arm_b_m
            self._pseudoranges(k, r_ant, graph, extra, pred_sigma_m if screen else None, r_prev)
        return extra

    # ----------------------------------------------------------- whole graph
    def build_all(self, guesses, sigmas=None, velocity_sigmas=None):
        """Every epoch's factors in one graph, with ``guesses(k) -> Nav`` at each keyframe and
        ``sigmas(k)``, the guess's 3-D position sigma (m) for the gross-error screen (None: the
        screen at epoch 0 only, with the alignment's sigma), and ``velocity_sigmas(k)``, its 3-D
        velocity sigma (m/s), for the SAR screen's test against the prediction (None: not made)."""
        navs = [guesses(k) for k in range(self.n)]
        sig = (lambda k: None) if sigmas is None else sigmas
        prev = (lambda k: None) if sigmas is None or velocity_sigmas is None else (
            lambda k: (sig(k), velocity_sigmas(k)))
        graph, _ = self.first(navs[0], sig(0), prev(0))
        self.sar_index = list(self.sar_local)
        self.dd_index = {0: self.dd_local} if self.dd_local >= 0 else {}
        nav_prev = navs[0]
        self.imu_index = np.full(self.n, -1)
        for k in range(1, self.n):
            nav_k = navs[k]
            self.prepare_block(navs.__getitem__, k)
            g_k, _, _ = self.step(k, nav_prev, nav_k, pred_sigma_m=sig(k), prev_sigmas=prev(k - 1))
            self.imu_index[k] = graph.size() + self.imu_local
            self.sar_index += [graph.size() + i for i in self.sar_local]
            if self.dd_local >= 0:
                self.dd_index[k] = graph.size() + self.dd_local
            graph.push_back(g_k)
            nav_prev = nav_k
        return graph

    def sar_offset(self, values):
        """Largest distance (m) of a target in ``values`` from where its SAR factors were last linearized."""
        return max((float(np.linalg.norm(values.atPoint3(K.T(t)) - p)) for t, p in self.sar_lin_targets.items()),
                   default=0.0)

    def rebuild_due(self, values):
        """Whether the factors linearized at a guess should be built again at ``values``:
        ``(imu, dd)``, the IMU and SAR factors (the solution moved more than ``relin_position_m``,
        ``relin_velocity_mps`` or ``relin_sar_target_m`` from their guesses) and the cpgps
        double-difference rows (an antenna moved more than ``relin_dd_position_m``)."""
        opt = self.opt
        dp, dv = self.guess_offset(values)
        imu = dp > opt.relin_position_m or dv > opt.relin_velocity_mps or self.sar_offset(values) > opt.relin_sar_target_m
        return imu, bool(self.dd_made) and self.dd_offset(values) > opt.relin_dd_position_m

    def guess_offset(self, values):
        """Largest position (m) and velocity (m/s) difference between ``values`` and the guesses
        the IMU factors were compensated with."""
        dp = dv = 0.0
        for k, nav in self.guess.items():
            sol = Nav.from_values(values, k)
            dp = max(dp, float(np.linalg.norm(sol.r_e - nav.r_e)))
            dv = max(dv, float(np.linalg.norm(sol.v_e - nav.v_e)))
        return dp, dv


def build(mission: Mission, init: Estimate, options: GraphOptions = GraphOptions(),
          imu_faults: dict | None = None, code_steps=()) -> MissionGraph:
    """Build the whole-mission graph with initial values from ``init`` (an Estimate at the epochs);
    ``imu_faults``: the IMU intervals to leave out (``GraphBuilder.imu_fault_scale``); ``code_steps``:
    (satellite, onset epoch, step m) to let through (``GraphBuilder.code_steps_due``)."""
    validate_mission(mission)
    if init.time_s.shape != mission.gnss.time_s.shape or np.any(np.abs(init.time_s - mission.gnss.time_s) > 1e-9):
        raise FgsarError("graph: the initial estimate must be given at the mission's GNSS epochs")
    # The targets start at the initial estimate's final answer (the SAR factors are linearized there).
    tinit = {int(t): init.target_position_e_m[-1, j] for j, t in enumerate(init.target_id)} if init.target_id.size else {}
    # The outer relinearization folds the IMU factors: the builder keeps what that needs.
    b = GraphBuilder(mission, options, tinit, complete=True, imu_faults=imu_faults, keep_fold_parts=True,
                     code_steps=code_steps)
    graph = b.build_all(lambda k: Nav(init.C_eb[k], init.position_e_m[k], init.velocity_e_mps[k]),
                        lambda k: float(np.sqrt(np.trace(init.position_cov_n_m2[k]))),
                        lambda k: float(np.sqrt(np.trace(init.velocity_cov_n_m2ps2[k]))))
    return MissionGraph(graph, b.values, b.n, b)
