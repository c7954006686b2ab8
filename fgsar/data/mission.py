"""Mission and Truth: types and their versioned HDF5 files.

A :class:`Mission` holds only what an aircraft records (IMU increments, baro
altitudes, GNSS observations with broadcast satellite positions, SAR looks),
the target priors, the initial alignment and the sensor specifications the
estimators may assume. :class:`Truth` is written by the simulator and read by
analysis only. The layout is documented in ``docs/mission-format.md``.

Files are written to a temporary name and renamed, so an interrupted write
never leaves a file that looks complete. Reading checks the format name and
version, every dataset's presence, dtype and shape, and the Mission's
contents (finite values, increasing times, known targets); each problem is an
:class:`~fgsar.errors.FgsarError` naming the file and the dataset.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, fields

import h5py
import numpy as np

from fgsar.data.io import atomic_path
from fgsar.errors import FgsarError, shown

FORMAT_VERSION = 1
RECEIVERS = ("sgps", "dgps", "cpgps")


@dataclass
class ImuData:
    """IMU increments; increment ``k`` covers ``(time_s[k], time_s[k + 1]]``.

    time_s (n + 1,) s; dtheta_b_rad (n, 3) integrated angular rate, body frame;
    dv_b_mps (n, 3) integrated specific force, body frame.
    """

    time_s: np.ndarray
    dtheta_b_rad: np.ndarray
    dv_b_mps: np.ndarray


@dataclass
class BaroData:
    """Baro altitude (m, height above the WGS-84 ellipsoid) at time_s (s)."""

    time_s: np.ndarray
    altitude_m: np.ndarray


@dataclass
class ReceiverObs:
    """One receiver's observations, (n epochs, m channels); NaN in empty channels.

    pseudorange_m; carrier_phase_m (metres, NaN for a code-only receiver);
    sv_position_e_m (n, m, 3): broadcast satellite position at transmit time,
    in the ECEF frame of the receive time (Earth rotation during signal travel
    applied), so the modelled range is |sv_position - antenna|.
    """

    pseudorange_m: np.ndarray
    carrier_phase_m: np.ndarray
    sv_position_e_m: np.ndarray


@dataclass
class GnssData:
    """GNSS epochs. sv_id (n, m) int: satellite id 1..24, 0 in an empty channel."""

    time_s: np.ndarray
    sv_id: np.ndarray
    rover: ReceiverObs
    base: ReceiverObs | None = None
    base_position_e_m: np.ndarray | None = None


@dataclass
class SarData:
    """SAR measurements: time_s, target_id (int), range_m, range_rate_mps, all (k,).

    collection_id (k,) int, optional: the collection (measurement set) each sample belongs to;
    the SAR's random biases are held over a collection and independent between collections.
    Absent: all samples are one collection (biases held over the mission).
    """

    time_s: np.ndarray
    target_id: np.ndarray
    range_m: np.ndarray
    range_rate_mps: np.ndarray
    collection_id: np.ndarray | None = None

    def collections(self) -> np.ndarray:
        """The collection of each sample, (k,) int (zeros when the file gives none)."""
        if self.collection_id is None:
            return np.zeros(self.time_s.size, dtype=np.int64)
        return np.asarray(self.collection_id, dtype=np.int64)


@dataclass
class TargetPriors:
    """Prior knowledge of the targets: id (T,), position_e_m (T, 3), covariance_e_m2 (T, 3, 3).

    Optional, (T,): terrain_height_m, the height above the WGS-84 ellipsoid that a terrain map
    (DTED-class) gives at the target, and terrain_height_sigma_m its 1-sigma error; NaN for a
    target the map does not cover. The estimators use it only when asked
    (``height_constraint``).
    """

    target_id: np.ndarray
    position_e_m: np.ndarray
    covariance_e_m2: np.ndarray
    terrain_height_m: np.ndarray | None = None
    terrain_height_sigma_m: np.ndarray | None = None


@dataclass
class Alignment:
    """Initial navigation solution of the IMU and its 1-sigma uncertainty.

    position_e_m (3,), velocity_e_mps (3,), C_eb (3, 3); position_sigma_m and
    velocity_sigma_mps per NED axis (3,); attitude_sigma_rad per NED axis (3,).
    """

    time_s: float
    position_e_m: np.ndarray
    velocity_e_mps: np.ndarray
    C_eb: np.ndarray
    position_sigma_m: np.ndarray
    velocity_sigma_mps: np.ndarray
    attitude_sigma_rad: np.ndarray


@dataclass
class SensorSpec:
    """Sensor specifications the estimators may assume (datasheet 1-sigma values, SI)."""

    imu_rate_hz: float
    gyro_arw_rad_per_rts: float
    gyro_bias_sigma_rps: float
    gyro_bias_tau_s: float
    accel_vrw_mps_per_rts: float
    accel_bias_sigma_mps2: float
    accel_bias_tau_s: float
    baro_rate_hz: float
    baro_gm_sigma_m: float
    baro_gm_tau_s: float
    baro_noise_sigma_m: float
    gps_rate_hz: float
    pseudorange_sigma_m: float
    base_pseudorange_sigma_m: float
    pseudorange_correlation_time_s: float
    sv_clock_sigma_m: float
    ephemeris_sigma_m: float
    iono_zenith_sigma_m: float
    iono_gradient_sigma: float
    tropo_zenith_sigma_m: float
    tropo_scale_height_m: float
    tropo_tau_s: float
    carrier_phase_sigma_m: float
    wavelength_m: float
    clock_bias_psd_m2ps: float
    clock_drift_psd_m2ps3: float
    clock_bias0_sigma_m: float
    clock_drift0_sigma_mps: float
    sar_range_sigma_m: float
    sar_range_rate_sigma_mps: float
    sar_range_bias_sigma_m: float
    sar_range_rate_bias_sigma_mps: float
    sar_propagation_speed_sigma: float
    sar_frequency_sigma: float
    gps_lever_arm_b_m: np.ndarray
    sar_lever_arm_b_m: np.ndarray
    #: Correlation time (s) of the rover's code tracking-loop noise (a first-order Gauss-Markov
    #: error of sigma ``pseudorange_sigma_m``); 0: white. Optional in Mission files (older files
    #: read as white).
    pseudorange_noise_correlation_s: float = 0.0
    #: IMU scale-factor and misalignment errors (1-sigma, per axis; dimensionless and rad), the
    #: estimators' model of what acts beyond the biases; optional in Mission files (absent: 0).
    gyro_scale_factor_sigma: float = 0.0
    gyro_misalignment_sigma_rad: float = 0.0
    accel_scale_factor_sigma: float = 0.0
    accel_misalignment_sigma_rad: float = 0.0


@dataclass
class Mission:
    """Everything an estimator may read."""

    name: str
    receiver: str
    start_time_utc: str
    imu: ImuData
    baro: BaroData
    gnss: GnssData
    sar: SarData
    targets: TargetPriors
    alignment: Alignment
    spec: SensorSpec


@dataclass
class Truth:
    """What only the simulator knows; read by analysis, never by an estimator.

    nav_*: the IMU's true state at nav_time_s (truth rate). gnss_*: per epoch
    and channel (as in the Mission), the error components of the rover (and
    base) observations in metres; sv clock and ephemeris are shared by both
    receivers. sar_*: the random biases and, per measurement, the noise and
    the geometric range / range rate. target_position_e_m (T, 3).
    gnss_cycle_slips (S, 3): epoch index, satellite id and jump (cycles) of each
    rover cycle slip. gnss_outlier_m (n, channels): the rover pseudorange outlier
    errors (zero where none).
    """

    seed: int
    nav_time_s: np.ndarray
    nav_position_e_m: np.ndarray
    nav_velocity_e_mps: np.ndarray
    nav_C_eb: np.ndarray
    imu_gyro_turn_on_rps: np.ndarray
    imu_accel_turn_on_mps2: np.ndarray
    imu_gyro_matrix: np.ndarray
    imu_accel_matrix: np.ndarray
    imu_gm_time_s: np.ndarray
    imu_gyro_gm_rps: np.ndarray
    imu_accel_gm_mps2: np.ndarray
    baro_gm_error_m: np.ndarray
    gnss_range_m: np.ndarray
    gnss_clock_m: np.ndarray
    gnss_sv_clock_m: np.ndarray
    gnss_ephemeris_e_m: np.ndarray
    gnss_ephemeris_range_m: np.ndarray
    gnss_iono_m: np.ndarray
    gnss_tropo_m: np.ndarray
    gnss_code_m: np.ndarray
    gnss_phase_noise_m: np.ndarray
    gnss_ambiguity_cycles: np.ndarray
    base_range_m: np.ndarray | None
    base_clock_m: np.ndarray | None
    base_iono_m: np.ndarray | None
    base_tropo_m: np.ndarray | None
    base_code_m: np.ndarray | None
    base_phase_noise_m: np.ndarray | None
    base_ambiguity_cycles: np.ndarray | None
    base_ephemeris_range_m: np.ndarray | None
    gnss_cycle_slips: np.ndarray
    sar_biases: np.ndarray
    sar_range_noise_m: np.ndarray
    sar_range_rate_noise_mps: np.ndarray
    sar_geometric_range_m: np.ndarray
    sar_geometric_range_rate_mps: np.ndarray
    target_id: np.ndarray
    target_position_e_m: np.ndarray
    alignment_position_error_n_m: np.ndarray
    alignment_velocity_error_n_mps: np.ndarray
    alignment_attitude_error_n_rad: np.ndarray
    gnss_outlier_m: np.ndarray | None = None  # rover pseudorange outlier errors, per epoch and channel


# ----------------------------------------------------------------- generic I/O
def _base_type(tp):
    """(type, optional) of a field annotation."""
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], True
    return tp, False


def _write(group, obj):
    hints = typing.get_type_hints(type(obj))
    for f in fields(obj):
        value = getattr(obj, f.name)
        tp, _ = _base_type(hints[f.name])
        if value is None:
            continue
        if dataclasses.is_dataclass(tp):
            _write(group.create_group(f.name), value)
        elif tp is np.ndarray:
            group.create_dataset(f.name, data=np.asarray(value))
        else:
            group.attrs[f.name] = value


def _read(group, cls, path, prefix=""):
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in fields(cls):
        tp, optional = _base_type(hints[f.name])
        name = f"{prefix}/{f.name}"
        if dataclasses.is_dataclass(tp):
            if f.name not in group:
                if optional:
                    kwargs[f.name] = None
                    continue
                raise FgsarError(f"{path}: group {name} is missing")
            kwargs[f.name] = _read(group[f.name], tp, path, name)
        elif tp is np.ndarray:
            if f.name not in group:
                if optional:
                    kwargs[f.name] = None
                    continue
                raise FgsarError(f"{path}: dataset {name} is missing")
            ds = group[f.name]
            if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiub":
                raise FgsarError(f"{path}: dataset {name} must be numeric, found {getattr(ds, 'dtype', 'a group')}")
            kwargs[f.name] = ds[()]
        else:
            if f.name not in group.attrs:
                if f.default is not dataclasses.MISSING:
                    kwargs[f.name] = f.default
                    continue
                raise FgsarError(f"{path}: attribute {name} is missing")
            raw = group.attrs[f.name]
            try:
                if tp is str:
                    if not isinstance(raw, str):
                        raise TypeError
                    value = raw
                elif tp is int:
                    value = int(raw)
                    if value != raw:
                        raise TypeError
                else:
                    value = float(raw)
            except (TypeError, ValueError):
                raise FgsarError(f"{path}: attribute {name} must be {tp.__name__}, found {shown(raw)}") from None
            kwargs[f.name] = value
    return cls(**kwargs)


def _save(path, kind, obj):
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            h5.attrs["fgsar_format"] = kind
            h5.attrs["format_version"] = FORMAT_VERSION
            _write(h5, obj)


def _load(path, kind, cls):
    try:
        h5 = h5py.File(path, "r")
    except FileNotFoundError:
        raise FgsarError(f"{path}: file not found") from None
    except OSError as exc:
        raise FgsarError(f"{path}: not a readable HDF5 file ({exc})") from None
    with h5:
        found = h5.attrs.get("fgsar_format")
        if np.ndim(found) != 0 or found != kind:
            raise FgsarError(f"{path}: attribute /fgsar_format is {shown(found)}, expected {kind!r}")
        version = h5.attrs.get("format_version")
        if np.ndim(version) != 0 or version != FORMAT_VERSION:
            raise FgsarError(
                f"{path}: attribute /format_version is {shown(version)}; this fgsar reads version {FORMAT_VERSION}"
            )
        try:
            return _read(h5, cls, path)
        except (OSError, KeyError, RuntimeError) as exc:
            raise FgsarError(f"{path}: corrupted HDF5 content ({exc})") from None


def write_mission(path, mission: Mission):
    """Validate and write a Mission file (atomically)."""
    validate_mission(mission, str(path))
    _save(path, "mission", mission)


def read_mission(path) -> Mission:
    """Read and validate a Mission file."""
    mission = _load(path, "mission", Mission)
    validate_mission(mission, str(path))
    return mission


def write_truth(path, truth: Truth):
    """Write a Truth file (atomically)."""
    _save(path, "truth", truth)


def read_truth(path) -> Truth:
    """Read a Truth file."""
    return _load(path, "truth", Truth)


# ------------------------------------------------------------------ validation
def _check(cond, where, dataset, what):
    if not cond:
        raise FgsarError(f"{where}: {dataset}: {what}")


def _shape(where, name, arr, shape):
    ok = arr.ndim == len(shape) and all(s is None or a == s for a, s in zip(arr.shape, shape))
    want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    _check(ok, where, name, f"expected shape {want}, found {arr.shape}")


def _times(where, name, t):
    _check(t.ndim == 1, where, name, f"expected a 1-D array, found shape {t.shape}")
    _check(np.all(np.isfinite(t)), where, name, f"non-finite time at index {int(np.argmin(np.isfinite(t)))}")
    d = np.diff(t)
    if d.size and not np.all(d > 0):
        k = int(np.argmax(~(d > 0)))
        raise FgsarError(
            f"{where}: {name}: times must increase strictly; record {k + 1} ({shown(t[k + 1])} s) "
            f"follows {shown(t[k])} s"
        )


def _finite(where, name, arr, allow_nan_mask=None):
    bad = ~np.isfinite(arr)
    if allow_nan_mask is not None:
        bad &= ~allow_nan_mask
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise FgsarError(f"{where}: {name}: non-finite value at record {idx}")


#: Plausibility limits of the validation (CHOICES: far outside any flight, inside what the
#: estimators' arithmetic handles; a value beyond them is a corrupted or mis-scaled record).
MAX_SPECIFIC_FORCE_MPS2 = 1000.0  # about 100 g
MAX_BODY_RATE_RPS = 30.0  # about 1,700 deg/s
EARTH_RADIUS_RANGE_M = (6.0e6, 7.0e6)  # the aircraft, targets and station: within ~600 km of the surface
SV_RADIUS_RANGE_M = (2.0e7, 3.5e7)  # GNSS orbits (GPS 26,560 km)
MAX_PSEUDORANGE_M = 1.0e8  # a range of ~2.6e7 m plus any receiver clock offset below 0.25 s
PSEUDORANGE_RANGE_M = (5.0e6, MAX_PSEUDORANGE_M)  # GPS ranges are 2.0e7-2.6e7 m; clock offsets below 50 ms
MAX_SAR_RANGE_M = 1.0e6
ALTITUDE_RANGE_M = (-1.0e3, 1.0e5)
MAX_LEVER_ARM_M = 100.0  # an antenna farther than this from the IMU is a mis-scaled record
#: The white-noise sigmas the estimators divide by: zero is refused as well as negative.
WHITE_NOISE_SIGMAS = ("pseudorange_sigma_m", "carrier_phase_sigma_m", "baro_noise_sigma_m", "sar_range_sigma_m",
                      "sar_range_rate_sigma_mps", "gyro_arw_rad_per_rts", "accel_vrw_mps_per_rts")


def _within(where, name, values, lo, hi, what, mask=None):
    v = np.asarray(values, dtype=float)
    bad = ~((v >= lo) & (v <= hi))
    if mask is not None:
        bad &= mask
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])  # shown "record 7" or "record (7, 2)"
        raise FgsarError(f"{where}: {name}: {what} {v[idx]:.6g} at record {idx if len(idx) > 1 else idx[0]} is outside {lo:g} to {hi:g}")


def validate_mission(m: Mission, where: str = "mission"):
    """Check a Mission's contents; raise FgsarError naming the dataset and record."""
    _check(m.receiver in RECEIVERS, where, "/receiver", f"expected one of {', '.join(RECEIVERS)}, found {shown(m.receiver)}")
    imu = m.imu
    _times(where, "/imu/time_s", imu.time_s)
    n = imu.time_s.size - 1
    _check(n >= 1, where, "/imu/time_s", "needs at least two times")
    _shape(where, "/imu/dtheta_b_rad", imu.dtheta_b_rad, (n, 3))
    _shape(where, "/imu/dv_b_mps", imu.dv_b_mps, (n, 3))
    _finite(where, "/imu/dtheta_b_rad", imu.dtheta_b_rad)
    _finite(where, "/imu/dv_b_mps", imu.dv_b_mps)
    dt = np.diff(imu.time_s)
    gap = dt > 1.5 * np.median(dt)
    if np.any(gap):
        k = int(np.argmax(gap))
        raise FgsarError(
            f"{where}: /imu/time_s: gap of {dt[k]:.4g} s after record {k} ({shown(imu.time_s[k])} s); "
            f"expected a uniform {np.median(dt):.4g} s"
        )
    t0, t1 = imu.time_s[0], imu.time_s[-1]
    _within(where, "/imu/dv_b_mps", np.linalg.norm(imu.dv_b_mps, axis=1) / dt, 0.0, MAX_SPECIFIC_FORCE_MPS2,
            "specific force (m/s^2)")
    _within(where, "/imu/dtheta_b_rad", np.linalg.norm(imu.dtheta_b_rad, axis=1) / dt, 0.0, MAX_BODY_RATE_RPS,
            "body rate (rad/s)")

    _times(where, "/baro/time_s", m.baro.time_s)
    _shape(where, "/baro/altitude_m", m.baro.altitude_m, (m.baro.time_s.size,))
    _finite(where, "/baro/altitude_m", m.baro.altitude_m)
    _within(where, "/baro/altitude_m", m.baro.altitude_m, *ALTITUDE_RANGE_M, "altitude (m)")

    g = m.gnss
    _times(where, "/gnss/time_s", g.time_s)
    ne = g.time_s.size
    _check(ne >= 1, where, "/gnss/time_s", "needs at least one GNSS epoch")
    for name, times in (("/gnss/time_s", g.time_s), ("/baro/time_s", m.baro.time_s)):
        outside = (times < t0 - 1e-9) | (times > t1 + 1e-9)
        if np.any(outside):
            j = int(np.argmax(outside))
            raise FgsarError(f"{where}: {name}: record {j} at {shown(times[j])} s is outside the IMU span {shown(t0)}-{shown(t1)} s")
    _check(g.sv_id.ndim == 2 and g.sv_id.shape[0] == ne, where, "/gnss/sv_id", f"expected shape ({ne}, channels), found {g.sv_id.shape}")
    _check(g.sv_id.dtype.kind in "iu", where, "/gnss/sv_id", f"expected integers, found {g.sv_id.dtype}")
    nch = g.sv_id.shape[1]
    empty = g.sv_id == 0
    bad_id = ~empty & ((g.sv_id < 1) | (g.sv_id > 24))
    if np.any(bad_id):
        idx = tuple(int(i) for i in np.argwhere(bad_id)[0])
        raise FgsarError(f"{where}: /gnss/sv_id: satellite id {int(g.sv_id[idx])} at record {idx} has no ephemeris (ids 1-24)")
    ids_sorted = np.sort(g.sv_id, axis=1)
    twice = (ids_sorted[:, 1:] == ids_sorted[:, :-1]) & (ids_sorted[:, 1:] > 0)
    if np.any(twice):
        k, c = (int(i) for i in np.argwhere(twice)[0])
        raise FgsarError(f"{where}: /gnss/sv_id: satellite {int(ids_sorted[k, c + 1])} is on two channels at epoch {k}; "
                         "expected each satellite at most once per epoch")
    receivers = [("rover", g.rover)] + ([("base", g.base)] if g.base is not None else [])
    for label, obs in receivers:
        p = f"/gnss/{label}"
        _shape(where, f"{p}/pseudorange_m", obs.pseudorange_m, (ne, nch))
        _shape(where, f"{p}/carrier_phase_m", obs.carrier_phase_m, (ne, nch))
        _shape(where, f"{p}/sv_position_e_m", obs.sv_position_e_m, (ne, nch, 3))
        _finite(where, f"{p}/pseudorange_m", obs.pseudorange_m, empty)
        _finite(where, f"{p}/sv_position_e_m", obs.sv_position_e_m, empty[..., None])
        if m.receiver == "cpgps":
            _finite(where, f"{p}/carrier_phase_m", obs.carrier_phase_m, empty)
            _within(where, f"{p}/carrier_phase_m", np.abs(obs.carrier_phase_m), 0.0, MAX_PSEUDORANGE_M, "|phase| (m)",
                    ~empty)
        _within(where, f"{p}/pseudorange_m", obs.pseudorange_m, *PSEUDORANGE_RANGE_M, "pseudorange (m)", ~empty)
        _within(where, f"{p}/sv_position_e_m", np.linalg.norm(obs.sv_position_e_m, axis=-1), *SV_RADIUS_RANGE_M,
                "satellite radius (m)", ~empty)
    if m.receiver in ("dgps", "cpgps"):
        _check(g.base is not None, where, "/gnss/base", f"a {m.receiver} mission needs base-station observations")
        _check(g.base_position_e_m is not None, where, "/gnss/base_position_e_m", "missing")
        _shape(where, "/gnss/base_position_e_m", g.base_position_e_m, (3,))
        _finite(where, "/gnss/base_position_e_m", g.base_position_e_m)
        _within(where, "/gnss/base_position_e_m", [np.linalg.norm(g.base_position_e_m)], *EARTH_RADIUS_RANGE_M,
                "radius (m)")

    s = m.sar
    k = s.time_s.size
    if k:
        _times(where, "/sar/time_s", s.time_s) if k > 1 else _finite(where, "/sar/time_s", s.time_s)
    for name in ("target_id", "range_m", "range_rate_mps"):
        _shape(where, f"/sar/{name}", getattr(s, name), (k,))
    if s.collection_id is not None:
        _shape(where, "/sar/collection_id", s.collection_id, (k,))
        _check(np.asarray(s.collection_id).dtype.kind in "iu" and np.all(np.asarray(s.collection_id) >= 0), where,
               "/sar/collection_id", "expected non-negative whole numbers")
        cid = np.asarray(s.collection_id)
        for c in np.unique(cid):
            if np.unique(s.target_id[cid == c]).size > 1:
                raise FgsarError(f"{where}: /sar/collection_id: collection {int(c)} holds samples of more than one target")
    _finite(where, "/sar/range_m", s.range_m)
    _finite(where, "/sar/range_rate_mps", s.range_rate_mps)
    _within(where, "/sar/range_m", s.range_m, 0.0, MAX_SAR_RANGE_M, "slant range (m)")
    _within(where, "/sar/range_rate_mps", np.abs(s.range_rate_mps), 0.0, 1.0e4, "|range rate| (m/s)")
    tp = m.targets
    nt = tp.target_id.size
    _shape(where, "/targets/position_e_m", tp.position_e_m, (nt, 3))
    _shape(where, "/targets/covariance_e_m2", tp.covariance_e_m2, (nt, 3, 3))
    _finite(where, "/targets/position_e_m", tp.position_e_m)
    _finite(where, "/targets/covariance_e_m2", tp.covariance_e_m2)
    _within(where, "/targets/position_e_m", np.linalg.norm(tp.position_e_m, axis=-1), *EARTH_RADIUS_RANGE_M, "radius (m)")
    for j in range(nt):
        c = tp.covariance_e_m2[j]
        if not (np.allclose(c, c.T, rtol=0.0, atol=1e-9 * np.abs(c).max()) and np.all(np.linalg.eigvalsh(0.5 * (c + c.T)) > 0.0)):
            raise FgsarError(f"{where}: /targets/covariance_e_m2: record {j} is not a symmetric positive-definite matrix")
    if (tp.terrain_height_m is None) != (tp.terrain_height_sigma_m is None):
        raise FgsarError(f"{where}: /targets/terrain_height_m: give it together with /targets/terrain_height_sigma_m")
    if tp.terrain_height_m is not None:
        _shape(where, "/targets/terrain_height_m", tp.terrain_height_m, (nt,))
        _shape(where, "/targets/terrain_height_sigma_m", tp.terrain_height_sigma_m, (nt,))
        given = np.isfinite(tp.terrain_height_sigma_m)
        _check(np.array_equal(given, np.isfinite(tp.terrain_height_m)), where, "/targets/terrain_height_m",
               "NaN exactly where terrain_height_sigma_m is NaN")
        _within(where, "/targets/terrain_height_m", tp.terrain_height_m[given], -1.0e3, 1.0e4, "height (m)")
        _within(where, "/targets/terrain_height_sigma_m", tp.terrain_height_sigma_m[given], 1e-3, 1e3, "sigma (m)")
    unknown = ~np.isin(s.target_id, tp.target_id)
    if np.any(unknown):
        j = int(np.argmax(unknown))
        raise FgsarError(f"{where}: /sar/target_id: record {j} looks at target {int(s.target_id[j])}, which is not in /targets/target_id")
    outside = (s.time_s < t0) | (s.time_s > t1)
    if np.any(outside):
        j = int(np.argmax(outside))
        raise FgsarError(f"{where}: /sar/time_s: record {j} at {s.time_s[j]!r} s is outside the IMU span {t0}-{t1} s")
    a = m.alignment
    _check(np.isfinite(a.time_s) and abs(a.time_s - t0) < 1e-9, where, "/alignment/time_s", f"expected the first IMU time {t0}, found {a.time_s!r}")
    for name, shape in (("position_e_m", (3,)), ("velocity_e_mps", (3,)), ("C_eb", (3, 3)), ("position_sigma_m", (3,)), ("velocity_sigma_mps", (3,)), ("attitude_sigma_rad", (3,))):
        _shape(where, f"/alignment/{name}", getattr(a, name), shape)
        _finite(where, f"/alignment/{name}", getattr(a, name))
        if name.endswith("sigma_m") or name.endswith("sigma_mps") or name.endswith("sigma_rad"):
            _within(where, f"/alignment/{name}", getattr(a, name), 1e-12, 1e7, "sigma")
    _within(where, "/alignment/position_e_m", [np.linalg.norm(a.position_e_m)], *EARTH_RADIUS_RANGE_M, "radius (m)")
    c = np.asarray(a.C_eb, dtype=float)
    if not np.allclose(c @ c.T, np.eye(3), atol=1e-6) or not np.linalg.det(c) > 0:
        raise FgsarError(f"{where}: /alignment/C_eb: expected a rotation matrix (orthonormal, determinant +1)")
    spec = m.spec
    for f in fields(spec):
        v = np.asarray(getattr(spec, f.name), dtype=float)
        _check(np.all(np.isfinite(v)), where, f"/spec/{f.name}", f"expected a finite value, found {v}")
    _within(where, "/spec/pseudorange_noise_correlation_s", [spec.pseudorange_noise_correlation_s], 0.0, 1e6,
            "correlation time (s)")
    for f in fields(spec):
        if f.name.endswith("lever_arm_b_m"):
            _shape(where, f"/spec/{f.name}", np.asarray(getattr(spec, f.name)), (3,))
            _within(where, f"/spec/{f.name}", [np.linalg.norm(getattr(spec, f.name))], 0.0, MAX_LEVER_ARM_M, "length (m)")
        elif any(t in f.name for t in ("sigma", "psd", "_arw_", "_vrw_")):
            _within(where, f"/spec/{f.name}", [float(getattr(spec, f.name))], 0.0, np.inf, "value (not negative)")
    for name in WHITE_NOISE_SIGMAS:  # an estimator divides by these
        _check(float(getattr(spec, name)) > 0.0, where, f"/spec/{name}",
               f"expected a positive sigma, found {getattr(spec, name)!r}")
    for name in ("imu_rate_hz", "gps_rate_hz", "baro_rate_hz", "wavelength_m", "tropo_scale_height_m"):
        _check(float(getattr(spec, name)) > 0.0, where, f"/spec/{name}", f"expected a positive value, found {getattr(spec, name)!r}")
    for name in ("gyro_scale_factor_sigma", "accel_scale_factor_sigma"):
        _within(where, f"/spec/{name}", [getattr(spec, name)], 0.0, 0.1, "scale-factor sigma (dimensionless, 0.1 = 10 %)")
    for name in ("gyro_misalignment_sigma_rad", "accel_misalignment_sigma_rad"):
        _within(where, f"/spec/{name}", [getattr(spec, name)], 0.0, 0.1, "misalignment sigma (rad)")
