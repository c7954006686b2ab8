"""Scenario files: a mission definition in TOML, read strictly.

A scenario names its flight profile (start state and segments) and the
analysed window. Every number carries its unit in its key; unknown keys, a
missing unit, a value out of range or an unknown segment type are errors
that name the file and the field. See ``scenarios/u2_racetrack.toml`` for a
commented example.

Segment types (``[[segment]]``, ``type = ...``):

- ``straight``: ``duration_<time>``.
- ``turn``: ``heading_change_<angle>`` (positive to the right) and either
  ``turn_rate_<rate>`` or ``bank_<angle>``; the duration follows.
- ``climb``: ``height_change_<length>`` (negative to descend) and
  ``duration_<time>``.
- ``speed``: ``speed_change_<speed>`` and ``duration_<time>``.

Each may set ``ramp_<time>``, the length of its smooth transitions
(default from ``[profile] ramp_<time>``).
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from fgsar.errors import FgsarError
from fgsar.models import earth
from fgsar.scenario.profile import (
    SEGMENT_KINDS,
    FlightProfile,
    InitialState,
    Segment,
    climb_angle_for_height_change,
)
from fgsar.simulation.sensors.baro import BaroErrorModel
from fgsar.simulation.sensors.gps import GpsErrorModel
from fgsar.simulation.sensors.imu import ImuErrorModel
from fgsar.simulation.sensors.sar import SarErrorModel
from fgsar.units import Table

FORMAT_VERSION = 1

# TOML key bases and unit kinds of each truth-model field (the defaults and
# their sources are on the model classes).
IMU_KEYS = (
    ("gyro_arw_rad_per_rts", "gyro_arw", "angle_rw"),
    ("gyro_turn_on_sigma_rps", "gyro_turn_on_sigma", "rate"),
    ("gyro_gm_sigma_rps", "gyro_gm_sigma", "rate"),
    ("gyro_gm_tau_s", "gyro_gm_tau", "time"),
    ("gyro_scale_factor_sigma", "gyro_scale_factor_sigma", "ratio"),
    ("gyro_misalignment_sigma_rad", "gyro_misalignment_sigma", "angle"),
    ("accel_vrw_mps_per_rts", "accel_vrw", "velocity_rw"),
    ("accel_turn_on_sigma_mps2", "accel_turn_on_sigma", "accel"),
    ("accel_gm_sigma_mps2", "accel_gm_sigma", "accel"),
    ("accel_gm_tau_s", "accel_gm_tau", "time"),
    ("accel_scale_factor_sigma", "accel_scale_factor_sigma", "ratio"),
    ("accel_misalignment_sigma_rad", "accel_misalignment_sigma", "angle"),
)
BARO_KEYS = (
    ("rate_hz", "rate", "frequency"),
    ("gm_sigma_m", "gm_sigma", "length"),
    ("gm_tau_s", "gm_tau", "time"),
    ("noise_sigma_m", "noise_sigma", "length"),
)
GPS_KEYS = (
    ("clock_bias_psd_m2ps", "clock_bias_psd", "psd_m2ps"),
    ("clock_drift_psd_m2ps3", "clock_drift_psd", "psd_m2ps3"),
    ("clock_bias0_sigma_m", "clock_bias0_sigma", "length"),
    ("clock_drift0_sigma_mps", "clock_drift0_sigma", "speed"),
    ("sv_clock_sigma_m", "sv_clock_sigma", "length"),
    ("sv_clock_tau_s", "sv_clock_tau", "time"),
    ("ephemeris_sigma_m", "ephemeris_sigma", "length"),
    ("ephemeris_tau_s", "ephemeris_tau", "time"),
    ("iono_zenith_sigma_m", "iono_zenith_sigma", "length"),
    ("iono_tau_s", "iono_tau", "time"),
    ("iono_gradient_sigma", "iono_gradient_sigma", "ratio"),
    ("tropo_zenith_sigma_m", "tropo_zenith_sigma", "length"),
    ("tropo_scale_height_m", "tropo_scale_height", "length"),
    ("tropo_tau_s", "tropo_tau", "time"),
    ("code_loop_sigma_m", "code_loop_sigma", "length"),
    ("code_loop_tau_s", "code_loop_tau", "time"),
    ("base_code_sigma_m", "base_code_sigma", "length"),
    ("carrier_phase_sigma_m", "carrier_phase_sigma", "length"),
    ("cycle_slip_rate_per_s", "cycle_slip_rate", "per_time"),
    ("pseudorange_outlier_probability", "pseudorange_outlier_probability", "fraction"),
    ("pseudorange_outlier_sigma_m", "pseudorange_outlier_sigma", "length"),
)
SAR_KEYS = (
    ("range_clock_sigma_m", "range_clock_sigma", "length"),
    ("propagation_speed_sigma", "propagation_speed_sigma", "ratio"),
    ("doppler_sigma_mps", "doppler_sigma", "speed"),
    ("frequency_sigma", "frequency_sigma", "ratio"),
    ("range_noise_sigma_m", "range_noise_sigma", "length"),
    ("range_rate_noise_sigma_mps", "range_rate_noise_sigma", "speed"),
    ("min_range_m", "min_range", "length"),
    ("max_range_m", "max_range", "length"),
    ("min_depression_rad", "min_depression", "angle"),
    ("max_depression_rad", "max_depression", "angle"),
    ("max_squint_rad", "max_squint", "angle"),
)


@dataclass(frozen=True)
class GpsConfig:
    """Receiver configuration: rate, mask, channels, time, base station, antenna."""

    errors: GpsErrorModel = GpsErrorModel()
    rate_hz: float = 1.0
    mask_rad: float = math.radians(10.0)
    channels: int | None = 4  # None: all in view
    start_time_utc: _dt.datetime = _dt.datetime(1999, 3, 1, 18, 0, tzinfo=_dt.UTC)
    base_lla: tuple = (math.radians(34.92), math.radians(-117.89), 700.0)
    lever_arm_b_m: tuple = (0.0, 0.0, 0.0)
    #: GPS outages (``[[gps.outage]]``): (start, duration) in mission seconds; no satellite
    #: is tracked in ``start <= t < start + duration``.
    outages: tuple = ()


@dataclass(frozen=True)
class Target:
    """A ground target: true position (truth), the prior sigma per NED axis and, when the
    scenario gives one, the 1-sigma error of the terrain height a map provides at the target
    (a DTED-class elevation model; None: no terrain height in the Mission)."""

    target_id: int
    lla: tuple
    prior_sigma_m: float
    terrain_sigma_m: float | None = None


@dataclass(frozen=True)
class Look:
    """A SAR collection: ``count`` range / range-rate samples ``interval_s`` apart from ``time_s``
    (``[[sar.collection]]``: ``start_s``, ``dwell_s``, ``rate_hz``; ``[[sar.look]]``: ``time_s``,
    ``count``, ``interval_s``). The SAR's random biases are held over a collection and drawn
    afresh for the next (``fgsar.simulation.sensors.sar``)."""

    target_id: int
    time_s: float
    count: int = 1
    interval_s: float = 1.0

    @property
    def dwell_s(self) -> float:
        return (self.count - 1) * self.interval_s


@dataclass(frozen=True)
class SarConfig:
    errors: SarErrorModel = SarErrorModel()
    lever_arm_b_m: tuple = (0.0, 0.0, 0.0)
    targets: tuple = ()
    looks: tuple = ()


@dataclass(frozen=True)
class AlignmentModel:
    """Initial-alignment errors (1 sigma per NED axis) drawn by the simulator.

    CHOICE (the paper gives no initial covariance): 5 m position, 0.05 m/s
    velocity per axis; attitude sigmas equal to Groves' demo initial attitude
    error magnitudes (0.01, 0.008, 0.01) deg (parameters.md).
    """

    position_sigma_m: float = 5.0
    velocity_sigma_mps: float = 0.05
    attitude_sigma_rad: tuple = tuple(math.radians(x) for x in (0.01, 0.008, 0.01))


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file (SI units inside)."""

    name: str
    description: str
    path: str
    initial: InitialState
    segments: tuple[Segment, ...]
    analysis_window_s: tuple[float, float]
    imu_rate_hz: float = 100.0
    truth_rate_hz: float = 10.0
    imu: ImuErrorModel = ImuErrorModel()
    baro: BaroErrorModel = BaroErrorModel()
    gps: GpsConfig = GpsConfig()
    sar: SarConfig = SarConfig()
    alignment: AlignmentModel = AlignmentModel()

    @property
    def duration_s(self) -> float:
        return float(sum(s.duration_s for s in self.segments))

    def profile(self) -> FlightProfile:
        """The flight profile this scenario describes."""
        return FlightProfile(self.initial, self.segments)

    def sar_thinned(self, factor: int) -> Scenario:
        """The same scenario with every ``factor``-th sample of each SAR collection (the same
        dwells and geometry, a rate divided by ``factor``)."""
        import dataclasses

        looks = tuple(dataclasses.replace(lk, count=(lk.count - 1) // factor + 1, interval_s=lk.interval_s * factor)
                      for lk in self.sar.looks)
        return dataclasses.replace(self, sar=dataclasses.replace(self.sar, looks=looks))

    def truncated(self, duration_s: float) -> Scenario:
        """The same scenario ending at ``duration_s`` (the cut must fall in a straight segment).

        SAR looks after the end are dropped; the analysis window is clipped.
        """
        import dataclasses

        segments, t = [], 0.0
        for seg in self.segments:
            if t + seg.duration_s <= duration_s + 1e-9:
                segments.append(seg)
                t += seg.duration_s
                continue
            if duration_s - t > 1e-9:
                if seg.kind != "straight":
                    raise ValueError(f"{duration_s} s falls inside a {seg.kind} segment; cut in a straight one")
                segments.append(dataclasses.replace(seg, duration_s=duration_s - t))
            break
        looks = tuple(lk for lk in self.sar.looks if lk.time_s + (lk.count - 1) * lk.interval_s <= duration_s)
        window = (self.analysis_window_s[0], min(self.analysis_window_s[1], duration_s))
        return dataclasses.replace(
            self,
            segments=tuple(segments),
            sar=dataclasses.replace(self.sar, looks=looks),
            analysis_window_s=window,
        )

    def cut(self, duration_s: float, who: str, where) -> Scenario:
        """:meth:`truncated` for a command's ``--duration``: an :class:`FgsarError` naming the
        command ``who`` and the scenario file ``where`` when the cut is beyond the scenario's end
        or inside a turn."""
        if not duration_s <= self.duration_s + 1e-9:
            raise FgsarError(f"{who}: --duration {duration_s:g} s is beyond the scenario's {self.duration_s:g} s ({where})")
        try:
            return self.truncated(float(duration_s))
        except ValueError as exc:
            raise FgsarError(f"{who}: --duration {duration_s:g} s: {exc} ({where})") from None


def read_toml(path) -> tuple[dict, str]:
    """Parse a TOML file; a missing or malformed file is an :class:`FgsarError`."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise FgsarError(f"{path}: file not found") from None
    except OSError as exc:
        raise FgsarError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return tomllib.loads(text.decode("utf-8")), str(path)
    except UnicodeDecodeError:
        raise FgsarError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise FgsarError(f"{path}: not valid TOML ({exc})") from None


#: Bounds on what a scenario may ask for (CHOICES: far beyond any reconnaissance mission, well
#: inside what the simulator and the estimators can compute and hold in memory).
MAX_DURATION_S = 1.0e5  # 27.8 h, the whole profile and any one segment
MAX_SPEED_MPS = 1.0e3  # Mach 3 at altitude
MAX_TURN_RATE_RPS = math.radians(60.0)
MIN_TURN_RATE_RPS = math.radians(0.01)  # a full circle in 10 h
MAX_HEADING_CHANGE_RAD = math.radians(3600.0)  # ten full circles in one turn
MAX_IMU_RATE_HZ = 2000.0
MAX_TRUTH_RATE_HZ = 1000.0


def _segment(t: Table, speed_mps: float, default_ramp_s: float) -> tuple[Segment, float]:
    kind = t.string("type", choices=SEGMENT_KINDS)
    ramp_s = t.quantity("ramp", "time", default=default_ramp_s, positive=True, maximum=MAX_DURATION_S)
    try:
        if kind == "straight":
            seg = Segment("straight", t.quantity("duration", "time", positive=True, maximum=MAX_DURATION_S), 0.0, ramp_s)
        elif kind == "turn":
            change = t.quantity("heading_change", "angle", minimum=-MAX_HEADING_CHANGE_RAD, maximum=MAX_HEADING_CHANGE_RAD)
            if change == 0.0:
                t._fail("heading_change", "a turn needs a non-zero heading change")
            has_rate, has_bank = t.has("turn_rate", "rate"), t.has("bank", "angle")
            if has_rate == has_bank:
                t._fail("turn_rate", "give exactly one of turn_rate_<unit> and bank_<unit>")
            if has_rate:
                rate = t.quantity("turn_rate", "rate", minimum=MIN_TURN_RATE_RPS, maximum=MAX_TURN_RATE_RPS)
            else:
                bank = t.quantity("bank", "angle", positive=True, maximum=math.radians(80.0))
                rate = earth.G0_MPS2 * math.tan(bank) / speed_mps
                if not MIN_TURN_RATE_RPS <= rate <= MAX_TURN_RATE_RPS:
                    t._fail("bank", f"gives a turn rate of {math.degrees(rate):.3g} deg/s at {speed_mps:.4g} m/s; "
                                    f"expected {math.degrees(MIN_TURN_RATE_RPS):g}-{math.degrees(MAX_TURN_RATE_RPS):g} deg/s")
            duration = abs(change) / rate + ramp_s
            seg = Segment("turn", duration, math.copysign(rate, change), ramp_s)
        elif kind == "climb":
            duration = t.quantity("duration", "time", positive=True, maximum=MAX_DURATION_S)
            dh = t.quantity("height_change", "length")
            if not 2.0 * ramp_s <= duration:
                t._fail("duration", f"a climb needs a duration of at least twice its ramp ({2 * ramp_s:g} s)")
            gamma = climb_angle_for_height_change(dh, duration, ramp_s, speed_mps)
            seg = Segment("climb", duration, gamma, ramp_s)
        else:
            duration = t.quantity("duration", "time", positive=True, maximum=MAX_DURATION_S)
            dv = t.quantity("speed_change", "speed")
            if not 0.0 < speed_mps + dv <= MAX_SPEED_MPS:
                t._fail("speed_change", f"the speed after the change must stay in (0, {MAX_SPEED_MPS:g}] m/s")
            seg = Segment("speed", duration, dv, ramp_s)
            speed_mps += dv
    except ValueError as exc:
        if isinstance(exc, FgsarError):
            raise
        raise FgsarError(f"{t.where}: {exc}") from None
    t.finish()
    return seg, speed_mps


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file."""
    data, where = read_toml(path)
    top = Table(data, where)
    version = top.quantity("format_version", "count")
    if version != FORMAT_VERSION:
        top._fail("format_version", f"this fgsar reads version {FORMAT_VERSION}, the file is {version:g}")
    name = top.string("name")
    description = top.string("description", default="")

    ini = top.table("initial")
    initial = InitialState(
        lat_rad=ini.quantity("latitude", "angle", minimum=-math.pi / 2, maximum=math.pi / 2),
        lon_rad=ini.quantity("longitude", "angle", minimum=-math.pi, maximum=2 * math.pi),
        height_m=ini.quantity("altitude", "length", minimum=-1000.0, maximum=100e3),
        heading_rad=ini.quantity("heading", "angle"),
        speed_mps=ini.quantity("speed", "speed", positive=True, maximum=MAX_SPEED_MPS),
    )
    ini.finish()
    if abs(initial.lat_rad) > math.radians(89.0):
        ini._fail("latitude", "the NED profile generator needs |latitude| <= 89 deg")

    prof = top.table("profile", required=False)
    default_ramp_s = prof.quantity("ramp", "time", default=10.0, positive=True)
    prof.finish()

    segments = []
    speed = initial.speed_mps
    for t in top.array_of_tables("segment"):
        seg, speed = _segment(t, speed, default_ramp_s)
        segments.append(seg)
    duration = sum(s.duration_s for s in segments)
    if duration > MAX_DURATION_S:
        raise FgsarError(f"{where}: segment: the profile lasts {duration:g} s; expected at most {MAX_DURATION_S:g} s")

    ana = top.table("analysis", required=False)
    start = ana.quantity("window_start", "time", default=0.0, minimum=0.0)
    end = ana.quantity("window_end", "time", default=duration, positive=True)
    if not start < end <= duration + 1e-9:
        ana._fail("window_end", f"expected window_start < window_end <= the profile's {duration:g} s")
    ana.finish()

    imu_t = top.table("imu", required=False)
    imu_rate = imu_t.quantity("rate", "frequency", default=100.0, positive=True, maximum=MAX_IMU_RATE_HZ)
    imu = imu_t.model(ImuErrorModel, IMU_KEYS)
    imu_t.finish()
    baro_t = top.table("baro", required=False)
    baro = baro_t.model(BaroErrorModel, BARO_KEYS)
    baro_t.finish()
    gps = _gps(top.table("gps", required=False))
    sar = _sar(top.table("sar", required=False), duration)
    al = top.table("alignment", required=False)
    alignment = AlignmentModel(
        position_sigma_m=al.quantity("position_sigma", "length", default=AlignmentModel.position_sigma_m, minimum=0.0),
        velocity_sigma_mps=al.quantity("velocity_sigma", "speed", default=AlignmentModel.velocity_sigma_mps, minimum=0.0),
        attitude_sigma_rad=_vector(al, "attitude_sigma", "angle", AlignmentModel.attitude_sigma_rad),
    )
    al.finish()
    truth_t = top.table("truth", required=False)
    truth_rate = truth_t.quantity("rate", "frequency", default=10.0, positive=True, maximum=MAX_TRUTH_RATE_HZ)
    truth_t.finish()
    top.finish()
    ratio = imu_rate / gps.rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or abs(imu_rate / baro.rate_hz - round(imu_rate / baro.rate_hz)) > 1e-9:
        raise FgsarError(f"{where}: imu.rate_hz: the IMU rate must be a whole multiple of the GPS and baro rates")
    return Scenario(
        name=name,
        description=description,
        path=where,
        initial=initial,
        segments=tuple(segments),
        analysis_window_s=(start, end),
        imu_rate_hz=imu_rate,
        truth_rate_hz=truth_rate,
        imu=imu,
        baro=baro,
        gps=gps,
        sar=sar,
        alignment=alignment,
    )


def _vector(t: Table, name, kind, default):
    """A 3-vector given as ``name_<unit> = [x, y, z]``."""
    from fgsar.units import UNITS

    for unit, factor in UNITS[kind].items():
        key = f"{name}_{unit}"
        if key in t.data:
            raw = t.raw(key)
            if not (isinstance(raw, list) and len(raw) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in raw)):
                t._fail(key, f"expected a list of three numbers, got {raw!r}")
            return tuple(float(x) * factor for x in raw)
    if name in t.data:
        t._fail(name, "the unit is missing from the key name")
    return tuple(default)


def _lla(t: Table):
    return (
        t.quantity("latitude", "angle", minimum=-math.pi / 2, maximum=math.pi / 2),
        t.quantity("longitude", "angle", minimum=-math.pi, maximum=2 * math.pi),
        t.quantity("altitude", "length", minimum=-1000.0, maximum=100e3),
    )


def _gps(t: Table) -> GpsConfig:
    d = GpsConfig()
    errors = t.model(GpsErrorModel, GPS_KEYS)
    rate = t.quantity("rate", "frequency", default=d.rate_hz, positive=True)
    mask = t.quantity("elevation_mask", "angle", default=d.mask_rad, minimum=0.0, maximum=math.radians(60.0))
    channels = t.raw("channels", d.channels)
    if channels == "all-in-view":
        channels = None
    elif isinstance(channels, bool) or not isinstance(channels, int) or not 4 <= channels <= 24:
        t._fail("channels", f"expected a whole number of channels from 4 to 24 or \"all-in-view\", got {channels!r}")
    start = t.raw("start_time_utc", d.start_time_utc)
    if not isinstance(start, _dt.datetime) or start.tzinfo is None:
        t._fail("start_time_utc", f"expected a TOML date-time with a zone, e.g. 1999-03-01T18:00:00Z, got {start!r}")
    base = t.table("base", required=False)
    base_lla = _lla(base) if base.data else d.base_lla
    base.finish()
    lever = _vector(t, "lever_arm_b", "length", d.lever_arm_b_m)
    if errors.pseudorange_outlier_probability > 1.0:
        t._fail("pseudorange_outlier_probability",
                f"expected a probability from 0 to 1, got {errors.pseudorange_outlier_probability!r}")
    outages = []
    if "outage" in t.data:
        for ot in t.array_of_tables("outage"):
            start_s = ot.quantity("start", "time", minimum=0.0)
            duration_s = ot.quantity("duration", "time", positive=True)
            ot.finish()
            outages.append((start_s, duration_s))
    t.finish()
    return GpsConfig(errors, rate, mask, channels, start, base_lla, lever, tuple(outages))


#: Bounds of a SAR collection (a CHOICE: 100 Hz, the IMU rate, is beyond any SAR measurement
#: rate a target track needs; 100,000 samples bound the work of one collection).
MIN_SAR_INTERVAL_S = 0.01
MAX_SAR_SAMPLES_PER_COLLECTION = 100_000


def _sar(t: Table, duration_s) -> SarConfig:
    errors = t.model(SarErrorModel, SAR_KEYS)
    lever = _vector(t, "lever_arm_b", "length", (0.0, 0.0, 0.0))
    targets, looks = [], []
    if "target" in t.data:
        for tt in t.array_of_tables("target"):
            tid = tt.raw("id")
            if isinstance(tid, bool) or not isinstance(tid, int) or tid < 1:
                tt._fail("id", f"expected a positive whole number, got {tid!r}")
            if any(x.target_id == tid for x in targets):
                tt._fail("id", f"target {tid} is defined twice")
            lla = _lla(tt)
            sigma = tt.quantity("prior_sigma", "length", positive=True)
            terrain = None
            if tt.has("terrain_sigma", "length"):
                terrain = tt.quantity("terrain_sigma", "length", positive=True, maximum=1e3)
            tt.finish()
            targets.append(Target(tid, lla, sigma, terrain))
    ids = {x.target_id for x in targets}
    def target_of(lt):
        tid = lt.raw("target")
        if tid not in ids:
            lt._fail("target", f"look at undefined target {tid!r} (defined: {sorted(ids)})")
        return tid

    def add(lt, tid, time_s, count, interval):
        if count > MAX_SAR_SAMPLES_PER_COLLECTION:
            lt._fail("count" if "count" in lt.data else "rate_hz",
                     f"{count} samples in one collection; at most {MAX_SAR_SAMPLES_PER_COLLECTION}")
        if time_s + (count - 1) * interval > duration_s + 1e-9:
            lt._fail("count" if "count" in lt.data else "dwell_s", "the measurement set runs past the end of the profile")
        lt.finish()
        looks.append(Look(tid, time_s, count, interval))

    if "look" in t.data:
        for lt in t.array_of_tables("look"):
            tid = target_of(lt)
            time_s = lt.quantity("time", "time", minimum=0.0, maximum=duration_s)
            count = lt.raw("count", 1)
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                lt._fail("count", f"expected a positive whole number, got {count!r}")
            interval = lt.quantity("interval", "time", default=1.0, positive=True, minimum=MIN_SAR_INTERVAL_S)
            add(lt, tid, time_s, count, interval)
    if "collection" in t.data:
        for lt in t.array_of_tables("collection"):
            tid = target_of(lt)
            start = lt.quantity("start", "time", minimum=0.0, maximum=duration_s)
            dwell = lt.quantity("dwell", "time", minimum=0.0, maximum=duration_s)
            rate = lt.quantity("rate", "frequency", positive=True, maximum=1.0 / MIN_SAR_INTERVAL_S)
            count = math.floor(dwell * rate + 1e-9) + 1
            add(lt, tid, start, count, 1.0 / rate)
    t.finish()
    return SarConfig(errors, lever, tuple(targets), tuple(looks))
