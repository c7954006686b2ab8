"""Factor-graph estimators: whole-mission batch smoothing, iSAM2 and fixed-lag.

One graph model for all three (see :mod:`factors` for the variables and how
each factor is evaluated), built epoch by epoch by :class:`GraphBuilder`, so
the batch smoother and the online estimators hold the same factors:

- keyframes at the GNSS epochs, joined by ``ImuFactor``s preintegrated from
  the Mission's IMU increments, with the IMU bias constant over segments
  (60 s by default) linked by random-walk factors;
- baro factors and the baro error's Gauss-Markov chain;
- pseudoranges (sgps: raw; dgps: station-corrected) with the receiver clock
  (exact bias-drift transition) and one correlated range error per channel (a
  unit Gauss-Markov process scaled by the channel's error budget, which changes
  with elevation and baseline; restarted when the channel's satellite
  changes), and for dgps
  the station troposphere; cpgps: double-difference carrier phase with one
  float ambiguity per tracking arc (cycles) and double-difference
  pseudorange;
- SAR collections: the samples between two keyframes as one pre-linearized linear factor
  (``factors/sar.py``) on the keyframe before them, the target and the collection's bias vector
  (one per collection); optionally the terrain height at each target;
- priors equal to the EKF's initial covariance (the Mission's alignment and
  sensor spec), so both start from the same information.

Where the estimators differ is only in which guess of the aircraft state the
builder uses to linearize its bookkeeping (Earth-rate and Coriolis
compensation of the IMU increments, gravity, Sagnac terms, elevations):

- ``batch`` takes the EKF solution at the keyframes as initial values (a
  CHOICE: a free-inertial INS drifts by hundreds of metres vertically over
  1,200 s; the EKF is the causal INS with its errors corrected, and the
  smoother's optimum does not depend on where Levenberg-Marquardt starts);
- ``isam2`` and ``fixed_lag`` predict each new keyframe from their own
  estimate of the previous one (nothing from the future, nothing from the
  EKF).

Solutions and covariances come from QR (square-root) eliminations (the batch
smoother's Gauss-Newton, iSAM2 set to QR, the sweep of :func:`marginals`): the
inertial chain is so stiff (relative positions known to 1e-5 m over a second, absolute ones to
metres) that the Cholesky factorization of the information matrix, which
``gtsam.Marginals`` uses, reports an indeterminate system on missions of a few
hundred seconds (measured).

The models are the EKF's (``fgsar.measurements``, tested against the
factors), including its cpgps atmosphere (per-channel single-difference
ionosphere, station troposphere) through tie variables; the one structural
difference is the IMU bias, a random walk held constant over 60 s segments.
:class:`OnlineEstimator` is the same iSAM2 estimator fed live.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gtsam
import numpy as np
from scipy.linalg.lapack import dgeqrf, dtrtri
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from factors import baro as fbaro
from factors import gnss as fgnss
from factors import imu as fimu
from factors import keys as K
from factors import linear, sar
from fgsar import ambiguity, earth
from fgsar.errors import FgsarError
from fgsar.estimate import Estimate
from fgsar.estimators import ekf
from fgsar.measurements import (
    code_sigma_m,
    elevation,
    iono_obliquity,
    level_flight_accel_bias_sigma_mps2,
    maneuver_imu_psd,
    new_arc_ambiguity_sigma_m,
    sar_bias_prior_var,
    sar_bias_rows,
    sar_range,
    sar_range_rate,
    target_height,
    terrain_height,
    tropo_mapping,
)
from fgsar.mission import Mission, validate_mission

C_MPS = fgnss.C_MPS
ZERO_SIGMA = 1e-6  # prior sigma (m) of the per-epoch variables K.Z(k) that fill unused factor slots
#: Fixed-lag: how long (in range-error correlation times) a satellite out of view keeps its range
#: error in the window (a CHOICE: after 3 the correlation is e^-3 = 5 %; with the scenario's 1,800 s
#: every return within a 3,700 s mission links back, as in the EKF and the batch smoother).
FIXED_LAG_HOLD_TAUS = 3.0


@dataclass(frozen=True)
class GraphOptions:
    """Structure of the graph and settings of its solvers."""

    range_bias_states: bool = True
    dd_code: bool = True
    #: IMU bias held constant over segments of this length, linked by random-walk
    #: factors (a CHOICE: a bias per keyframe adds 6 variables per epoch for a
    #: quantity that drifts over an hour. Measured, cpgps, 20 runs of 650 s, seeds 1-20:
    #: 300 s segments left the smoother over-confident (the accelerometer bias drifts by
    #: about 10 ug within 300 s, half a metre of position over 100 s), 60 s cut the
    #: position NEES and error by 10-15 %, 20 s changed nothing more.)
    bias_segment_s: float = 60.0
    #: Horizon (s) over which the IMU scale-factor and misalignment errors act as a bias while the
    #: aircraft manoeuvres: white noise of PSD error^2 x horizon added to the preintegration
    #: (``measurements.maneuver_imu_psd``; a CHOICE, the EKF's ``bias_noise_time_s``).
    maneuver_noise_time_s: float = 40.0
    max_iterations: int = 30
    #: Fixed-lag window (s) (a CHOICE: covers a SAR look's neighbourhood and the
    #: 0.5 s pseudorange correlation many times over).
    lag_s: float = 60.0
    #: iSAM2 relinearization thresholds on the tangent-space delta, by variable type (a CHOICE,
    #: measured on the U-2 mission: the models are nonlinear in attitude, almost linear in
    #: position and velocity (pseudorange curvature 1/(2 x 20,000 km), the IMU factor through
    #: the attitude only) and exactly linear in the clock, baro, range-error, ambiguity and SAR
    #: bias variables; GTSAM's single 0.1 relinearized hundreds of variables every tenth epoch,
    #: p99 update 270 ms, against 16-23 ms with these).
    relin_rotation_rad: float = 0.002
    relin_translation_m: float = 10.0
    relin_velocity_threshold_mps: float = 1.0
    relin_target_m: float = 10.0
    #: iSAM2 wildfire threshold for updating old variables' deltas (a CHOICE: effectively off.
    #: The online answer reads the newest keyframe and bias, which sit in the re-eliminated
    #: top of the tree and are exact; the target is re-eliminated into the root at its
    #: refreshes (``target_every``), and the smoothed answer uses a full back-substitution.
    #: With GTSAM's 0.001 the update of old deltas grew with the mission:
    #: 21 ms an epoch at 555 epochs against 6.5 ms.)
    wildfire: float = 1e6
    #: Online estimators: epochs between refreshes of the target estimate and covariance
    #: (a CHOICE: iSAM2 re-eliminates the targets into the root of the tree at a refresh, at a
    #: cost that grows with the epochs since the last one, not with the mission; always
    #: refreshed at each SAR look, the epoch after it, and the last epoch. Keeping the target
    #: at the root at every epoch made every update 20 times slower, measured; a marginal deep
    #: in the tree instead, as until 2026-12-16, cost 0.6 s at 1,200 epochs and grew.)
    target_every: int = 100
    #: Outer relinearization: the IMU factors' gravity and Earth-rate/Coriolis compensation are
    #: evaluated at a guess of the trajectory; when the solution is farther than these from
    #: the guess, the IMU factors are rebuilt at the solution and the solve repeated (a CHOICE:
    #: 0.25 m moves gravity by 8e-7 m/s^2 and 0.02 m/s the Coriolis term by 3e-6 m/s^2, against
    #: an accelerometer bias sigma of 2.5e-4 m/s^2; measured, the batch and iSAM2 smoothed
    #: solutions then agree to well under a centimetre).
    relin_position_m: float = 0.25
    relin_velocity_mps: float = 0.02
    max_outer: int = 4
    isam2_max_outer: int = 4
    #: Marginal covariances of the aircraft at every epoch (batch, and the final
    #: smoothed iSAM2 solution). Off: NaN covariances, faster.
    covariances: bool = True
    #: cpgps: resolve the integer ambiguities (LAMBDA, ratio test and success rate, partial
    #: fixing) on the float solution and feed the fixed integers back. False: the paper's
    #: float solution.
    fix_ambiguities: bool = False
    #: Sigma (cycles) of the factors that hold a fixed integer combination (a CHOICE: 1e-3
    #: cycles, 0.2 mm, a tenth of the carrier noise: effectively a constraint, yet not so
    #: tight that the QR solvers see a rank-deficient system).
    fixed_ambiguity_sigma_cycles: float = 1e-3
    #: iSAM2 online: epochs between resolution attempts while some tracked double
    #: difference is still float (a CHOICE: 10 s; each attempt costs a joint marginal of
    #: the tracked arcs' ambiguities).
    fix_every: int = 10
    #: Robust pseudorange noise: Huber with this threshold in sigmas, or None for the Gaussian
    #: model of the paper (a CHOICE when used: 3 sigmas leaves the Gaussian core untouched and
    #: bounds what a pseudorange outlier can pull).
    pseudorange_huber_k: float | None = None
    #: cpgps cycle-slip detection threshold (m) on the time-differenced single-difference
    #: carrier phase against the predicted range change; None: off (a CHOICE: about half the L1
    #: wavelength; on slip-free U-2 runs the statistic stays below 0.06 m, measured, and a slip
    #: moves it by at least a wavelength, 0.19 m).
    slip_threshold_m: float | None = 0.1
    #: Use the Mission's terrain height at each target (where it gives one) as a factor on the
    #: target's height (the EKF's ``height_constraint``; on by default, see ``docs/sar.md``).
    height_constraint: bool = True
    #: SAR factors are built again at the solution when the target moved farther than this from
    #: the point they were linearized at (a CHOICE: 1 m moves a 30 km range's gradient by 3e-5).
    relin_sar_target_m: float = 1.0


@dataclass
class Nav:
    """A guess of the aircraft state at a keyframe (ECEF)."""

    C_eb: np.ndarray
    r_e: np.ndarray
    v_e: np.ndarray

    @classmethod
    def from_values(cls, values, k):
        pose = values.atPose3(K.X(k))
        return cls(pose.rotation().matrix(), pose.translation(), values.atVector(K.V(k)))


@dataclass
class MissionGraph:
    graph: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    n_epochs: int
    builder: GraphBuilder = field(repr=False, default=None)


def _skew3(v):
    """Cross-product matrices of (n, 3) vectors, (n, 3, 3)."""
    z = np.zeros(v.shape[0])
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1), np.stack([v[:, 2], z, -v[:, 0]], -1),
                     np.stack([-v[:, 1], v[:, 0], z], -1)], -2)


def _pose_prior_cov(c_nb, pos_sigma_n, att_sigma_n):
    """Pose3 prior covariance (tangent [rot_b, trans_b]) from NED sigmas."""
    c_bn = c_nb.T
    cov = np.zeros((6, 6))
    cov[:3, :3] = c_bn @ np.diag(att_sigma_n**2) @ c_nb
    cov[3:, 3:] = c_bn @ np.diag(pos_sigma_n**2) @ c_nb
    return cov


class GraphBuilder:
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

    def __init__(self, mission: Mission, options: GraphOptions = GraphOptions(), target_init: dict | None = None):
        self.m = mission
        self.opt = options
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
        self.sar_local = []
        self.sar_lin_targets = {}  # target id -> the point its newest SAR factors are linearized at
        self.target_init = {} if target_init is None else dict(target_init)  # id -> initial value
        self._baro_seen = mission.baro.time_s.size  # samples already assigned (streaming, extend())
        self._sar_seen = mission.sar.time_s.size
        # IMU noise.
        self.gyro_rw_psd = 2 * s.gyro_bias_sigma_rps**2 / s.gyro_bias_tau_s
        self.acc_rw_psd = 2 * s.accel_bias_sigma_mps2**2 / s.accel_bias_tau_s
        # GNSS bookkeeping (channel arcs), advanced by the steps in order.
        m = g.sv_id.shape[1]
        self.prev_ids = np.zeros(m, dtype=g.sv_id.dtype)
        # Each satellite's correlated range error is one Gauss-Markov chain across its tracked
        # epochs, through channel changes and gaps (a satellite that comes back brings back its
        # error): satellite id -> (last epoch, channel, budget variance, variable key). A gap
        # longer than ``link_horizon_s`` starts the chain again (the fixed-lag smoother holds a
        # satellite's last variable in its window that long, see ``held_range_errors``).
        self.sat_last = {}
        self.link_horizon_s = np.inf
        self.arc = np.zeros(m, dtype=int)
        self.next_arc = 0
        self.arcs_at = {}  # cpgps: epoch -> ambiguity arcs of its double differences
        self.arc_start = {}  # cpgps: arc -> (first epoch, channel)
        self.channels_at = {}  # cpgps: epoch -> channels of arcs_at
        self.slips = []  # cpgps: detected cycle slips (epoch, channel, size in cycles)
        rcv = mission.receiver
        self.k_clk = 2.0 if rcv == "dgps" else 1.0
        if rcv == "dgps":
            self.trop_sigma_m = self._station_trop_sigma()
        self._next = 0
        self.n_final = -1  # the mission's epoch count when known (batch and replay), else -1
        self.imu_local = -1  # index of the IMU factor in the graph returned by the last step()
        self.guess: dict[int, Nav] = {}  # the state guess each IMU factor k+1 was compensated with
        self._prepared: dict = {}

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
    def first(self, nav0: Nav):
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
        rcv = m.receiver
        if rcv in ("sgps", "dgps"):
            self._new(vals, K.C(0), 0.0)
            self._new(vals, K.D(0), 0.0)
            if rcv == "dgps":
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
        if rcv in ("sgps", "dgps"):
            graph.add(linear.prior(K.C(0), [0.0], [np.sqrt(self.k_clk) * s.clock_bias0_sigma_m / C_MPS], at))
            graph.add(linear.prior(K.D(0), [0.0], [np.sqrt(self.k_clk) * s.clock_drift0_sigma_mps / C_MPS], at))
            if rcv == "dgps":
                graph.add(linear.prior(K.W(0), [0.0], [self.trop_sigma_m], at))
        extra = self._measurements(0, nav0, graph)
        if extra.size():
            vals.insert(extra)
        self.sar_local = []
        self._sar(0, nav0, graph, vals)
        self._next = 1
        return graph, vals

    # --------------------------------------------------------------- epochs
    def _compensate(self, ks, C_prev, r_prev, v_prev):
        """Earth-frame increments of the intervals ending at keyframes ``ks`` (vectorized).

        ``C_prev, r_prev, v_prev`` (len(ks), ...) are the guesses at the intervals' starts.
        Returns, per interval, (dtheta_e, dv_e, dt, gravity_e, accel and gyro manoeuvre PSDs).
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
        return list(zip(np.split(dth_e, cuts), np.split(dv_c, cuts), np.split(dt, cuts), g_e, acc, gyr))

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
            dth_e, dv_c, dt, g_e, acc, gyr = hit[1]
        else:
            dth_e, dv_c, dt, g_e, acc, gyr = self._compensate([k], nav_prev.C_eb[None], nav_prev.r_e[None],
                                                              nav_prev.v_e[None])[0]
        p = fimu.plain_params(g_e, s.gyro_arw_rad_per_rts, s.accel_vrw_mps_per_rts, gyro_extra_psd=gyr,
                              accel_extra_psd=acc)
        return fimu.preintegrate(p, dth_e, dv_c, dt)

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

    def step(self, k, nav_prev: Nav, nav_k: Nav | None = None, bias: gtsam.imuBias.ConstantBias | None = None,
             targets: dict | None = None):
        if k != self._next:
            raise RuntimeError(f"step({k}) out of order: expected epoch {self._next}")
        s, m = self.s, self.m
        graph = gtsam.NonlinearFactorGraph()
        vals = gtsam.Values()
        pim = self.preintegrate(k, nav_prev)
        self.guess[k - 1] = nav_prev
        pred = None
        if nav_k is None or m.receiver == "cpgps":
            pred = pim.predict(gtsam.NavState(gtsam.Rot3(nav_prev.C_eb), nav_prev.r_e, nav_prev.v_e),
                               gtsam.imuBias.ConstantBias() if bias is None else bias)
        if nav_k is None:
            nav_k = Nav(pred.attitude().matrix(), pred.position(), pred.velocity())
        if m.receiver == "cpgps":  # the antenna one epoch apart, as the INS moves it (cycle-slip detection)
            lever = s.gps_lever_arm_b_m
            self._slip_geometry = (nav_prev.r_e + nav_prev.C_eb @ lever,
                                   pred.position() + pred.attitude().matrix() @ lever)
        vals.insert(K.X(k), gtsam.Pose3(gtsam.Rot3(nav_k.C_eb), nav_k.r_e))
        vals.insert(K.V(k), np.asarray(nav_k.v_e, dtype=float))
        new_seg = self.seg[k] != self.seg[k - 1]
        if new_seg:
            vals.insert(K.B(int(self.seg[k])), gtsam.imuBias.ConstantBias() if bias is None else bias)
        self._new(vals, K.H(k), 0.0)
        rcv = m.receiver
        if rcv in ("sgps", "dgps"):
            self._new(vals, K.C(k), 0.0)
            self._new(vals, K.D(k), 0.0)
            if rcv == "dgps":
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
        graph.add(linear.gauss_markov(K.H(k - 1), K.H(k), dtk, s.baro_gm_tau_s, s.baro_gm_sigma_m / C_MPS, at=at))
        if rcv in ("sgps", "dgps"):
            for f in linear.clock(K.C(k - 1), K.D(k - 1), K.C(k), K.D(k), dtk, self.k_clk * s.clock_bias_psd_m2ps / C_MPS**2,
                                  self.k_clk * s.clock_drift_psd_m2ps3 / C_MPS**2, at):
                graph.add(f)
            if rcv == "dgps":
                graph.add(linear.gauss_markov(K.W(k - 1), K.W(k), dtk, s.tropo_tau_s, self.trop_sigma_m, at=at))
        new_vals = self._measurements(k, nav_k, graph)
        if new_vals.size():
            vals.insert(new_vals)
        self.sar_local = []
        self._sar(k, nav_prev, graph, vals, targets)
        self._next = k + 1
        return graph, vals, nav_k

    # --------------------------------------------------------- measurements
    def _measurements(self, k, nav_k: Nav, graph):
        """Baro, GNSS and SAR factors of epoch k; returns the values of variables they add."""
        m, s = self.m, self.s
        extra = gtsam.Values()
        lla = earth.ecef_to_geodetic(nav_k.r_e)
        for j in self.baro_at.get(k, ()):
            alt = m.baro.altitude_m[j]
            dt = m.baro.time_s[j] - self.t[k]
            if dt != 0.0:  # move the sample to the keyframe with the guessed vertical speed
                up = np.array([np.cos(lla[0]) * np.cos(lla[1]), np.cos(lla[0]) * np.sin(lla[1]), np.sin(lla[0])])
                alt = alt - float(up @ nav_k.v_e) * dt
            graph.add(fbaro.baro_factor(K.X(k), K.H(k), alt, lla[0], s.baro_noise_sigma_m))
        r_ant = nav_k.r_e + nav_k.C_eb @ s.gps_lever_arm_b_m
        if m.receiver in ("sgps", "dgps"):
            self._pseudoranges(k, r_ant, graph, extra)
        else:
            self._double_differences(k, r_ant, graph, extra)
        return extra

    def _sar(self, k, nav_prev, graph, vals, targets=None):
        """The SAR factors of the samples assigned to epoch k (one per collection present),
        linearized at ``nav_prev`` (keyframe k-1; k = 0: keyframe 0), the targets' values (or
        ``targets``: id -> ECEF guess) and the collections' bias values."""
        js = self.sar_at.get(k)
        if not js:
            return
        js = np.asarray(js)
        new = gtsam.Values()
        for c in np.unique(self.sar_coll[js]):
            c = int(c)
            if c not in self.sar_started:
                sig = np.sqrt(sar_bias_prior_var(self.s, 0.0, 0.0, True))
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
            f = self.sar_factor(k, int(c), sel, nav_prev, np.asarray(t_lin), self.values.atVector(K.S(int(c))))
            self.sar_local.append(graph.size())
            self.sar_blocks.append((k, int(c), sel))
            graph.add(f)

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
        w_x = _skew3(earth.OMEGA_IE_E[None])[0]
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
        sig = np.broadcast_to([s.sar_range_sigma_m, s.sar_range_rate_sigma_mps], (n, 2))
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
            dth_e, dv_c, dt, g_e, _, _ = self._compensate([k], C0[None], r0[None], v0[None])[0]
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
        J_rw = -np.einsum("ij,njk->nik", C0, _skew3(l_b + sf_r @ C0))
        J_vw = -np.einsum("ij,njk->nik", C0, _skew3(wl_b + sf_v @ C0))
        return r_a, v_a, J_rw, J_vw, tau

    def sar_factors_at(self, values):
        """Every SAR factor built again at the solution in ``values``: yields (block number, factor)."""
        for i, (k, c, js) in enumerate(self.sar_blocks):
            tid = int(self.m.sar.target_id[js[0]])
            nav = Nav.from_values(values, max(k - 1, 0))
            t_lin = np.asarray(values.atPoint3(K.T(tid)))
            self.sar_lin_targets[tid] = t_lin
            yield i, self.sar_factor(k, c, js, nav, t_lin, values.atVector(K.S(c)))

    def _channel_sigma2(self, r_ant, k):
        """Per-channel correlated range-error variance (the EKF's budget) at epoch k."""
        s = self.s
        g = self.m.gnss
        rcv = self.m.receiver
        sv = g.rover.sv_position_e_m[k]
        el = elevation(r_ant[None], sv[None])[0]
        h_r = earth.ecef_to_geodetic(r_ant)[2]
        f_r = iono_obliquity(el, h_r)
        trop_r = s.tropo_zenith_sigma_m * np.exp(-max(h_r, 0) / s.tropo_scale_height_m) * tropo_mapping(np.maximum(el, 0.05))
        if rcv == "sgps":
            return s.sv_clock_sigma_m**2 + s.ephemeris_sigma_m**2 + (f_r * s.iono_zenith_sigma_m) ** 2 + trop_r**2
        el_b = elevation(g.base_position_e_m[None], g.base.sv_position_e_m[k][None])[0]
        h_b = earth.ecef_to_geodetic(g.base_position_e_m)[2]
        f_b = iono_obliquity(el_b, h_b)
        d = np.linalg.norm(r_ant - g.base_position_e_m)
        return ((f_r - f_b) * s.iono_zenith_sigma_m) ** 2 + (f_b * s.iono_gradient_sigma * d) ** 2 + trop_r**2

    def _range_error_link(self, k, j, key, sig2, graph, at):
        """The factor of channel j's range-error variable at epoch k: a prior at the satellite's
        budget when it is new, else the scaled Gauss-Markov step from its last variable."""
        sat = int(self.m.gnss.sv_id[k, j])
        last = self.sat_last.get(sat)
        sigma = float(np.sqrt(sig2))
        if last is None or self.t[k] - self.t[last[0]] > self.link_horizon_s:
            graph.add(linear.prior(key(k, j), [0.0], [sigma], at))
        else:
            kl, _jl, sig2_last, key_last = last
            graph.add(linear.gauss_markov(key_last, key(k, j), self.t[k] - self.t[kl],
                                          self.s.pseudorange_correlation_time_s, sigma, at=at,
                                          scale=float(np.sqrt(sig2 / sig2_last))))
        self.sat_last[sat] = (k, j, float(sig2), key(k, j))

    def held_range_errors(self, k):
        """Keys of the satellites' last range-error variables a chain may still link to after
        epoch k (a satellite out of view for less than ``link_horizon_s``)."""
        return [key for kl, _j, _s2, key in self.sat_last.values() if self.t[k] - self.t[kl] <= self.link_horizon_s]

    def _pseudoranges(self, k, r_ant, graph, extra):
        s, g, opt = self.s, self.m.gnss, self.opt
        rcv = self.m.receiver
        sig_pr = code_sigma_m(s, rcv != "sgps")  # white equivalent of the correlated code noise
        ids = g.sv_id[k]
        used = np.flatnonzero(ids > 0)
        sig2 = self._channel_sigma2(r_ant, k)
        # An unused slot (troposphere for sgps, range error when off) takes a variable held at
        # zero; one per epoch, so no variable links all epochs (which would make every iSAM2
        # update touch the whole tree).
        need_zero = rcv == "sgps" or not opt.range_bias_states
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
            if rcv == "dgps":
                pr = pr - (g.base.pseudorange_m[k, j] - np.linalg.norm(g.base.sv_position_e_m[k, j] - g.base_position_e_m))
                el_b = elevation(g.base_position_e_m[None], g.base.sv_position_e_m[k, j][None, None])[0, 0]
                mapping = -float(tropo_mapping(max(el_b, 0.05)))
            rb_key = K.Z(k)
            if opt.range_bias_states:
                rb_key = K.R(k, j)
                self._range_error_link(k, j, K.R, sig2[j], graph, at)
            trop_key = K.W(k) if rcv == "dgps" else K.Z(k)
            graph.add(fgnss.pseudorange(K.X(k), K.C(k), rb_key, trop_key, pr, sv, s.gps_lever_arm_b_m, mapping, sig_pr, r_ant,
                                        opt.pseudorange_huber_k))
        self.prev_ids = ids.copy()

    def _double_differences(self, k, r_ant, graph, extra):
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
        ``N_a`` stays one constant float ambiguity per tracking arc.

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
        sig_phase = np.sqrt(2.0) * s.carrier_phase_sigma_m  # single difference: rover and station phases
        sig_code = code_sigma_m(s, True)  # single difference, white equivalent of the correlated code noise
        tie_m = 1e-4
        ids = g.sv_id[k]
        used = np.flatnonzero(ids > 0)
        atm = opt.range_bias_states
        new_arcs = []
        slipped = self._cycle_slips(k, r_ant, ids)

        def arc_value(j):  # channel j's arc ambiguity (cycles): new this epoch, or from before
            key = K.N(int(self.arc[j]))
            return float((extra if extra.exists(key) else self.values).atDouble(key))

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
                new_arcs.append((int(self.arc[j]), sd_cmc / lam))
            if atm:
                self._new(extra, K.I(k, j), 0.0)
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
        if atm:
            el_b = elevation(base[None], g.base.sv_position_e_m[k][None])[0]
            m_trop = -tropo_mapping(np.maximum(el_b, 0.05))  # d(SD measurement)/d(station zenith), as the EKF
            sig2 = self._channel_sigma2(r_ant, k)
            if k == 0:
                graph.add(linear.prior(K.W(0), [0.0], [self._station_trop_sigma()], at))
            else:
                graph.add(linear.gauss_markov(K.W(k - 1), K.W(k), self.t[k] - self.t[k - 1], s.tropo_tau_s,
                                              self._station_trop_sigma(), at=at))
            for j in used:
                self._range_error_link(k, j, K.I, sig2[j], graph, at)
                mj = float(m_trop[j])
                tie_phase, tie_code = (sig_phase, sig_code) if j == ref else (tie_m, tie_m)
                graph.add(linear.four_key_factor([(K.M(k, j), lam), (K.N(int(self.arc[j])), -lam), (K.I(k, j), 1.0),
                                                  (K.W(k), -mj)], 0.0, tie_phase, at))
                graph.add(linear.linear_factor([(K.G(k, j), [[1.0]], 1), (K.I(k, j), [[-1.0]], 1), (K.W(k), [[-mj]], 1)],
                                               [0.0], [tie_code], at))
        elif ref >= 0:
            graph.add(linear.linear_factor([(K.M(k, ref), [[lam]], 1), (K.N(int(self.arc[ref])), [[-lam]], 1)],
                                           [0.0], [sig_phase], at))
            if opt.dd_code:
                graph.add(linear.prior(K.G(k, ref), [0.0], [sig_code], at))
                graph.add(linear.prior(K.Z(k), [0.0], [ZERO_SIGMA], at))
        if used.size >= 2:
            self.arcs_at[k] = tuple(int(self.arc[j]) for j in used)
            self.channels_at[k] = tuple(int(j) for j in used)
            for j in used:
                if j == ref:
                    continue
                args = (
                    g.rover.sv_position_e_m[k, ref], g.rover.sv_position_e_m[k, j],
                    g.base.sv_position_e_m[k, ref], g.base.sv_position_e_m[k, j], base,
                )
                amb = (K.M(k, ref), K.M(k, j)) if atm else (K.M(k, ref), K.N(int(self.arc[j])))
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
                                                          opt.pseudorange_huber_k))
        self.prev_ids = ids.copy()

    def _cycle_slips(self, k, r_ant, ids):
        """Channels whose carrier phase jumped since the previous epoch (cpgps).

        The test statistic of channel j is the epoch-to-epoch change of its
        single-difference carrier phase minus the change of its single-difference range
        over the antenna motion the INS predicts from the previous keyframe's guess (the
        previous estimate online, the initial trajectory in batch), less the median over
        the continuing channels (which removes the receivers' clock drift difference). A
        slip of one cycle moves it by a wavelength; carrier noise and the prediction error
        over one epoch by a few centimetres at most.
        Channels beyond ``options.slip_threshold_m`` restart their ambiguity arc.
        """
        g = self.m.gnss
        prev = getattr(self, "_prev_phase", None)
        lam = self.s.wavelength_m
        sd_phase = g.rover.carrier_phase_m[k] - g.base.carrier_phase_m[k]
        self._prev_phase = (k, ids.copy(), sd_phase)
        if prev is None or prev[0] != k - 1 or self.opt.slip_threshold_m is None:
            return set()
        _, ids0, phase0 = prev
        cont = np.flatnonzero((ids > 0) & (ids == ids0))
        if cont.size < 2:
            return set()
        r0, r1 = self._slip_geometry
        rb = g.base_position_e_m
        sd_range = lambda i, r: (np.linalg.norm(g.rover.sv_position_e_m[i, cont] - r, axis=1)  # noqa: E731
                                 - np.linalg.norm(g.base.sv_position_e_m[i, cont] - rb, axis=1))
        d = (sd_phase[cont] - phase0[cont]) - (sd_range(k, r1) - sd_range(k - 1, r0))
        d = d - np.median(d)
        hit = cont[np.abs(d) > self.opt.slip_threshold_m]
        if cont.size == 2 and hit.size:  # no majority: both restart
            hit = cont
        for j in hit:
            self.slips.append((k, int(j), float(d[list(cont).index(j)] / lam)))
        return set(int(j) for j in hit)

    def _station_trop_sigma(self):
        h_b = earth.ecef_to_geodetic(self.m.gnss.base_position_e_m)[2]
        return self.s.tropo_zenith_sigma_m * np.exp(-max(h_b, 0.0) / self.s.tropo_scale_height_m)

    # ----------------------------------------------------------- whole graph
    def build_all(self, guesses):
        """Every epoch's factors in one graph, with ``guesses(k) -> Nav`` at each keyframe."""
        navs = [guesses(k) for k in range(self.n)]
        self.prepare(navs.__getitem__)
        graph, _ = self.first(navs[0])
        self.sar_index = list(self.sar_local)
        nav_prev = navs[0]
        self.imu_index = np.full(self.n, -1)
        for k in range(1, self.n):
            nav_k = navs[k]
            g_k, _, _ = self.step(k, nav_prev, nav_k)
            self.imu_index[k] = graph.size() + self.imu_local
            self.sar_index += [graph.size() + i for i in self.sar_local]
            graph.push_back(g_k)
            nav_prev = nav_k
        return graph

    def sar_offset(self, values):
        """Largest distance (m) of a target in ``values`` from where its SAR factors were last linearized."""
        return max((float(np.linalg.norm(values.atPoint3(K.T(t)) - p)) for t, p in self.sar_lin_targets.items()),
                   default=0.0)

    def guess_offset(self, values):
        """Largest position (m) and velocity (m/s) difference between ``values`` and the guesses
        the IMU factors were compensated with."""
        dp = dv = 0.0
        for k, nav in self.guess.items():
            sol = Nav.from_values(values, k)
            dp = max(dp, float(np.linalg.norm(sol.r_e - nav.r_e)))
            dv = max(dv, float(np.linalg.norm(sol.v_e - nav.v_e)))
        return dp, dv


def build(mission: Mission, init: Estimate, options: GraphOptions = GraphOptions()) -> MissionGraph:
    """Build the whole-mission graph with initial values from ``init`` (an Estimate at the epochs)."""
    validate_mission(mission)
    if init.time_s.shape != mission.gnss.time_s.shape or np.any(np.abs(init.time_s - mission.gnss.time_s) > 1e-9):
        raise FgsarError("graph: the initial estimate must be given at the mission's GNSS epochs")
    # The targets start at the initial estimate's final answer (the SAR factors are linearized there).
    tinit = {int(t): init.target_position_e_m[-1, j] for j, t in enumerate(init.target_id)} if init.target_id.size else {}
    b = GraphBuilder(mission, options, tinit)
    graph = b.build_all(lambda k: Nav(init.C_eb[k], init.position_e_m[k], init.velocity_e_mps[k]))
    return MissionGraph(graph, b.values, b.n, b)


# ------------------------------------------------------------------ solving
NO_INFORMATION_SIGMA_M = 1e7  # a prior looser than the Earth carries no information


def check_determined(mission: Mission):
    """Raise, naming the variable, when the graph would have a variable nothing determines.

    Everything the builder adds is tied to a prior or a process model except the targets,
    whose only ties are their prior and their SAR looks; a target with no look and a prior
    looser than ``NO_INFORMATION_SIGMA_M`` would give a meaningless estimate.
    """
    seen = set(int(t) for t in mission.sar.target_id)
    for j, tid in enumerate(mission.targets.target_id):
        sig = np.sqrt(np.max(np.linalg.eigvalsh(mission.targets.covariance_e_m2[j])))
        if int(tid) not in seen and not sig < NO_INFORMATION_SIGMA_M:
            raise FgsarError(
                f"graph: the system is not determined near variable t{int(tid)}: a target needs a SAR look "
                f"(or a prior tighter than {NO_INFORMATION_SIGMA_M:.0e} m) to be estimated"
            )


def _unconstrained_message(err):
    """Translate GTSAM's indeterminate-system error into one naming the variable."""
    text = str(err)
    name = ""
    for line in text.splitlines():
        if "Symbol:" in line:
            name = line.split("Symbol:")[1].strip(" ).")
    hints = {
        "t": "a target needs a SAR look (or a tighter prior) to be estimated",
        "n": "an ambiguity needs its satellite's double differences on at least one epoch",
        "r": "a range-error variable needs its pseudorange",
        "c": "the clock needs pseudoranges at its epoch",
        "x": "a pose needs IMU factors to its neighbours and GNSS or a prior",
        "v": "a velocity needs IMU factors to its neighbours",
    }
    hint = hints.get(name[:1], "add a measurement or prior that involves it")
    return f"graph: the system is not determined near variable {name or '?'}: {hint}"


def marginals(tree, dims, keys):
    """Marginal covariances of ``keys`` from a Bayes tree (a QR elimination), in one top-down sweep.

    Each clique holds the conditional ``R x_F + S x_S = d`` (unit noise) on its frontal variables
    ``F`` given its separator ``S``. Going down from the root, each clique keeps a square root
    ``G`` of the joint covariance of ``F`` and ``S`` (``G G' = Sigma``),
    ``G = [[R^-1, -R^-1 S V], [0, V]]`` with ``V V' = Sigma_SS``; a child's ``V`` comes from a QR
    of the parent's ``G`` rows of the child's separator (every separator lies in its parent's
    variables). Square roots, not covariances, are propagated: on this stiff chain
    (relative positions known to 1e-5 m, absolute ones to metres, clocks in seconds) a
    covariance recursion loses 1-2 digits per clique (measured: 1e20 m^2 at the leaves of a
    300-epoch tree), while this one agrees with iSAM2's ``marginalCovariance`` to 1e-9
    relative (tested). Cost: one triangular inverse and one QR per clique, about 0.1 ms, where
    ``marginalCovariance`` walks each key's path to the root (1.9 ms a key at 1,200 epochs).
    """
    with threadpool_limits(1, user_api="blas"):  # small matrices: BLAS threads only contend (measured 2x)
        return _marginals(tree, dims, keys)


def _marginals(tree, dims, keys):
    want = set(int(k) for k in keys)
    cliques = {}
    for key in dims:
        c = tree[key]
        f = c.conditional().firstFrontalKey()
        if f not in cliques:
            cliques[f] = c
    parent = {f: (None if c.isRoot() else c.parent().conditional().firstFrontalKey()) for f, c in cliques.items()}
    depth = {}
    for f in cliques:
        path = []
        g = f
        while g is not None and g not in depth:
            path.append(g)
            g = parent[g]
        d = -1 if g is None else depth[g]
        for h in reversed(path):
            d += 1
            depth[h] = d
    children = {}
    for p in parent.values():
        if p is not None:
            children[p] = children.get(p, 0) + 1
    store = {}  # square roots of the cliques whose children are still to come (memory: the frontier)
    out = {}
    upper = {}  # upper-triangle masks by size
    for f in sorted(cliques, key=depth.__getitem__):
        cond = cliques[f].conditional()
        ks = list(cond.keys())
        R, S = cond.R(), cond.S()
        nf, ns = R.shape[0], S.shape[1]
        Ri, info = dtrtri(R, lower=0)
        if info != 0:
            raise FgsarError(f"graph: singular conditional at variable {gtsam.Symbol(f).string()} (no information)")
        offs = {}
        pos = i = 0
        while pos < nf:
            offs[ks[i]] = (pos, pos + dims[ks[i]])
            pos += dims[ks[i]]
            i += 1
        if ns:
            Gp, offp = store[parent[f]]
            rows = []
            for k in ks[i:]:
                rows.extend(range(*offp[k]))
            qr_, _tau, _work, _info = dgeqrf(Gp[rows].T)
            mask = upper.get(ns)
            if mask is None:
                mask = upper[ns] = np.triu(np.ones((ns, ns)))
            V = (qr_[:ns] * mask).T  # Gp[rows] Gp[rows]' = V V'
            G = np.zeros((nf + ns, nf + ns))
            G[:nf, :nf] = Ri
            G[:nf, nf:] = -Ri @ (S @ V)
            G[nf:, nf:] = V
            for k in ks[i:]:
                offs[k] = (pos, pos + dims[k])
                pos += dims[k]
            left = children[parent[f]] = children[parent[f]] - 1
            if left == 0:
                del store[parent[f]]
        else:
            G = Ri
        if children.get(f):
            store[f] = (G, offs)
        for k in ks[:i]:
            if k in want:
                a, b = offs[k]
                out[k] = G[a:b] @ G[a:b].T
    return out


def _covariances(cov, values, n, target_ids, want_aircraft=True):
    """NED covariances of the aircraft at each epoch and ECEF covariances of the targets, from
    ``cov`` (key -> marginal covariance)."""
    Pp = np.full((n, 3, 3), np.nan)
    Pv = np.full((n, 3, 3), np.nan)
    Pa = np.full((n, 3, 3), np.nan)
    if want_aircraft:
        for k in range(n):
            pose = values.atPose3(K.X(k))
            c_eb = pose.rotation().matrix()
            lla = earth.ecef_to_geodetic(pose.translation())
            c_en = earth.ned_to_ecef_matrix(lla[0], lla[1])
            c_nb = c_en.T @ c_eb
            c = cov[K.X(k)]
            Pa[k] = c_nb @ c[:3, :3] @ c_nb.T
            Pp[k] = c_nb @ c[3:, 3:] @ c_nb.T
            Pv[k] = c_en.T @ cov[K.V(k)] @ c_en
    tc = np.stack([cov[K.T(int(t))] for t in target_ids]) if len(target_ids) else np.zeros((0, 3, 3))
    return Pp, Pv, Pa, tc


def _trajectory(values, n):
    poses = [values.atPose3(K.X(k)) for k in range(n)]
    pos = np.array([p.translation() for p in poses])
    att = np.array([p.rotation().matrix() for p in poses])
    vel = np.array([values.atVector(K.V(k)) for k in range(n)])
    return pos, vel, att


def _estimate(mission, name, smoothed, pos, vel, att, covs, tp, tc, elapsed, epoch_times, dim):
    bad = ~np.all(np.isfinite(pos), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise FgsarError(f"{name}: the solution is not finite from epoch {k} ({mission.gnss.time_s[k]:g} s); "
                         "implausible measurements in the input? (--huber bounds what an outlier can pull)")
    Pp, Pv, Pa = covs
    return Estimate(
        estimator=name, receiver=mission.receiver, smoothed=smoothed, time_s=mission.gnss.time_s.copy(),
        position_e_m=pos, velocity_e_mps=vel, C_eb=att, position_cov_n_m2=Pp, velocity_cov_n_m2ps2=Pv,
        attitude_cov_n_rad2=Pa, target_id=np.asarray(mission.targets.target_id, dtype=np.int32), target_position_e_m=tp,
        target_cov_e_m2=tc, innovations_standardized=np.zeros(0), compute_time_s=elapsed,
        epoch_compute_time_s=epoch_times, state_count=int(dim),
    )


def _smoothed_estimate(mission, name, graph, values, n, options, elapsed0, epoch_times, tree=None):
    """Estimate from a converged whole-mission solution, with covariances from a QR
    (square-root) elimination of all its factors (``tree``, or one made here at ``values``),
    by :func:`marginals` (measured: ``gtsam.Marginals`` (Cholesky) reports an indeterminate
    system on this graph; see the module docstring)."""
    t0 = time.perf_counter()
    tids = mission.targets.target_id
    want = [K.T(int(t)) for t in tids]
    if options.covariances:
        want += [K.X(k) for k in range(n)] + [K.V(k) for k in range(n)]
    try:
        if tree is None:
            gfg = graph.linearize(values)
            tree = gfg.eliminateMultifrontal(gtsam.Ordering.ColamdGaussianFactorGraph(gfg), gtsam.EliminateQR)
        cov = marginals(tree, values.dims(), want)
    except RuntimeError as err:
        raise FgsarError(_unconstrained_message(err)) from None
    Pp, Pv, Pa, tc1 = _covariances(cov, values, n, tids, options.covariances)
    pos, vel, att = _trajectory(values, n)
    tp = np.broadcast_to(np.array([values.atPoint3(K.T(int(t))) for t in tids]).reshape(len(tids), 3), (n, len(tids), 3))
    tc = np.broadcast_to(tc1, (n, len(tids), 3, 3))
    elapsed = elapsed0 + time.perf_counter() - t0
    return _estimate(mission, name, 1, pos, vel, att, (Pp, Pv, Pa), tp.copy(), tc.copy(), elapsed, epoch_times,
                     values.dim())


def _gauss_newton(graph, values, max_iterations, ordering=None):
    """Gauss-Newton on the whole graph with multifrontal QR.

    Returns ``(values, tree, iterations)``: the solution and the elimination made at the last
    linearization point, one converged step from ``values`` (its covariances are the
    solution's to the step's size); ``tree`` is None when a step would raise the error
    (the caller falls back to Levenberg-Marquardt from ``values``). Converged: the relative
    error decrease below 1e-8, Levenberg-Marquardt's tolerance here (measured at 1,200 s: both
    take 3 iterations from the EKF's trajectory and agree to 4 um; the time is the QR
    elimination, so undamped steps cost the same, and the last elimination serves the
    covariances).
    """
    if ordering is None:
        ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    err = graph.error(values)
    tree = None
    for it in range(1, max_iterations + 1):
        tree = graph.linearize(values).eliminateMultifrontal(ordering, gtsam.EliminateQR)
        new = values.retract(tree.optimize())
        new_err = graph.error(new)
        if not np.isfinite(new_err) or new_err > err * (1.0 + 1e-8):
            return values, None, it
        if new_err >= err:  # converged to rounding: ``tree`` is linearized at ``values`` itself
            return values, tree, it
        done = err - new_err <= 1e-8 * err
        values, err = new, new_err
        if done:
            break
    return values, tree, it


def _solve_whole(graph, values, options, ordering=None):
    """Gauss-Newton on the whole graph, Levenberg-Marquardt (QR) from where a Gauss-Newton step
    would raise the error; returns ``(values, tree or None, iterations)`` (see :func:`_gauss_newton`;
    ``iterations`` counts the linearizations of both)."""
    try:
        values, tree, iterations = _gauss_newton(graph, values, options.max_iterations, ordering)
        if tree is None:
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(options.max_iterations)
            params.setRelativeErrorTol(1e-8)
            params.setAbsoluteErrorTol(1e-8)
            params.setLinearSolverType("MULTIFRONTAL_QR")  # see the module docstring (stiff inertial chain)
            lm = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
            values = lm.optimize()
            iterations += lm.iterations()
    except RuntimeError as err:
        raise FgsarError(_unconstrained_message(err)) from None
    return values, tree, iterations


def batch(mission: Mission, options: GraphOptions = GraphOptions(), init: Estimate | None = None) -> Estimate:
    """Whole-mission smoothing: Gauss-Newton (QR), Levenberg-Marquardt where a Gauss-Newton step
    would raise the error, with marginal covariances."""
    validate_mission(mission)
    check_determined(mission)
    if init is None:
        init = ekf.run(mission)
    t0 = time.perf_counter()
    mg = build(mission, init, options)
    b = mg.builder
    solve = lambda values, ordering=None: _solve_whole(mg.graph, values, options, ordering)  # noqa: E731
    ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(mg.graph)  # the structure stays while relinearizing
    values, iterations = mg.initial, 0
    for outer in range(options.max_outer + 1):
        values, tree, its = solve(values, ordering)
        iterations += its
        dp, dv = b.guess_offset(values)
        dt = b.sar_offset(values)
        if outer == options.max_outer or (dp <= options.relin_position_m and dv <= options.relin_velocity_mps
                                          and dt <= options.relin_sar_target_m):
            break
        for k, f in b.imu_factors_at(values):
            mg.graph.replace(int(b.imu_index[k]), f)
        for i, f in b.sar_factors_at(values):
            mg.graph.replace(int(b.sar_index[i]), f)
    flags = None
    if options.fix_ambiguities and mission.receiver == "cpgps":
        fixes, flags, _ = resolve_ambiguities(mg.graph, values, b, options)
        if fixes.size():
            mg.graph.push_back(fixes)
            values, tree, its = solve(values)
            iterations += its
    est = _smoothed_estimate(mission, "batch", mg.graph, values, mg.n_epochs, options, time.perf_counter() - t0,
                             np.zeros(mg.n_epochs), tree)
    est.solver_iterations = iterations
    if flags is not None:
        est.ambiguity_fixed, est.ambiguity_dd_cycles = flags, _ambiguity_table(b, flags, values.atDouble)
    return est


class AmbiguityFixer:
    """The integer combinations of single-difference ambiguities held fixed so far.

    Resolution is LAMBDA (:mod:`fgsar.ambiguity`) on the double differences of a set
    of arcs against its first arc (any reference gives the same integer lattice);
    each accepted combination that is not already implied by the fixed ones becomes
    a linear factor on the ``N`` variables with sigma
    ``options.fixed_ambiguity_sigma_cycles``. An epoch counts as fixed when every
    double difference of its arcs is implied by the fixed combinations.
    """

    def __init__(self, options):
        self.sigma = options.fixed_ambiguity_sigma_cycles
        self.rows = {}  # arc -> column
        self.fixed = np.zeros((0, 0))
        self.last = None  # the last Fix

    def _col(self, a):
        if a not in self.rows:
            self.rows[a] = len(self.rows)
            self.fixed = np.hstack([self.fixed, np.zeros((self.fixed.shape[0], 1))])
        return self.rows[a]

    def _dd(self, arcs):
        R = np.zeros((len(arcs) - 1, len(self.rows)))
        for r, a in enumerate(arcs[1:]):
            R[r, self.rows[a]] = 1.0
            R[r, self.rows[arcs[0]]] = -1.0
        return R

    def is_fixed(self, arcs):
        if len(arcs) < 2 or not self.fixed.shape[0] or any(a not in self.rows for a in arcs):
            return False
        R = self._dd(arcs)
        base = np.linalg.matrix_rank(self.fixed)
        return bool(np.linalg.matrix_rank(np.vstack([self.fixed, R])) == base)

    def resolve(self, arcs, n_float, Q, at):
        """LAMBDA on arcs' float SD ambiguities ``n_float`` (cycles), joint covariance ``Q``.

        Returns a graph of the factors for the newly fixed combinations (possibly empty).
        """
        arcs = list(arcs)
        out = gtsam.NonlinearFactorGraph()
        if len(arcs) < 2:
            return out
        for a in arcs:
            self._col(a)
        D = np.hstack([-np.ones((len(arcs) - 1, 1)), np.eye(len(arcs) - 1)])
        fix = ambiguity.resolve(D @ n_float, D @ Q @ D.T)
        self.last = fix
        if not fix.fixed:
            return out
        C = fix.combinations @ D
        rank = np.linalg.matrix_rank(self.fixed) if self.fixed.shape[0] else 0
        for row, z in zip(C, fix.integers):
            full = np.zeros(len(self.rows))
            for i, a in enumerate(arcs):
                full[self.rows[a]] = row[i]
            stacked = np.vstack([self.fixed, full])
            if np.linalg.matrix_rank(stacked) == rank:
                continue  # already implied by the fixed combinations
            self.fixed, rank = stacked, rank + 1
            nz = np.flatnonzero(row)
            out.add(linear.row_factor([(K.N(arcs[i]), float(row[i])) for i in nz], float(z), self.sigma, at))
        return out


def _fixed_dd(builder, k, value, width):
    """Double-difference ambiguities (cycles) of epoch k's channels against its first
    tracked channel, from ``value(key)``; NaN for the reference and untracked channels."""
    out = np.full(width, np.nan)
    arcs, chans = builder.arcs_at[k], builder.channels_at[k]
    ref = value(K.N(arcs[0]))
    for a, j in zip(arcs[1:], chans[1:]):
        out[j] = value(K.N(a)) - ref
    return out


def _ambiguity_table(builder, flags, value):
    """(n, channels) fixed double-difference ambiguities (:func:`_fixed_dd`), NaN rows where float."""
    width = builder.m.gnss.sv_id.shape[1]
    table = np.full((builder.n, width), np.nan)
    for k in np.flatnonzero(flags):
        table[k] = _fixed_dd(builder, k, value, width)
    return table


def _joint_ambiguities(solver, values, arcs):
    """Float SD ambiguities of ``arcs`` (ascending) and their joint marginal covariance."""
    keys = gtsam.KeyVector([K.N(a) for a in arcs])  # ascending keys: the joint marginal's order
    Q = solver.jointMarginalCovariance(keys).fullMatrix()
    return np.array([values.atDouble(K.N(a)) for a in arcs]), Q


def resolve_ambiguities(graph, values, builder, options, fixer=None):
    """LAMBDA on all float ambiguities of a converged whole-mission cpgps solution.

    Returns ``(factors, fixed_per_epoch, fixer)``: a graph of the new fixing factors,
    a bool per epoch (every double difference of the epoch fixed) and the fixer.
    """
    b = builder
    fixer = fixer or AmbiguityFixer(options)
    arcs = sorted({a for t in b.arcs_at.values() for a in t})
    out = gtsam.NonlinearFactorGraph()
    if len(arcs) >= 2:
        isam = gtsam.ISAM2(_isam2_params(options))
        try:
            isam.update(graph, values)
            n_sd, Q = _joint_ambiguities(isam, values, arcs)
        except RuntimeError as err:
            raise FgsarError(_unconstrained_message(err)) from None
        out = fixer.resolve(arcs, n_sd, Q, values)
    flags = np.zeros(b.n, dtype=bool)
    cache = {}
    for k, t in b.arcs_at.items():
        if t not in cache:
            cache[t] = fixer.is_fixed(t)
        flags[k] = cache[t]
    return out, flags, fixer


def _isam2_params(options):
    p = gtsam.ISAM2Params()
    p.setFactorization("QR")  # Cholesky reports an indeterminate system (see the module docstring)
    tm = gtsam.ISAM2ThresholdMap()
    o = options
    tm.insert(("x", np.array([o.relin_rotation_rad] * 3 + [o.relin_translation_m] * 3)))
    tm.insert(("v", np.full(3, o.relin_velocity_threshold_mps)))
    tm.insert(("b", np.array([1e-3] * 3 + [1e-5] * 3)))  # 4 times the accel bias sigma; 2 deg/h
    tm.insert(("t", np.full(3, o.relin_target_m)))
    for c in "cdhwrnzimg":  # linear variables: never relinearized
        tm.insert((c, np.full(1, 1e12)))
    tm.insert(("s", np.full(4, 1e12)))  # SAR collection biases: in pre-linearized factors only
    p.setRelinearizeThreshold(tm)
    p.setOptimizationParams(gtsam.ISAM2GaussNewtonParams(o.wildfire))
    return p


class _Tracker:
    """The online solver: one iSAM2 (or fixed-lag smoother) fed epoch by epoch by a builder."""

    def __init__(self, builder: GraphBuilder, options: GraphOptions, fixed_lag: bool):
        self.b = builder
        self.opt = options
        self.fixed_lag = fixed_lag
        m = builder.m
        self.tids = [int(t) for t in m.targets.target_id]
        al = m.alignment
        self.nav = Nav(al.C_eb, al.position_e_m, al.velocity_e_mps)
        if fixed_lag:
            self.solver = gtsam.IncrementalFixedLagSmoother(options.lag_s, _isam2_params(options))
            # A satellite out of view keeps its last range-error variable in the window (as the
            # EKF keeps its state), so its error comes back with it, for as long as the error is
            # still correlated: FIXED_LAG_HOLD_TAUS correlation times. One variable per
            # satellite at most, so the window stays bounded.
            builder.link_horizon_s = FIXED_LAG_HOLD_TAUS * builder.s.pseudorange_correlation_time_s
        else:
            self.solver = gtsam.ISAM2(_isam2_params(options))
        self.persistent = [K.T(t) for t in self.tids]
        self.imu_index = {}
        self.sar_index = {}  # block number (builder.sar_blocks) -> factor index in the solver
        self.last_target = None
        self.fixer = None
        if options.fix_ambiguities and m.receiver == "cpgps" and not fixed_lag:
            self.fixer = AmbiguityFixer(options)

    def process(self, k):
        """Add epoch k; returns the online answer at k (a dict of arrays, NED covariances)."""
        b, solver = self.b, self.solver
        t0 = time.perf_counter()
        if k == 0:
            graph, vals = b.first(self.nav)
        else:
            bias = solver.calculateEstimateConstantBias(K.B(int(b.seg[k - 1])))
            # SAR factors are linearized at the current target estimate.
            targets = None
            if b.sar_at.get(k) and self.last_target is not None and len(self.last_target[0]):
                targets = {t: self.last_target[0][i] for i, t in enumerate(self.tids)}
            graph, vals, _ = b.step(k, self.nav, None, bias, targets)
        try:
            if self.fixed_lag:
                # Variables that live on (target, SAR biases, the bias segment, the
                # ambiguities of arcs still tracked) are re-stamped so they stay in the window.
                keep = self.persistent + [K.S(c) for c in b.sar_started] + [K.B(int(b.seg[k]))] + b.held_range_errors(k)
                if b.m.receiver == "cpgps":
                    keep += [K.N(int(a)) for a in b.arc[b.prev_ids > 0]]
                stamps = {int(key): float(b.t[k]) for key in list(vals.keys()) + keep}
                solver.update(graph, vals, stamps)
            else:
                # At a target refresh, re-eliminate the targets last, into the root of the tree:
                # the clique of a target sinks by one level an epoch after its last
                # re-elimination, and its marginal and an exact estimate cost that depth (at
                # 1,200 s 0.6 s a refresh, growing with the mission, measured); re-eliminated at
                # each refresh, it is never deeper than the epochs since the last one.
                if k > 0 and self.tids and self._target_fresh(k):
                    res = solver.update(graph, vals, self._targets_to_root(vals))
                else:
                    res = solver.update(graph, vals)
                new_idx = res.getNewFactorsIndices()
                if k > 0:
                    self.imu_index[k] = new_idx[b.imu_local]
                first_block = len(b.sar_blocks) - len(b.sar_local)
                for i, loc in enumerate(b.sar_local):
                    self.sar_index[first_block + i] = new_idx[loc]
        except RuntimeError as err:
            raise FgsarError(_unconstrained_message(err)) from None
        fixed = False
        if self.fixer is not None:
            fixed = self._fix(k)
        pose = solver.calculateEstimatePose3(K.X(k))
        nav = Nav(pose.rotation().matrix(), pose.translation(), solver.calculateEstimateVector(K.V(k)))
        self.nav = nav
        lla = earth.ecef_to_geodetic(nav.r_e)
        c_en = earth.ned_to_ecef_matrix(lla[0], lla[1])
        c_nb = c_en.T @ nav.C_eb
        cov = solver.marginalCovariance(K.X(k))
        out = {
            "time_s": float(b.t[k]), "position_e_m": nav.r_e, "velocity_e_mps": nav.v_e, "C_eb": nav.C_eb,
            "attitude_cov_n_rad2": c_nb @ cov[:3, :3] @ c_nb.T, "position_cov_n_m2": c_nb @ cov[3:, 3:] @ c_nb.T,
            "velocity_cov_n_m2ps2": c_en.T @ solver.marginalCovariance(K.V(k)) @ c_en,
        }
        # The target moves with every epoch's data (through its correlation with the aircraft
        # at the looks); it is refreshed at each look and every ``target_every`` epochs, and
        # carried between. iSAM2 re-eliminated it at the root in this update, so its delta is
        # current (an update re-eliminates the root, and a fix's update after it the root's
        # path); the fixed-lag smoother's tree cannot be told so, and takes a full solve.
        if self._target_fresh(k) and self.tids:
            if self.fixed_lag or k == 0:
                best = (solver.getISAM2() if self.fixed_lag else solver).calculateBestEstimate()
                pos = [best.atPoint3(K.T(t)) for t in self.tids]
            else:
                pos = [solver.calculateEstimatePoint3(K.T(t)) for t in self.tids]
            self.last_target = (np.array(pos), np.array([solver.marginalCovariance(K.T(t)) for t in self.tids]))
        elif not self.tids:
            self.last_target = (np.zeros((0, 3)), np.zeros((0, 3, 3)))
        out["target_position_e_m"], out["target_cov_e_m2"] = self.last_target
        out["ambiguity_fixed"] = fixed
        if self.fixer is not None:
            width = b.m.gnss.sv_id.shape[1]
            out["ambiguity_dd_cycles"] = (_fixed_dd(b, k, solver.calculateEstimateDouble, width) if fixed
                                          else np.full(width, np.nan))
        out["compute_time_s"] = time.perf_counter() - t0
        return out

    def _target_fresh(self, k):
        b = self.b
        return (self.last_target is None or k in b.sar_at or (k - 1) in b.sar_at or k % self.opt.target_every == 0
                or k == b.n_final - 1)

    def _targets_to_root(self, vals):
        """iSAM2 update parameters that re-eliminate the targets after this epoch's new variables
        (constraining all the new factors' variables last instead, as iSAM2's default ordering
        does, ran out of memory on a 300 s mission: measured)."""
        p = gtsam.ISAM2UpdateParams()
        groups = gtsam.KeyGroupMap()
        for key in vals.keys():  # the new variables last...
            groups.insert2(key, 1)
        reelim = gtsam.KeyList()
        for t in self.tids:  # ...but for the targets
            groups.insert2(K.T(t), 2)
            reelim.push_back(K.T(t))
        p.constrainedKeys = groups
        p.extraReelimKeys = reelim
        return p

    def _fix(self, k):
        """Try LAMBDA on the tracked arcs every ``fix_every`` epochs while some are float."""
        arcs = self.b.arcs_at.get(k)
        if not arcs:
            return False
        arcs = sorted(arcs)
        if self.fixer.is_fixed(arcs):
            return True
        if k % self.opt.fix_every:
            return False
        # The tracked arcs' ambiguities sit in the re-eliminated top of the tree (the newest
        # factors involve them), so their deltas are current without a full back-substitution.
        n_sd = np.array([self.solver.calculateEstimateDouble(K.N(a)) for a in arcs])
        Q = self.solver.jointMarginalCovariance(gtsam.KeyVector([K.N(a) for a in arcs])).fullMatrix()
        at = gtsam.Values()  # the fixing rows are linear: any point serves, and a copy of the whole
        for a, x in zip(arcs, n_sd):  # linearization point would cost time growing with the mission
            linear.insert_double(at, K.N(a), x)
        fixes = self.fixer.resolve(arcs, n_sd, Q, at)
        if fixes.size():
            self.solver.update(fixes, gtsam.Values())
        return self.fixer.is_fixed(arcs)


def _online(mission, options, fixed_lag, progress=None):
    validate_mission(mission)
    check_determined(mission)
    t_start = time.perf_counter()
    b = GraphBuilder(mission, options)
    b.n_final = b.n
    n = b.n
    tr = _Tracker(b, options, fixed_lag)
    solver = tr.solver
    snaps = []
    for k in range(n):
        snaps.append(tr.process(k))
        if progress is not None:
            progress(k + 1, n)
    stack = lambda key: np.stack([sn[key] for sn in snaps])  # noqa: E731
    pos, vel, att = stack("position_e_m"), stack("velocity_e_mps"), stack("C_eb")
    Pp, Pv, Pa = stack("position_cov_n_m2"), stack("velocity_cov_n_m2ps2"), stack("attitude_cov_n_rad2")
    tp, tc = stack("target_position_e_m"), stack("target_cov_e_m2")
    times = np.array([sn["compute_time_s"] for sn in snaps])
    imu_index = np.full(n, -1)
    for k, i in tr.imu_index.items():
        imu_index[k] = i
    elapsed = time.perf_counter() - t_start
    name = "fixed-lag" if fixed_lag else "isam2"
    online = _estimate(mission, name, 0, pos, vel, att, (Pp, Pv, Pa), tp, tc, elapsed, times,
                       solver.getLinearizationPoint().dim())
    if tr.fixer is not None:
        online.ambiguity_fixed = np.array([sn["ambiguity_fixed"] for sn in snaps], dtype=bool)
        online.ambiguity_dd_cycles = stack("ambiguity_dd_cycles")
    if fixed_lag:
        return online, None
    # Smoothed: iterate iSAM2 to convergence on the whole graph, covariances by QR.
    t0 = time.perf_counter()
    values = _converge(solver, n, options)
    factors = solver.getFactorsUnsafe()
    graph = gtsam.NonlinearFactorGraph()
    slot = {}
    for i in range(factors.size()):
        if factors.exists(i):
            slot[i] = graph.size()
            graph.add(factors.at(i))
    tree, iterations = None, 0
    whole = lambda values: _solve_whole(graph, values, options)  # noqa: E731  (as the batch smoother)
    for _ in range(options.isam2_max_outer):
        dp, dv = b.guess_offset(values)
        if dp <= options.relin_position_m and dv <= options.relin_velocity_mps and b.sar_offset(values) <= options.relin_sar_target_m:
            break
        for i, f in b.sar_factors_at(values):
            graph.replace(slot[int(tr.sar_index[i])], f)
        # Recompensate the IMU factors at the smoothed trajectory and solve the whole factor
        # set at once: swapping 1,200 factors inside the incremental tree costs 80 s a swap at
        # 600 epochs (measured).
        for k, f in b.imu_factors_at(values):
            graph.replace(slot[int(imu_index[k])], f)
        values, tree, its = whole(values)
        iterations += its
    flags = None
    if tr.fixer is not None:  # what the whole mission fixes beyond the online fixes
        fixes, flags, _ = resolve_ambiguities(graph, values, b, options, tr.fixer)
        if fixes.size():
            graph.push_back(fixes)
            values, tree, its = whole(values)
            iterations += its
    smoothed = _smoothed_estimate(mission, "isam2", graph, values, n, options, elapsed + time.perf_counter() - t0,
                                  times, tree)
    smoothed.solver_iterations = iterations
    if flags is not None:
        smoothed.ambiguity_fixed, smoothed.ambiguity_dd_cycles = flags, _ambiguity_table(b, flags, values.atDouble)
    return online, smoothed


def _converge(solver, n, options):
    """Run iSAM2 updates (relinearizing) until the trajectory moves less than 0.1 mm."""
    values = solver.calculateBestEstimate()
    for _ in range(options.max_iterations):
        solver.update()
        new = solver.calculateBestEstimate()
        moved = max(float(np.linalg.norm(new.atPose3(K.X(k)).translation() - values.atPose3(K.X(k)).translation()))
                    for k in range(n))
        values = new
        if moved < 1e-4:
            break
    return values


def isam2(mission: Mission, options: GraphOptions = GraphOptions(), progress=None):
    """Incremental estimation, epoch by epoch as the data would arrive in flight.

    Returns ``(online, smoothed)``: the estimate available at each epoch (with
    its covariance) and the final whole-mission solution.
    """
    return _online(mission, options, False, progress)


def fixed_lag(mission: Mission, options: GraphOptions = GraphOptions(), progress=None) -> Estimate:
    """Bounded-memory online smoothing over the last ``options.lag_s`` seconds."""
    return _online(mission, options, True, progress)[0]


class _Grow:
    """An append-only array with amortized O(1) appends and O(1) views."""

    def __init__(self, tail_shape, dtype=float):
        self.a = np.zeros((16, *tail_shape), dtype=dtype)
        self.n = 0

    def extend(self, rows):
        rows = np.asarray(rows, dtype=self.a.dtype).reshape((-1, *self.a.shape[1:]))
        while self.n + rows.shape[0] > self.a.shape[0]:
            self.a = np.concatenate([self.a, np.zeros_like(self.a)])
        self.a[self.n : self.n + rows.shape[0]] = rows
        self.n += rows.shape[0]

    def view(self):
        return self.a[: self.n]


class OnlineEstimator:
    """Live estimation for users who feed data as it arrives (iSAM2, or fixed-lag).

    Feed the IMU, baro and SAR samples up to each GNSS epoch, then the epoch; each
    :meth:`add_gnss` returns the estimate at that epoch with its covariance (the same
    answer :func:`isam2` gives at that epoch when the samples sit at the epochs, tested).
    Times are mission seconds; arrays as in the Mission file (``docs/mission-format.md``).

    ``receiver``, ``spec``, ``alignment``, ``targets``, ``base_position_e_m``: as the Mission's
    fields (the alignment at the first GNSS epoch; the base for dgps/cpgps).
    """

    def __init__(self, receiver, spec, alignment, targets, channels, base_position_e_m=None,
                 options: GraphOptions = GraphOptions(), fixed_lag=False, name="live"):
        if receiver not in ("sgps", "dgps", "cpgps"):
            raise FgsarError(f"online: receiver {receiver!r}; expected sgps, dgps or cpgps")
        if receiver != "sgps" and base_position_e_m is None:
            raise FgsarError(f"online: {receiver} needs the reference station's position (base_position_e_m)")
        self.receiver, self.spec, self.alignment, self.targets = receiver, spec, alignment, targets
        self.base = None if base_position_e_m is None else np.asarray(base_position_e_m, float)
        self.options, self.fixed_lag, self.name = options, fixed_lag, name
        self.m = channels
        self.imu_t = _Grow(())
        self.imu_t.extend([alignment.time_s])
        self.dth, self.dv = _Grow((3,)), _Grow((3,))
        self.baro_t, self.baro_h = _Grow(()), _Grow(())
        self.sar_t, self.sar_id, self.sar_r, self.sar_rr = _Grow(()), _Grow((), np.int64), _Grow(()), _Grow(())
        self.sar_c = _Grow((), np.int64)
        self.g_t, self.g_id = _Grow(()), _Grow((channels,), np.int64)
        self.obs = {side: {"pseudorange_m": _Grow((channels,)), "carrier_phase_m": _Grow((channels,)),
                           "sv_position_e_m": _Grow((channels, 3))} for side in ("rover", "base")}
        self.builder = None
        self.tracker = None
        self.last = None

    def add_imu(self, time_s, dtheta_b_rad, dv_b_mps):
        """IMU increments ending at ``time_s`` (k,), each over the interval since the previous sample."""
        t = np.atleast_1d(np.asarray(time_s, float))
        prev = self.imu_t.view()[-1]
        if not (np.all(np.isfinite(t)) and t[0] > prev and np.all(np.diff(t) > 0)):
            raise FgsarError(f"online: IMU times must increase from {prev:.6f} s")
        d1, d2 = np.asarray(dtheta_b_rad, float).reshape(-1, 3), np.asarray(dv_b_mps, float).reshape(-1, 3)
        if d1.shape[0] != t.size or d2.shape[0] != t.size or not (np.all(np.isfinite(d1)) and np.all(np.isfinite(d2))):
            raise FgsarError("online: IMU increments must be finite, one row (3) per time")
        self.imu_t.extend(t)
        self.dth.extend(d1)
        self.dv.extend(d2)

    def add_baro(self, time_s, altitude_m):
        if not np.isfinite(altitude_m):
            raise FgsarError(f"online: baro altitude at {time_s:.3f} s is not finite")
        self.baro_t.extend([time_s])
        self.baro_h.extend([altitude_m])

    def add_sar(self, time_s, target_id, range_m, range_rate_mps, collection_id=0):
        if int(target_id) not in set(int(x) for x in self.targets.target_id):
            raise FgsarError(f"online: SAR look at {time_s:.3f} s is at target {target_id}, which has no prior")
        self.sar_t.extend([time_s])
        self.sar_id.extend([int(target_id)])
        self.sar_r.extend([range_m])
        self.sar_rr.extend([range_rate_mps])
        self.sar_c.extend([int(collection_id)])

    def add_gnss(self, time_s, sv_id, pseudorange_m, carrier_phase_m, sv_position_e_m,
                 base_pseudorange_m=None, base_carrier_phase_m=None, base_sv_position_e_m=None):
        """One GNSS epoch (channels as in the Mission); returns the estimate at it (a dict)."""
        self.g_t.extend([time_s])
        self.g_id.extend([sv_id])
        for side, vals in (("rover", (pseudorange_m, carrier_phase_m, sv_position_e_m)),
                           ("base", (base_pseudorange_m, base_carrier_phase_m, base_sv_position_e_m))):
            for key, v in zip(("pseudorange_m", "carrier_phase_m", "sv_position_e_m"), vals):
                shape = self.obs[side][key].a.shape[1:]
                self.obs[side][key].extend(np.full(shape, np.nan) if v is None else v)
        mission = self._mission()
        if self.builder is None:  # the samples are checked as they arrive (a Mission's checks need a whole file)
            self.builder = GraphBuilder(mission, self.options)
            self.tracker = _Tracker(self.builder, self.options, self.fixed_lag)
        else:
            self.builder.extend(mission)
        self.last = self.tracker.process(self.builder.n - 1)
        return self.last

    def current(self):
        """The latest estimate (None before the first GNSS epoch)."""
        return self.last

    def _mission(self):
        from fgsar.mission import BaroData, GnssData, ImuData, ReceiverObs, SarData

        obs = {side: ReceiverObs(**{k: g.view() for k, g in d.items()}) for side, d in self.obs.items()}
        return Mission(
            name=self.name, receiver=self.receiver, start_time_utc="",
            imu=ImuData(self.imu_t.view(), self.dth.view(), self.dv.view()),
            baro=BaroData(self.baro_t.view(), self.baro_h.view()),
            gnss=GnssData(self.g_t.view(), self.g_id.view(), obs["rover"], obs["base"] if self.base is not None else None,
                          self.base),
            sar=SarData(self.sar_t.view(), self.sar_id.view(), self.sar_r.view(), self.sar_rr.view(), self.sar_c.view()),
            targets=self.targets, alignment=self.alignment, spec=self.spec,
        )
