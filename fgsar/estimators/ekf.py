"""The classic baseline: the reference study's reduced-order error-state EKF.

Closed-loop (feedback) error-state extended Kalman filter driven by the
Mission's IMU increments through :mod:`fgsar.strapdown`. Navigation error
states are kept in the local-level NED frame, as the paper does (psi-angle
attitude error, ``C_nb_ins = (I - [psi x]) C_nb``, position error ``r_ins -
r_true = C_en dp_n``); after every update they are fed back into the
strapdown solution and reset to zero. The other states are total states.

State vector (the paper's 18 / 18 / 20 states plus the options below):

==========  ====================================================================
INS (11)    dp_n (3), dv_n (3), psi_n (3); baro correlated error (Gauss-Markov);
            vertical-channel aiding state: the down specific-force error
            (Gauss-Markov with the accelerometer-bias sigma and tau; our
            reading of the paper's second barometric state, a CHOICE)
IMU bias    optional (``imu_bias_states``): gyro bias (3) and accel bias (3),
            Gauss-Markov with the spec's sigma and tau
GPS         sgps / dgps: clock bias and drift (2; for dgps the rover-minus-station
            clock); cpgps: one single-difference float ambiguity per channel (m),
            observed only through double differences against the
            highest satellite, so the receiver clocks drop out
range bias  optional (``range_bias_states``, on by default): one Gauss-Markov
            correlated error per channel, its sigma from the spec's error
            budget at the channel's elevation: the satellite clock, orbit and
            atmosphere for sgps; the rover-minus-station ionosphere for dgps
            and cpgps (delaying the code, advancing the carrier)
station     dgps, cpgps: the reference station's troposphere zenith residual
tropo       (Gauss-Markov), mapped to every channel
SAR         range bias, range-rate bias (2) and the position of each target (3 T),
            ECEF
==========  ====================================================================

Measurements, by the paper's difference technique, through
:mod:`fgsar.measurements`: baro (INS height minus baro altitude), GPS (INS range
plus clock minus pseudorange; for dgps the station-corrected pseudorange; for
cpgps double-difference carrier phase and, beyond the paper's carrier-only
filter (option ``dd_code``, on by default), double-difference pseudorange; the
float ambiguities start from code minus carrier), SAR
range and range rate. Updates use the Joseph form with a Cholesky-factored
innovation covariance; standardized (whitened) innovations are kept.
Innovation gating is available (off by default). The transition matrix and
process noise are discretised with van Loan's method over each propagation
interval.

Filter tuning (process noise standing in for the truth states the filter
omits) is in :class:`EkfOptions`, each default with how it was chosen.

The filter runs a batch of Monte Carlo runs of one scenario and receiver at
once (same epochs and channels, different data): every matrix carries a
leading runs axis.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from fgsar import earth, strapdown
from fgsar.attitude import cross
from fgsar.errors import FgsarError
from fgsar.estimate import Estimate
from fgsar.measurements import (
    code_sigma_m,
    double_difference_matrix,
    elevation,
    iono_obliquity,
    level_flight_accel_bias_sigma_mps2,
    maneuver_imu_psd,
    new_arc_ambiguity_sigma_m,
    pseudorange,
    sar_bias_prior_var,
    sar_bias_rows,
    sar_range,
    sar_range_rate,
    target_height,
    terrain_height,
    tropo_mapping,
)
from fgsar.mission import Mission, validate_mission


@dataclass(frozen=True)
class EkfOptions:
    """Structure and tuning of the EKF.

    Tuning: the filter omits the IMU bias states (unless ``imu_bias_states``)
    and treats their effect as white noise of PSD ``sigma_bias^2 *
    bias_noise_time_s`` on velocity and attitude. ``bias_noise_time_s`` = 40 s
    is a CHOICE: the error-growth horizon over which a bias acts before the
    GPS updates absorb it into the attitude and velocity estimates. It was
    chosen on tuning seeds 1000-1011 of the 1,200 s U-2 mission (separate
    from the test seeds): 60 s left the CPGPS velocity error at 0.70-0.75 of
    its filter sigma, 30 s put the SGPS north velocity at 1.22; 40 s lies
    between. (That was before the filter knew the scale-factor and misalignment errors.)
    The same horizon sets the white noise of what acts only in manoeuvres
    (:meth:`_Filter._maneuver_psd`): scale factor and misalignment times the
    specific force beyond level flight's and times the body rate, and, without
    IMU-bias states, the move of a body-frame bias held as an apparent tilt
    when the aircraft turns. In level flight the z scale factor times g acts
    as a vertical-accel bias: the vertical-accel state's sigma includes it.
    The float ambiguities are random constants with a random-walk floor
    ``ambiguity_psd_m2ps`` = 1e-6 m^2/s (a CHOICE: a millimetre per
    quarter hour, for what the atmosphere budget of the range-bias states
    misses, such as the elevation change of the mapping functions).
    """

    imu_bias_states: bool = False
    range_bias_states: bool = True
    station_tropo_state: bool = True  # dgps, cpgps
    bias_noise_time_s: float = 40.0
    ambiguity_psd_m2ps: float = 1e-6
    dd_code: bool = True  # cpgps: also use double-difference pseudoranges (the paper uses carrier only)
    gate_sigma: float | None = None  # e.g. 5.0: reject updates whose NIS exceeds the 5-sigma chi-square gate
    #: cpgps cycle-slip detection, as the graph's (GraphOptions.slip_threshold_m): the change of a
    #: channel's single-difference phase against the INS-predicted range change, less the median
    #: over the channels; beyond this (m) the channel's ambiguity state restarts. None: off.
    slip_threshold_m: float | None = 0.1
    #: SAR bias states, per collection (the biases are held over a collection and drawn afresh for
    #: the next, ``fgsar.sensors.sar``): "full", the four random biases of the paper's truth model
    #: (range clock dr_CL, propagation speed dC, Doppler dr_D, frequency dF; exact); "lumped", the
    #: paper's filter: a range bias and a range-rate bias, started at each collection with the
    #: variance of dr_CL + r dC and dr_D + rdot (dC + dF) at its first sample.
    sar_bias: str = "full"
    #: Use the Mission's terrain height at each target (``/targets/terrain_height_m``, where the
    #: Mission gives one) as a pseudo-measurement of the target's height (a DTED-class map). On by
    #: default: the pre-registered design study's rule (``benchmarks/bench_targeting.py``,
    #: ``docs/sar.md``) made it the default.
    height_constraint: bool = True
    #: Without range-error states: the correlated range-error budget's variance, times this, added
    #: to the pseudorange (and double-difference) noise as white noise (None: not added). The
    #: paper's reduced-order filter tuning (``paper_options``).
    white_range_error_scale: float | None = None
    #: Name written to the Estimate.
    name: str = "ekf"


#: The paper's reduced-order filter (Young 1999): 11 INS states, 2 clock states (sgps, dgps) or one
#: float ambiguity per channel (cpgps, carrier only), 5 SAR states (range bias, range-rate bias,
#: target x/y/z): 18 / 18 / 20 with 4 channels and one target. The correlated range errors it has
#: no states for enter as white noise of their budget's variance times this factor, per receiver
#: (a tuning CHOICE, made on tuning seeds 7001-7006 of the U-2 mission cut at 700 s, disjoint
#: from every evaluation seed: grid 1 / 10 / 100, the value whose aircraft position NEES is
#: nearest 3; measured sgps 71.8 / 13.2 / 2.75, dgps 6.86 / 3.26 / 1.22, cpgps 4.42 / 2.44 / 1.46).
PAPER_WHITE_RANGE_ERROR_SCALE = {"sgps": 100.0, "dgps": 10.0, "cpgps": 10.0}


def paper_options(receiver, **overrides) -> EkfOptions:
    """Options of the paper's reduced-order filter (``--estimator ekf-paper``) for ``receiver``."""
    base = dict(range_bias_states=False, station_tropo_state=False, dd_code=False, sar_bias="lumped",
                white_range_error_scale=PAPER_WHITE_RANGE_ERROR_SCALE[receiver], name="ekf-paper")
    base.update(overrides)
    return EkfOptions(**base)


def _skew(v):
    """Batched cross-product matrices, (..., 3) -> (..., 3, 3)."""
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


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


def _collection_slots(time_s, coll):
    """A bias slot for each SAR sample's collection: collections whose time spans overlap get
    different slots (interval colouring, greedy by start); returns (slot per sample, slot count)."""
    if time_s.size == 0:
        return np.zeros(0, dtype=int), 1
    ids = np.unique(coll)
    span = {int(c): (time_s[coll == c].min(), time_s[coll == c].max()) for c in ids}
    free_at, slot_of = [], {}
    for c in sorted(span, key=lambda c: span[c][0]):
        t0, t1 = span[c]
        for i, t_free in enumerate(free_at):
            if t_free < t0:
                slot_of[c], free_at[i] = i, t1
                break
        else:
            slot_of[c] = len(free_at)
            free_at.append(t1)
    return np.array([slot_of[int(c)] for c in coll], dtype=int), max(1, len(free_at))


class _Layout:
    """Indices of the state vector."""

    def __init__(self, receiver, channels, n_targets, imu_bias, range_bias, station_tropo, n_sats, sar_bias=4,
                 sar_slots=1):
        i = 0

        def take(k):
            nonlocal i
            s = slice(i, i + k)
            i += k
            return s

        self.p, self.v, self.psi = take(3), take(3), take(3)
        self.baro = take(1)
        self.fd = take(1)
        self.gb = take(3) if imu_bias else None
        self.ab = take(3) if imu_bias else None
        self.clock = take(2) if receiver != "cpgps" else None
        self.amb = take(channels) if receiver == "cpgps" else None
        # One correlated range-error state per satellite (not per channel): a satellite that
        # leaves the tracked set and comes back brings back the same error.
        self.rbias = take(n_sats) if range_bias else None
        # Station troposphere zenith residual (dgps, cpgps): one state shared by all channels.
        self.trop = take(1) if receiver != "sgps" and station_tropo else None
        # SAR biases: ``sar_bias`` states per slot; a slot serves one collection at a time.
        self.sar_slots = [take(sar_bias) for _ in range(sar_slots)]
        self.sar = self.sar_slots[0]
        self.targets = [take(3) for _ in range(n_targets)]
        self.n = i
        self.n_ins = 11 + (6 if imu_bias else 0)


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

    Returns an :class:`~fgsar.estimate.Estimate` (or a list, for a list input).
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


class _Filter:
    def __init__(self, missions, options):
        self.missions = missions
        self.opt = options
        m0 = missions[0]
        self.R = len(missions)
        self.receiver = m0.receiver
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
        self.sar_coll = m0.sar.collections()
        self.coll_slot, n_slots = _collection_slots(m0.sar.time_s, self.sar_coll)
        self.sar_first = np.zeros(self.sar_coll.size, dtype=bool)  # the first sample of each collection
        self.sar_first[np.unique(self.sar_coll, return_index=True)[1]] = True
        self.L = _Layout(
            self.receiver, self.channels, len(self.target_ids), options.imu_bias_states, rb, options.station_tropo_state,
            self.n_sats, 4 if options.sar_bias == "full" else 2, n_slots,
        )
        # Stacked data (runs first).
        self.dtheta = np.stack([m.imu.dtheta_b_rad for m in missions])
        self.dv = np.stack([m.imu.dv_b_mps for m in missions])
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
            k = 2.0 if self.receiver == "dgps" else 1.0  # rover minus station clock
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
            x, P = self._update(x, P, (z - h)[:, None], H, var[:, None, None])
        return x, P

    # ------------------------------------------------------------ dynamics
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
        F[:, L.v, L.psi] = _skew(f_n)
        F[:, L.v, L.v] = -_skew(2 * w_ie + w_en)
        # d(omega_en)/d(dv): M dv
        M = np.zeros((R, 3, 3))
        M[:, 0, 1] = 1.0 / re
        M[:, 1, 0] = -1.0 / rn
        M[:, 2, 1] = -np.tan(lat) / re
        F[:, L.v, L.v] += _skew(v_n) @ M
        g = earth.normal_gravity(lat, h)
        F[:, L.v.start + 2, L.p.start + 2] = 2.0 * g / earth.A_M
        F[:, L.v.start + 2, L.fd.start] = 1.0
        # d(omega_ie)/dL * dL, dL = dp_N / rn
        dwie = np.stack([-earth.OMEGA_IE_RPS * np.sin(lat), np.zeros(R), -earth.OMEGA_IE_RPS * np.cos(lat)], -1) / rn[:, None]
        F[:, L.v, L.p.start] += 2.0 * cross(v_n, dwie)  # -(2 d omega_ie) x v
        # Attitude error: -omega_in x psi + d(omega_in) - C_nb d(omega_ib)
        F[:, L.psi, L.psi] = -_skew(w_in)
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
            q[:, L.gb] = 2 * s.gyro_bias_sigma_rps**2 / s.gyro_bias_tau_s
            q[:, L.ab] = 2 * self.body_bias2 / s.accel_bias_tau_s  # stationary at the prior
            q[:, L.v] = s.accel_vrw_mps_per_rts**2
            q[:, L.psi] = s.gyro_arw_rad_per_rts**2
        else:
            q[:, L.v] = s.accel_vrw_mps_per_rts**2 + s.accel_bias_sigma_mps2**2 * T
            q[:, L.psi] = s.gyro_arw_rad_per_rts**2 + s.gyro_bias_sigma_rps**2 * T
        qv, qpsi = self._maneuver_psd(c_nb, f_b_mean, w_ib_b_mean, w_in, L.gb is None)
        q[:, L.v] += qv
        q[:, L.psi] += qpsi
        q[:, L.baro] = 2 * s.baro_gm_sigma_m**2 / s.baro_gm_tau_s
        # A stationary Gauss-Markov process at the vertical-accel state's prior sigma (its scale
        # factor part is a random constant in truth: a CHOICE, the bias's correlation time for all).
        q[:, L.fd] = 2 * self.fd_sigma2 / s.accel_bias_tau_s
        if L.clock is not None:
            k = 2.0 if self.receiver == "dgps" else 1.0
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
        acc, gyr = maneuver_imu_psd(self.spec, f_b, w_ib_b, c_bn[:, :, 2], T)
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

    # -------------------------------------------------------------- update
    def _update(self, x, P, y, H, Rm):
        """Joseph-form update of all runs. y (R, k), H (R, k, n), Rm (R, k, k)."""
        S = H @ P @ np.swapaxes(H, -1, -2) + Rm
        Lc = np.linalg.cholesky(S)
        w = np.linalg.solve(Lc, y[..., None])[..., 0]  # whitened innovations
        accept = np.ones(self.R, bool)
        if self.opt.gate_sigma is not None:
            from scipy.stats import chi2, norm

            thr = chi2.ppf(1.0 - 2.0 * norm.sf(self.opt.gate_sigma), df=y.shape[1])
            accept = np.sum(w**2, axis=1) <= thr
        PHt = P @ np.swapaxes(H, -1, -2)
        K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PHt, -1, -2)), -1, -2)  # P H' S^-1
        K[~accept] = 0.0
        x = x + np.einsum("rnk,rk->rn", K, y)
        IKH = np.eye(self.L.n) - K @ H
        # P = (I - K H) P (I - K H)' + K R K'
        P = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ Rm @ np.swapaxes(K, -1, -2)
        P = 0.5 * (P + np.swapaxes(P, -1, -2))
        self.innov.append(np.where(accept[:, None], w, np.nan))
        return x, P

    def _feedback(self, nav, x):
        """Correct the strapdown with the estimated navigation errors and reset them."""
        L = self.L
        lla = earth.ecef_to_geodetic(nav.r_e)
        c_en = earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])
        r_e = nav.r_e - np.einsum("rij,rj->ri", c_en, x[:, L.p])
        v_e = nav.v_e - np.einsum("rij,rj->ri", c_en, x[:, L.v])
        from scipy.spatial.transform import Rotation

        corr_n = Rotation.from_rotvec(x[:, L.psi]).as_matrix()  # C_nb_true = (I + [psi x]) C_nb_ins
        C_eb = c_en @ corr_n @ np.swapaxes(c_en, -1, -2) @ nav.C_eb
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
        Hpsi = -np.einsum("rki,rij->rkj", d_n, _skew(l_n))
        return Hp, Hpsi

    # ---------------------------------------------------------- GNSS model
    def _station_tropo_sigma(self):
        s = self.spec
        h_b = earth.ecef_to_geodetic(self.missions[0].gnss.base_position_e_m)[2]
        return s.tropo_zenith_sigma_m * np.exp(-max(h_b, 0.0) / s.tropo_scale_height_m)

    def _station_tropo_mapping(self, sv_b):
        """d(station-corrected measurement)/d(station zenith tropo) = -m(el_b), (R, m)."""
        r_base = self.missions[0].gnss.base_position_e_m
        el_b = elevation(np.broadcast_to(r_base, (sv_b.shape[0], 3)), sv_b)
        return -tropo_mapping(np.maximum(el_b, 0.05))

    def _rb(self, ids):
        """State index of each channel's satellite range error (empty channels: the first slot)."""
        return self.L.rbias.start + self.sat_slot[np.maximum(ids, 0)]

    def _rbias_sigma2(self, r_ant, sv_r, sv_b, r_base):
        """Prior variance of each channel's correlated pseudorange error (R, m)."""
        s = self.spec
        el = elevation(r_ant, sv_r)
        h_r = earth.ecef_to_geodetic(r_ant)[:, 2]
        f_r = iono_obliquity(el, h_r[:, None])
        trop_r = s.tropo_zenith_sigma_m * np.exp(-np.maximum(h_r, 0) / s.tropo_scale_height_m)[:, None] * tropo_mapping(np.maximum(el, 0.05))
        if self.receiver == "sgps":
            return s.sv_clock_sigma_m**2 + s.ephemeris_sigma_m**2 + (f_r * s.iono_zenith_sigma_m) ** 2 + trop_r**2
        el_b = elevation(np.broadcast_to(r_base, r_ant.shape), sv_b)
        h_b = earth.ecef_to_geodetic(r_base)[2]
        f_b = iono_obliquity(el_b, h_b)
        base_line = np.linalg.norm(r_ant - r_base, axis=-1)[:, None]
        var = ((f_r - f_b) * s.iono_zenith_sigma_m) ** 2 + (f_b * s.iono_gradient_sigma * base_line) ** 2 + trop_r**2
        if self.L.trop is None:  # no station-troposphere state: its variance goes to the channels
            var = var + (self._station_tropo_sigma() * tropo_mapping(np.maximum(el_b, 0.05))) ** 2
        return var

    def _white_range_error(self, r_ant, sv_r, sv_b, r_base, used):
        """Without range-error states: ``white_range_error_scale`` times the budget's variance on the
        used channels' diagonal, (R, u, u); 0 (or None for cpgps) when not asked for."""
        scale = self.opt.white_range_error_scale
        if self.L.rbias is not None or scale is None:
            return 0.0 if self.receiver != "cpgps" else None
        sig2 = self._rbias_sigma2(r_ant, sv_r, sv_b, r_base)[:, used]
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

    def _gnss_update(self, k, nav, x, P):
        L, s, R = self.L, self.spec, self.R
        g0 = self.missions[0].gnss
        ids = g0.sv_id[k]
        used = np.flatnonzero(ids > 0)
        r_ant, l_n, c_en, c_ne = self._antenna(nav, s.gps_lever_arm_b_m)
        sv_r = self.obs["rover", "sv_position_e_m"][:, k]  # (R, m, 3)
        pr_r = self.obs["rover", "pseudorange_m"][:, k]
        if self.receiver == "sgps":
            self._channel_changes(ids, x, P, r_ant, sv_r, None, None)
            y, H = self._pseudorange_rows(x, pr_r, r_ant, sv_r, l_n, c_ne, ids, used)
            Rm = np.broadcast_to(np.eye(used.size) * code_sigma_m(s, False) ** 2, (R, used.size, used.size)).copy()
            Rm = Rm + self._white_range_error(r_ant, sv_r, None, None, used)
            return self._update(x, P, y, H, Rm)
        r_base = g0.base_position_e_m
        sv_b = self.obs["base", "sv_position_e_m"][:, k]
        pr_b = self.obs["base", "pseudorange_m"][:, k]
        geom_b = np.linalg.norm(sv_b - r_base, axis=-1)
        if self.receiver == "dgps":
            self._channel_changes(ids, x, P, r_ant, sv_r, sv_b, r_base)
            corrected = pr_r - (pr_b - geom_b)
            y, H = self._pseudorange_rows(x, corrected, r_ant, sv_r, l_n, c_ne, ids, used)
            if L.trop is not None:
                mt = self._station_tropo_mapping(sv_b)
                y = y - (mt * x[:, L.trop])[:, used]
                H[:, :, L.trop.start] = mt[:, used]
            var = code_sigma_m(s, True) ** 2
            Rm = np.broadcast_to(np.eye(used.size) * var, (R, used.size, used.size)).copy()
            Rm = Rm + self._white_range_error(r_ant, sv_r, sv_b, r_base, used)
            return self._update(x, P, y, H, Rm)
        # cpgps: double differences against the highest satellite of the epoch.
        cp_r = self.obs["rover", "carrier_phase_m"][:, k]
        cp_b = self.obs["base", "carrier_phase_m"][:, k]
        epoch = k  # (k is reused below for the row count)
        cmc = cp_r - cp_b - (pr_r - pr_b)
        slipped = self._cycle_slips(epoch, ids, r_ant, sv_r, sv_b, r_base, cp_r - cp_b)
        self._channel_changes(ids, x, P, r_ant, sv_r, sv_b, r_base, cmc)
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
        _, d = pseudorange(r_ant[:, None, :], sv_r, 0.0)
        sd_geom = (geom_r - geom_b)[:, used]
        Hp1, Hpsi1 = self._H_position(d[:, used], l_n, c_ne)
        Hp, Hpsi = np.einsum("ij,rjk->rik", D, Hp1), np.einsum("ij,rjk->rik", D, Hpsi1)
        iono = x[:, self._rb(ids)[used]] if L.rbias is not None else 0.0
        trop = self._station_tropo_mapping(sv_b)[:, used] * x[:, L.trop] if L.trop is not None else 0.0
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
            mt = self._station_tropo_mapping(sv_b)[:, used]
            H[:, :, L.trop.start] = np.tile(np.einsum("ij,rj->ri", D, mt), (1, k // nd))
        Rm = np.zeros((R, k, k))
        DDt = D @ D.T
        Rm[:, :nd, :nd] = DDt * 2 * s.carrier_phase_sigma_m**2  # rover and station phases
        W = self._white_range_error(r_ant, sv_r, sv_b, r_base, used)
        if W is not None:
            W = np.einsum("ij,rjk,lk->ril", D, W, D)
            Rm[:, :nd, :nd] += W
        if self.opt.dd_code:
            Rm[:, nd:, nd:] = DDt * code_sigma_m(s, True) ** 2
            if W is not None:
                Rm[:, nd:, nd:] += W
            y = np.concatenate([y_phase, y_code], axis=1)
        else:
            y = y_phase
        x, P = self._update(x, P, y, H, Rm)
        # The corrected antenna position (the error state's position part is fed back next).
        self._slip_prev = (epoch, ids.copy(), cp_r - cp_b, r_ant - np.einsum("rij,rj->ri", c_en, x[:, L.p]))
        return x, P

    def _cycle_slips(self, k, ids, r_ant, sv_r, sv_b, r_base, sd_phase):
        """(R, m) bool: channels whose carrier phase jumped since the previous epoch."""
        out = np.zeros(sd_phase.shape, dtype=bool)
        prev = getattr(self, "_slip_prev", None)
        if prev is None or prev[0] != k - 1 or self.opt.slip_threshold_m is None:
            return out
        _, ids0, phase0, r0 = prev
        cont = np.flatnonzero((ids > 0) & (ids == ids0))
        if cont.size < 2:
            return out
        sv_r0 = self.obs["rover", "sv_position_e_m"][:, k - 1]
        sv_b0 = self.obs["base", "sv_position_e_m"][:, k - 1]

        def sd_range(sv_rover, sv_base, r):
            return (np.linalg.norm(sv_rover[:, cont] - r[:, None, :], axis=-1)
                    - np.linalg.norm(sv_base[:, cont] - r_base, axis=-1))

        d = (sd_phase[:, cont] - phase0[:, cont]) - (sd_range(sv_r, sv_b, r_ant) - sd_range(sv_r0, sv_b0, r0))
        d = d - np.median(d, axis=1, keepdims=True)
        hit = np.abs(d) > self.opt.slip_threshold_m
        if cont.size == 2:  # no majority: both restart
            hit |= hit[:, ::-1]
        out[:, cont] = hit
        return out

    def _channel_changes(self, ids, x, P, r_ant, sv_r, sv_b, r_base, code_minus_carrier=None):
        """Per-satellite range errors and per-channel ambiguities at this epoch's channels (in place)."""
        L = self.L
        prev = self.prev_ids
        changed = np.flatnonzero(ids != prev)
        if L.rbias is not None:
            # Each satellite's error is a unit Gauss-Markov process scaled by its budget, which
            # changes with elevation and baseline: a satellite tracked before (at the last epoch
            # or earlier) keeps its state, which with its covariance rows scales with the
            # budget's sigma; a satellite seen for the first time starts from its budget.
            sig2 = self._rbias_sigma2(r_ant, sv_r, sv_b, r_base)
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
        """Prior variance (m^2) of a new arc's ambiguity (``measurements.new_arc_ambiguity_sigma_m``)."""
        return new_arc_ambiguity_sigma_m(self.spec, self.opt.dd_code) ** 2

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
            Rm = np.zeros((R, 2, 2))
            Rm[:, 0, 0] = s.sar_range_sigma_m**2
            Rm[:, 1, 1] = s.sar_range_rate_sigma_mps**2
            x, P = self._update(x, P, y, H, Rm)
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

    # ---------------------------------------------------------------- run
    def run(self):
        L, R, s = self.L, self.R, self.spec
        m0 = self.missions[0]
        self.innov = []
        nav, x, P = self._initial()
        self.slips = []  # cpgps: detected cycle slips (epoch, channel, run)
        self._slip_prev = None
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
        i_prev = 0
        sub = None  # (event index, F, Q, {dt: (Phi, Qd)}) while sub-steps of an interval follow
        for i in order:
            t0 = time.perf_counter()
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
                i_prev = i
            ev = events[i]
            if "baro" in ev:
                kb = ev["baro"]
                z = self.baro_z[:, kb]
                h_ins = earth.ecef_to_geodetic(nav.r_e)[:, 2]
                y = (z - (h_ins + x[:, L.baro.start]))[:, None]
                H = np.zeros((R, 1, L.n))
                H[:, 0, L.p.start + 2] = 1.0  # h_true = h_ins + dp_D
                H[:, 0, L.baro.start] = 1.0
                x, P = self._update(x, P, y, H, np.full((R, 1, 1), s.baro_noise_sigma_m**2))
                # Feed back after every update, so the next one is linearized at the
                # corrected solution with zero navigation error states.
                nav, x = self._feedback(nav, x)
            if "gnss" in ev:
                x, P = self._gnss_update(ev["gnss"], nav, x, P)
            nav, x = self._feedback(nav, x)
            if "sar" in ev:
                nav, x, P = self._sar_update(ev["sar"], nav, x, P)
            if "gnss" in ev:
                k = ev["gnss"]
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
                estimator=self.opt.name + ("-bias" if L.gb is not None else ""),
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
            )
            for r in range(R)
        ]
