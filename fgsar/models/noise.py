"""The measurement and process noise both estimators assume, computed once.

Each noise term that the EKF and the factor graph share is one function here, and the receiver
kinds are one table (:data:`RECEIVERS`) instead of string comparisons in the estimators: the
error budget of a channel's correlated range error (:func:`range_error_var_m2`), the reference
station's troposphere (:func:`station_tropo_sigma_m`, :func:`station_tropo_partial`), the white
code and single-difference carrier noise, the DGPS correction, the cycle-slip test
(:func:`slipped_channels`), the SAR noise and bias priors, the elevation clamp of the mapping
functions, and the IMU terms that stand in for unmodelled errors. The measurement functions
``h(x)`` are in :mod:`fgsar.models.measurements`.

All functions are vectorized over leading axes (the EKF's runs axis; the graph passes one).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from fgsar.errors import FgsarError
from fgsar.models import earth
from fgsar.models.measurements import SAR_SCALE_UNIT, elevation, iono_obliquity, tropo_mapping

#: Floor (rad) of the elevation in the mapping functions of the estimators' noise (a CHOICE:
#: 2.9 deg, below any tracking mask in the scenarios; it only keeps 1/sin(el) finite for a
#: satellite that the estimators' guess of the antenna puts at the horizon).
ELEVATION_FLOOR_RAD = 0.05

#: A jump found in a slowly varying error (one satellite's range error, ``GnssRows._range_jumps``,
#: ``GnssUpdates._range_jump``; the baro's, ``GraphBuilder._baro_jump``, ``Updates._baro_jump``)
#: enters that error as a step of this many times its size as sigma (a CHOICE, as the graph's
#: clock jump: the step then weighs as a tenth of a sigma).
JUMP_STEP_SIGMAS = 10.0


@dataclass(frozen=True)
class Receiver:
    """What a receiver kind measures, as the estimators need it.

    ``differential``: the measurements are differenced with a reference station (dgps: corrected
    pseudoranges; cpgps: single and double differences), so the channel error budget is the
    rover-minus-station residual and the station's troposphere enters. ``carrier``: double-
    difference carrier phase with float ambiguities, the receiver clocks differenced away
    (cpgps); otherwise pseudoranges with a receiver clock. ``clock_scale``: the factor on the
    clock's prior variance and PSDs (dgps: the rover-minus-station clock, two receivers' worth).
    """

    name: str
    differential: bool
    carrier: bool
    clock_scale: float = 1.0

    @property
    def has_clock(self):
        return not self.carrier

    @property
    def station_corrected(self):
        """Pseudoranges corrected by the station's (dgps)."""
        return self.differential and not self.carrier


RECEIVERS = {
    "sgps": Receiver("sgps", differential=False, carrier=False),
    "dgps": Receiver("dgps", differential=True, carrier=False, clock_scale=2.0),
    "cpgps": Receiver("cpgps", differential=True, carrier=True),
}


def receiver(name) -> Receiver:
    """The :class:`Receiver` of a Mission's ``receiver`` string."""
    try:
        return RECEIVERS[name]
    except KeyError:
        raise FgsarError(f"receiver {name!r}: expected one of {', '.join(RECEIVERS)}") from None


def mapping(el_rad):
    """The troposphere mapping function at elevations clamped at :data:`ELEVATION_FLOOR_RAD`."""
    return tropo_mapping(np.maximum(el_rad, ELEVATION_FLOOR_RAD))


@functools.lru_cache(maxsize=16)
def _site_lla(x_m, y_m, z_m):
    """Geodetic coordinates of a fixed site (the reference station), computed once."""
    lla = earth.ecef_to_geodetic(np.array([x_m, y_m, z_m]))
    lla.setflags(write=False)
    return lla


def _site(r_e_m):
    r = np.asarray(r_e_m, float)
    return _site_lla(float(r[0]), float(r[1]), float(r[2]))


def _station_elevation(r_base_e_m, sv_b_e_m):
    """Elevations (rad) of satellites (..., m, 3) seen from the station at ``r_base_e_m`` (3,)."""
    lead = np.shape(sv_b_e_m)[:-2]
    r_base = np.broadcast_to(np.asarray(r_base_e_m, float), lead + (3,))
    return elevation(r_base, sv_b_e_m, np.broadcast_to(_site(r_base_e_m), lead + (3,)))


def station_tropo_sigma_m(spec, r_base_e_m):
    """Sigma (m) of the reference station's zenith troposphere residual (scaled to its height)."""
    h_b = _site(r_base_e_m)[2]
    return spec.tropo_zenith_sigma_m * np.exp(-max(h_b, 0.0) / spec.tropo_scale_height_m)


def station_tropo_partial(r_base_e_m, sv_b_e_m):
    """d(station-corrected or single-difference measurement) / d(station zenith troposphere),
    ``-m(el_b)``, for satellites (..., m, 3) seen from the station."""
    return -mapping(_station_elevation(r_base_e_m, sv_b_e_m))


def range_error_var_m2(spec, rx: Receiver, r_ant_e_m, sv_r_e_m, r_base_e_m=None, sv_b_e_m=None,
                       station_in_channels=False):
    """Variance (m^2) of each channel's correlated range error, (..., m): the error budget.

    sgps: satellite clock, ephemeris, ionosphere (thin-shell obliquity at the antenna height)
    and troposphere. Differential: the rover-minus-station ionosphere (obliquity difference and
    the gradient over the baseline) and the rover's troposphere; ``station_in_channels`` adds
    the station troposphere's mapped variance (for an estimator without a station-troposphere
    state). ``r_ant_e_m`` (..., 3), ``sv_r_e_m`` / ``sv_b_e_m`` (..., m, 3), ``r_base_e_m`` (3,).
    """
    return _budget(spec, rx, r_ant_e_m, sv_r_e_m, r_base_e_m, sv_b_e_m, station_in_channels)[0]


def _budget(spec, rx, r_ant_e_m, sv_r_e_m, r_base_e_m, sv_b_e_m, station_in_channels):
    """:func:`range_error_var_m2` and the station elevations it used (None for sgps)."""
    s = spec
    r_ant = np.asarray(r_ant_e_m, float)
    lla_r = earth.ecef_to_geodetic(r_ant)
    el = elevation(r_ant, sv_r_e_m, lla_r)
    h_r = lla_r[..., 2]
    f_r = iono_obliquity(el, h_r[..., None])
    trop_r = s.tropo_zenith_sigma_m * np.exp(-np.maximum(h_r, 0) / s.tropo_scale_height_m)[..., None] * mapping(el)
    if not rx.differential:
        return s.sv_clock_sigma_m**2 + s.ephemeris_sigma_m**2 + (f_r * s.iono_zenith_sigma_m) ** 2 + trop_r**2, None
    r_base = np.asarray(r_base_e_m, float)
    el_b = _station_elevation(r_base, sv_b_e_m)
    f_b = iono_obliquity(el_b, _site(r_base)[2])
    base_line = np.linalg.norm(r_ant - r_base, axis=-1)[..., None]
    var = ((f_r - f_b) * s.iono_zenith_sigma_m) ** 2 + (f_b * s.iono_gradient_sigma * base_line) ** 2 + trop_r**2
    if station_in_channels:
        var = var + (station_tropo_sigma_m(s, r_base) * mapping(el_b)) ** 2
    return var, el_b


@dataclass(frozen=True)
class GnssNoise:
    """The GNSS noise of one epoch, as both estimators assume it (:func:`gnss_noise`).

    ``code_sigma_m``: white sigma of a pseudorange (sgps), a station-corrected one (dgps) or a
    single-difference one (cpgps); ``phase_sd_sigma_m``: a single-difference carrier phase
    (cpgps, else None); ``range_error_var_m2`` (..., m): each channel's correlated range-error
    budget; ``station_tropo_sigma_m`` and ``station_tropo_partial`` (..., m): the station
    troposphere's sigma and each channel's partial (differential receivers, else None).
    """

    code_sigma_m: float
    phase_sd_sigma_m: float | None
    range_error_var_m2: np.ndarray
    station_tropo_sigma_m: float | None
    station_tropo_partial: np.ndarray | None


def gnss_noise(spec, rx: Receiver, r_ant_e_m, sv_r_e_m, r_base_e_m=None, sv_b_e_m=None, station_in_channels=False):
    """The :class:`GnssNoise` of an epoch: antenna (..., 3), satellites (..., m, 3) seen by the
    rover and (differential) by the station at ``r_base_e_m``."""
    var, el_b = _budget(spec, rx, r_ant_e_m, sv_r_e_m, r_base_e_m, sv_b_e_m, station_in_channels)
    if not rx.differential:
        return GnssNoise(code_sigma_m(spec, False), None, var, None, None)
    return GnssNoise(code_sigma_m(spec, True), sd_phase_sigma_m(spec) if rx.carrier else None, var,
                     float(station_tropo_sigma_m(spec, r_base_e_m)), -mapping(el_b))


def dgps_corrected(pr_rover_m, pr_base_m, sv_b_e_m, r_base_e_m):
    """Station-corrected pseudoranges: the rover's minus the station's range error (its
    pseudorange minus its known geometric range)."""
    return pr_rover_m - (pr_base_m - np.linalg.norm(np.asarray(sv_b_e_m) - r_base_e_m, axis=-1))


def sd_phase_sigma_m(spec):
    """Sigma (m) of a single-difference carrier phase (rover and station phases, independent)."""
    return float(np.sqrt(2.0) * spec.carrier_phase_sigma_m)


def sar_sigmas(spec):
    """White noise sigmas of a SAR sample: (range m, range rate m/s)."""
    return float(spec.sar_range_sigma_m), float(spec.sar_range_rate_sigma_mps)


#: True: a slip test that flags half or more of three or more continuing channels restarts none
#: of them (the prediction it measures against is what is off: an IMU fault moves the predicted
#: antenna on every line of sight at once; the code screen's rule, :func:`minority`). The graph's
#: (the EKF has its own option, ``EkfOptions.slip_majority_restarts_none``). Off: the
#: pre-registered ``benchmarks/probe_slip_majority.py`` missed its rule (a large gain for the full
#: EKF and the batch, mixed for ekf-paper and iSAM2).
SLIP_MAJORITY_RESTARTS_NONE = False


def slipped_channels(d_m, threshold_m, majority_restarts_none=None):
    """Cycle-slip test on the statistic ``d_m`` (..., c) of the continuing channels (the change
    of each single-difference carrier phase against the predicted range change, m): less the
    median over the channels (the receivers' clock drift difference), beyond ``threshold_m``;
    with two channels there is no majority, and both restart; with three or more and
    ``majority_restarts_none`` (None: ``SLIP_MAJORITY_RESTARTS_NONE``, the graph's), a verdict of
    half or more of them is none. Returns ``(hit (..., c) bool, d less its median)``."""
    if majority_restarts_none is None:
        majority_restarts_none = SLIP_MAJORITY_RESTARTS_NONE
    d = np.asarray(d_m, float)
    d = d - np.median(d, axis=-1, keepdims=True)
    hit = np.abs(d) > threshold_m
    if d.shape[-1] == 2:
        hit = hit | hit[..., ::-1]
    elif majority_restarts_none:
        hit = hit & ~slip_majority(hit)[..., None]
    return hit, d


def slip_majority(hit):
    """(...,) bool: a slip verdict ``hit`` (..., c) on half or more of three or more channels
    (the prediction's error rather than slips; :func:`slipped_channels`)."""
    c = hit.shape[-1]
    return (2 * np.count_nonzero(hit, axis=-1) >= c) & (c > 2)


def gross_channels(residual_m, sigma_m, gate_sigma):
    """The graph's gross-error screen of one epoch's code residuals against the predicted
    trajectory (m, (c,)): less their median over the channels (the unknown receiver clock), a
    channel beyond ``gate_sigma`` times its ``sigma_m`` (c,) (measurement, range error and
    prediction together) is a gross error. Fewer than three channels: no majority, no test.
    Returns (c,) bool."""
    d = np.asarray(residual_m, float)
    if d.size < 3:
        return np.zeros(d.shape, bool)
    return np.abs(d - np.median(d)) > gate_sigma * np.asarray(sigma_m, float)


def minority(bad):
    """A screen's verdict ``bad`` (c,) bool, kept only while it leaves out fewer than half of the
    c measurements (a screen tests measurements against each other or against a prediction, so
    a majority failing says the reference is wrong, not the measurements); else none (c,) False."""
    bad = np.asarray(bad, bool)
    return bad if 2 * np.count_nonzero(bad) < bad.size else np.zeros(bad.shape, bool)


def sar_bias_prior_var(spec, rho_m, rhod_mps, full=True):
    """Prior variances of a collection's SAR bias variables (see :func:`sar_bias_rows`), (..., nb).

    ``full``: the paper's four random biases (dC, dF in ppm^2). Lumped: the variance of
    ``dr_CL + rho dC`` and ``dr_D + rhod (dC + dF)`` at the collection's first sample.
    """
    rho, rhod = np.asarray(rho_m, float), np.asarray(rhod_mps, float)
    if full:
        v = np.array([spec.sar_range_bias_sigma_m**2, (spec.sar_propagation_speed_sigma / SAR_SCALE_UNIT) ** 2,
                      spec.sar_range_rate_bias_sigma_mps**2, (spec.sar_frequency_sigma / SAR_SCALE_UNIT) ** 2])
        return np.broadcast_to(v, rho.shape + (4,)).copy()
    return np.stack([spec.sar_range_bias_sigma_m**2 + (rho * spec.sar_propagation_speed_sigma) ** 2,
                     spec.sar_range_rate_bias_sigma_mps**2
                     + rhod**2 * (spec.sar_propagation_speed_sigma**2 + spec.sar_frequency_sigma**2)], -1)


def white_equivalent_sigma(sigma, correlation_time_s, interval_s):
    """Sigma of the white noise equivalent to a first-order Gauss-Markov error sampled every
    ``interval_s``: the one with the same long-run (zero-frequency) variance,
    ``sigma * sqrt((1 + rho) / (1 - rho))`` with ``rho = exp(-interval / tau)``.

    An estimator that models a correlated error as white over-trusts the average of its
    samples by ``(1 + rho) / (1 - rho)``; the position solution of an INS-aided filter or
    smoother is such an average (the inertial chain ties the epochs together). For the code
    loop of the U-2 scenario (0.5 s at 1 Hz) the factor is 1.15 in sigma.
    """
    if correlation_time_s <= 0.0:
        return float(sigma)
    rho = np.exp(-interval_s / correlation_time_s)
    return float(sigma * np.sqrt((1.0 + rho) / (1.0 - rho)))


#: Prior sigma (m) of a tracking arc's single-difference ambiguity (cpgps) when double-difference
#: code measurements carry the code information: a gauge for the part no double difference sees
#: (a CHOICE, 100 times a single-difference code sigma: information-free, well inside the
#: solvers' range). A prior at the arc's first code-minus-carrier with one epoch's code sigma
#: would count that epoch's code twice and take its ionosphere (code minus carrier is 2 I off)
#: as independent of the ionosphere states. Used by the EKF and the graph.
AMBIGUITY_GAUGE_SIGMA_M = 100.0


def new_arc_ambiguity_sigma_m(spec, dd_code):
    """Prior sigma (m) of a new tracking arc's single-difference ambiguity, started at the arc's
    code minus carrier: the gauge when double-difference code measurements carry the code
    (``dd_code``), else one epoch's single-difference code sigma (the carrier-only filter's only
    code information)."""
    if dd_code:
        return AMBIGUITY_GAUGE_SIGMA_M
    return float(np.hypot(spec.pseudorange_sigma_m, spec.base_pseudorange_sigma_m))


def code_sigma_m(spec, differential):
    """Per-epoch sigma (m) of the pseudorange noise an estimator should assume (white equivalent
    of the rover code noise; with the station's white code noise when ``differential``)."""
    rover = white_equivalent_sigma(spec.pseudorange_sigma_m, spec.pseudorange_noise_correlation_s,
                                   1.0 / spec.gps_rate_hz)
    return float(np.hypot(rover, spec.base_pseudorange_sigma_m)) if differential else rover


def level_flight_accel_bias_sigma_mps2(spec):
    """Per body axis (x, y, z), the sigma (m/s^2) of the accelerometer error that acts as a bias
    in level flight (specific force (0, 0, -g)): the bias, with the misalignment times g on x and
    y and the scale factor times g on z (the estimators' prior of a body-frame accel bias)."""
    g = earth.G0_MPS2
    xy = np.hypot(spec.accel_bias_sigma_mps2, spec.accel_misalignment_sigma_rad * g)
    return np.array([xy, xy, np.hypot(spec.accel_bias_sigma_mps2, spec.accel_scale_factor_sigma * g)])


def bias_instability_psd(spec):
    """PSDs ``(gyro rad^2/s^3, accel m^2/s^5)`` of the IMU biases' drift, ``2 sigma^2 / tau`` of
    the spec's bias sigma and correlation time: the random walk of the graph's bias chain and the
    driving noise of the EKF's bias and vertical-accel states. The scale factor and misalignment
    are random constants: a level-flight prior may hold them (:func:`level_flight_accel_bias_sigma_mps2`),
    their drift is none (until 2026-12-17 the EKF drove its accel-bias and vertical-accel states at
    the level-flight sigma, 17 times the z axis's bias drift in variance)."""
    return 2 * spec.gyro_bias_sigma_rps**2 / spec.gyro_bias_tau_s, 2 * spec.accel_bias_sigma_mps2**2 / spec.accel_bias_tau_s


def maneuver_imu_psd(spec, f_b, w_ib_b, down_b, horizon_s):
    """White-noise PSDs per body axis, ``(accel (..., 3) m^2/s^3, gyro (..., 3) rad^2/s)``, that
    stand in for the IMU scale-factor and misalignment errors beyond what acts in level flight.

    Each error is a random constant; over the horizon ``horizon_s`` it acts as a bias (an
    estimator's CHOICE, as for the bias itself): the scale factor times the axis's own measured
    specific force beyond level flight's, or body rate, the misalignment times the other two
    axes'. Level flight's specific force in body axes is ``-g`` along the wings-level down
    direction (the current pitch, no roll): ``-g (d_x, 0, sqrt(1 - d_x^2))`` for ``down_b = d``.
    It is what the estimators' body-frame bias (or its level-flight prior,
    :func:`level_flight_accel_bias_sigma_mps2`) already holds, and it turns with the aircraft.
    (Until 2026-12-17 the reference was ``-g down_b`` with the roll in it, which in a coordinated
    turn, where the y accelerometer reads nothing, took ``g sin(bank)`` on y for an error of the
    scale factor times it: 16 times the z axis's true change in variance at the U-2's 26 deg bank;
    ``docs/design-notes.md``.) ``f_b``, ``w_ib_b`` (..., 3): mean specific force (m/s^2) and body
    rate (rad/s) over the interval; ``down_b`` (..., 3): the local down direction in body axes.
    """
    d_x = np.asarray(down_b, float)[..., 0]
    level_down_b = np.stack([d_x, np.zeros_like(d_x), np.sqrt(np.maximum(1.0 - d_x**2, 0.0))], -1)
    df2 = (np.asarray(f_b) + earth.G0_MPS2 * level_down_b) ** 2
    w2 = np.asarray(w_ib_b) ** 2
    acc = spec.accel_scale_factor_sigma**2 * df2 + spec.accel_misalignment_sigma_rad**2 * (df2.sum(-1, keepdims=True) - df2)
    gyr = spec.gyro_scale_factor_sigma**2 * w2 + spec.gyro_misalignment_sigma_rad**2 * (w2.sum(-1, keepdims=True) - w2)
    return acc * horizon_s, gyr * horizon_s
