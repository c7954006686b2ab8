"""Scenario + receiver + seed -> Mission (what the aircraft records) + Truth.

Random streams are separated by sensor (``numpy.random.default_rng([seed,
stream])``), so the same seed gives the same IMU, baro, clock, satellite and
atmosphere realisations for every receiver: the three receivers are compared
on common random numbers, as a Monte Carlo study should. The result is
reproducible bit for bit for a given scenario, receiver and seed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from fgsar.data.mission import (
    Alignment,
    BaroData,
    GnssData,
    ImuData,
    Mission,
    ReceiverObs,
    SarData,
    SensorSpec,
    TargetPriors,
    Truth,
)
from fgsar.errors import FgsarError
from fgsar.models import earth, processes
from fgsar.models.measurements import iono_obliquity, tropo_mapping
from fgsar.scenario import Scenario
from fgsar.simulation.sensors import baro as baro_mod
from fgsar.simulation.sensors import gps as gps_mod
from fgsar.simulation.sensors import imu as imu_mod
from fgsar.simulation.sensors import sar as sar_mod

# Append new streams at the end: a stream's index is part of its seed.
_STREAMS = ("imu", "baro", "clock", "sv", "iono", "tropo", "code", "base", "phase", "ambiguity", "sar", "align", "target", "slip", "outlier", "terrain")


def _rngs(seed: int):
    return {name: np.random.default_rng([int(seed), k]) for k, name in enumerate(_STREAMS)}


def _ideal(scenario: Scenario):
    """The profile and its ideal IMU (deterministic: shared by all runs of a scenario)."""
    return _ideal_cached(scenario.initial, scenario.segments, scenario.imu_rate_hz)


@functools.lru_cache(maxsize=4)
def _ideal_cached(initial, segments, imu_rate_hz):
    from fgsar.scenario.profile import FlightProfile

    profile = FlightProfile(initial, segments)
    return profile, profile.ideal_imu(imu_rate_hz)


@dataclass
class SimulationReport:
    """What the simulator has to say: SAR looks skipped for coverage, and so on."""

    skipped_looks: list


def _antenna(kin, lever_b):
    """Antenna position and velocity for a body-frame lever arm."""
    lever_b = np.asarray(lever_b, dtype=float)
    r_a = kin.r_e + np.einsum("nij,j->ni", kin.C_eb, lever_b)
    w_eb_b = kin.omega_ib_b - np.einsum("nji,j->ni", kin.C_eb, earth.OMEGA_IE_E)
    v_a = kin.v_e + np.einsum("nij,nj->ni", kin.C_eb, np.cross(w_eb_b, lever_b))
    return r_a, v_a


def _ambiguities(rng, tracked, range_cycles):
    """A new integer for every tracking arc: tracked (n, 24) bool -> (n, 24) int."""
    n, m = tracked.shape
    start = tracked & ~np.vstack([np.zeros((1, m), bool), tracked[:-1]])
    arc = np.cumsum(start, axis=0)  # arc number per satellite
    draws = rng.integers(-range_cycles, range_cycles + 1, size=(n + 1, m))
    return np.where(tracked, draws[arc, np.arange(m)], 0)


def _cycle_slips(rng, tracked, t_s, rate_per_s, max_cycles):
    """Slip events (epoch index, satellite index, integer jump) for continuing tracks."""
    if rate_per_s <= 0.0:
        return np.zeros((0, 3), dtype=np.int64)
    dt = np.diff(t_s)[:, None]
    cont = tracked[1:] & tracked[:-1]
    hit = cont & (rng.random(cont.shape) < rate_per_s * dt)
    k, sv = np.nonzero(hit)
    mag = rng.integers(1, max_cycles + 1, size=k.size)
    sign = np.where(rng.random(k.size) < 0.5, -1, 1)
    return np.stack([k + 1, sv, sign * mag], axis=1).astype(np.int64)


def simulate(scenario: Scenario, receiver: str, seed: int, all_in_view: bool = False):
    """Simulate one run.

    Parameters
    ----------
    scenario : Scenario
    receiver : {"sgps", "dgps", "cpgps"}
    seed : int
    all_in_view : bool
        Track every satellite above the mask instead of the best-GDOP four.

    Returns
    -------
    mission : Mission
    truth : Truth
    report : SimulationReport
    """
    if receiver not in ("sgps", "dgps", "cpgps"):
        raise FgsarError(f"receiver: expected sgps, dgps or cpgps, got {receiver!r}")
    rngs = _rngs(seed)
    profile, ideal = _ideal(scenario)
    T = profile.duration_s

    # ---------------------------------------------------------------- IMU
    dtheta, dv, imu_err = imu_mod.corrupt(scenario.imu, rngs["imu"], ideal.t_s, ideal.dtheta_b, ideal.dv_b)
    imu = ImuData(ideal.t_s.copy(), dtheta, dv)

    # -------------------------------------------------------------- truth
    n_truth = int(np.floor(T * scenario.truth_rate_hz + 1e-9))
    t_truth = np.arange(n_truth + 1) / scenario.truth_rate_hz
    kin_truth = profile.kinematics(t_truth)

    # --------------------------------------------------------------- baro
    b = scenario.baro
    t_baro = np.arange(int(np.floor(T * b.rate_hz + 1e-9)) + 1) / b.rate_hz
    h_baro = profile.kinematics(t_baro).lla[:, 2]
    alt, baro_gm = baro_mod.measure(b, rngs["baro"], t_baro, h_baro)
    baro = BaroData(t_baro, alt)

    # ---------------------------------------------------------------- GPS
    g = scenario.gps
    e = g.errors
    t_gps = np.arange(int(np.floor(T * g.rate_hz + 1e-9)) + 1) / g.rate_hz
    n = t_gps.size
    kin_gps = profile.kinematics(t_gps)
    r_ant, _ = _antenna(kin_gps, g.lever_arm_b_m)
    t_epoch = (g.start_time_utc - gps_mod.ALMANAC_EPOCH).total_seconds() + t_gps
    sv_true, rng_true = gps_mod.signal_geometry(t_epoch, r_ant)
    el = gps_mod.elevation(sv_true, r_ant)
    visible = el >= g.mask_rad
    differential = receiver in ("dgps", "cpgps")
    r_base = earth.geodetic_to_ecef(np.array(g.base_lla))
    base_rep = np.broadcast_to(r_base, (n, 3))
    sv_base, rng_base = gps_mod.signal_geometry(t_epoch, base_rep)
    el_base = gps_mod.elevation(sv_base, base_rep)
    if differential:
        visible &= el_base >= g.mask_rad
    channels = None if all_in_view else g.channels  # None in the scenario: all in view
    try:
        idx = gps_mod.select_channels(sv_true, r_ant, visible, channels)
    except ValueError as exc:
        raise FgsarError(f"{scenario.path}: gps: {exc}") from None
    for start_s, duration_s in g.outages:  # nothing tracked: the receiver loses lock on every satellite
        idx[(t_gps >= start_s) & (t_gps < start_s + duration_s)] = -1
    used = idx >= 0
    rows = np.arange(n)[:, None]
    sel = np.where(used, idx, 0)

    # Error processes for all 24 satellites (same draws whatever the receiver).
    clock = processes.clock_two_state(
        rngs["clock"], t_gps, e.clock_bias_psd_m2ps, e.clock_drift_psd_m2ps3, 2, e.clock_bias0_sigma_m, e.clock_drift0_sigma_mps
    )  # run 0 rover, run 1 base
    sv_clk = processes.gauss_markov(rngs["sv"], t_gps, np.full(24, e.sv_clock_sigma_m), e.sv_clock_tau_s, 1)[0]
    eph = processes.gauss_markov(rngs["sv"], t_gps, np.full(72, e.ephemeris_sigma_m), e.ephemeris_tau_s, 1)[0].reshape(n, 24, 3)
    iono_z = processes.gauss_markov(rngs["iono"], t_gps, np.full(24, e.iono_zenith_sigma_m), e.iono_tau_s, 1)[0]
    baseline_m = np.linalg.norm(r_ant - r_base, axis=1)
    iono_d = processes.gauss_markov(rngs["iono"], t_gps, np.ones(24), e.iono_tau_s, 1)[0]
    iono_d *= e.iono_gradient_sigma * baseline_m[:, None]
    tropo_z = processes.gauss_markov(rngs["tropo"], t_gps, np.full(2, e.tropo_zenith_sigma_m), e.tropo_tau_s, 1)[0]
    code = processes.gauss_markov(rngs["code"], t_gps, np.full(24, e.code_loop_sigma_m), e.code_loop_tau_s, 1)[0]
    base_code = rngs["base"].standard_normal((n, 24)) * e.base_code_sigma_m
    phase_noise = rngs["phase"].standard_normal((2, n, 24)) * e.carrier_phase_sigma_m

    h_rover = earth.ecef_to_geodetic(r_ant)[:, 2]
    tropo_r = tropo_z[:, 0:1] * np.exp(-np.maximum(h_rover, 0.0) / e.tropo_scale_height_m)[:, None] * tropo_mapping(np.maximum(el, 0.05))
    tropo_b = tropo_z[:, 1:2] * np.exp(-max(g.base_lla[2], 0.0) / e.tropo_scale_height_m) * tropo_mapping(np.maximum(el_base, 0.05))
    iono_r = iono_obliquity(el, h_rover[:, None]) * iono_z
    iono_b = iono_obliquity(el_base, g.base_lla[2]) * (iono_z + iono_d)

    sv_bc = sv_true + eph  # broadcast positions (rover geometry)
    sv_bc_base = sv_base + eph
    eph_range_r = rng_true - np.linalg.norm(sv_bc - r_ant[:, None], axis=-1)
    eph_range_b = rng_base - np.linalg.norm(sv_bc_base - r_base, axis=-1)

    tracked = np.zeros((n, 24), bool)
    tracked[rows, sel] = used
    lam = gps_mod.L1_WAVELENGTH_M
    amb_r = _ambiguities(rngs["ambiguity"], tracked, e.ambiguity_range_cycles)
    amb_b = _ambiguities(rngs["ambiguity"], tracked, e.ambiguity_range_cycles)
    slips = _cycle_slips(rngs["slip"], tracked, t_gps, e.cycle_slip_rate_per_s, e.cycle_slip_max_cycles)
    for k, sv, jump in slips:
        amb_r[k:, sv] += jump * tracked[k:, sv]

    outlier = np.zeros((n, 24))
    if e.pseudorange_outlier_probability > 0.0:
        hit = rngs["outlier"].random((n, 24)) < e.pseudorange_outlier_probability
        outlier = np.where(hit, rngs["outlier"].standard_normal((n, 24)) * e.pseudorange_outlier_sigma_m, 0.0)
    pr_r = rng_true + clock[0, :, :1] + sv_clk + iono_r + tropo_r + code + outlier
    pr_b = rng_base + clock[1, :, :1] + sv_clk + iono_b + tropo_b + base_code
    cp_r = rng_true + clock[0, :, :1] + sv_clk - iono_r + tropo_r + lam * amb_r + phase_noise[0]
    cp_b = rng_base + clock[1, :, :1] + sv_clk - iono_b + tropo_b + lam * amb_b + phase_noise[1]

    def pick(a, fill=np.nan):
        out = a[rows, sel]
        mask = used if out.ndim == 2 else used[..., None]
        return np.where(mask, out, fill)

    sv_id = np.where(used, idx + 1, 0).astype(np.int16)
    carrier = receiver == "cpgps"
    rover = ReceiverObs(pick(pr_r), pick(cp_r) if carrier else np.full(sv_id.shape, np.nan), pick(sv_bc))
    base = None
    if differential:
        base = ReceiverObs(pick(pr_b), pick(cp_b) if carrier else np.full(sv_id.shape, np.nan), pick(sv_bc_base))
    gnss = GnssData(t_gps, sv_id, rover, base, r_base.copy() if differential else None)

    # ---------------------------------------------------------------- SAR
    s = scenario.sar
    targets_e = {tg.target_id: earth.geodetic_to_ecef(np.array(tg.lla)) for tg in s.targets}
    # One draw of the random biases per collection, held over its samples (sensors/sar.py).
    biases = sar_mod.draw_errors(s.errors, rngs["sar"], len(s.looks))
    look_t, look_id, look_c, skipped = [], [], [], []
    for c, lk in enumerate(s.looks):
        look_t.extend(lk.time_s + np.arange(lk.count) * lk.interval_s)
        look_id.extend([lk.target_id] * lk.count)
        look_c.extend([c] * lk.count)
    look_t = np.array(look_t, dtype=float)
    look_id = np.array(look_id, dtype=np.int32)
    look_c = np.array(look_c, dtype=np.int32)
    order = np.argsort(look_t, kind="stable")  # collections may interleave (several targets)
    look_t, look_id, look_c = look_t[order], look_id[order], look_c[order]
    keep = np.ones(look_t.size, bool)
    if look_t.size:
        kin_sar = profile.kinematics(look_t)
        r_sa, v_sa = _antenna(kin_sar, s.lever_arm_b_m)
        r_t = np.array([targets_e[int(i)] for i in look_id]).reshape(-1, 3)
        keep = sar_mod.in_coverage(s.errors, r_sa, kin_sar.C_eb, r_t)
        for c, lk in enumerate(s.looks):
            out = (look_c == c) & ~keep
            if out.any():
                skipped.append(f"SAR collection {c} (target {lk.target_id}, {lk.time_s:g} s): {int(out.sum())} of "
                               f"{lk.count} samples outside coverage and skipped (first at "
                               f"{look_t[out][0]:g} s: {sar_mod.coverage(s.errors, r_sa[out][0], kin_sar.C_eb[out][0], r_t[out][0])})")
        geo_r, geo_rd = sar_mod.geometry(r_sa, v_sa, r_t)
    else:
        geo_r = geo_rd = np.zeros(0)
    meas_r, meas_rd, v_r, v_rd = sar_mod.measure(s.errors, biases[look_c], rngs["sar"], geo_r, geo_rd)
    sar = SarData(look_t[keep], look_id[keep], meas_r[keep], meas_rd[keep], look_c[keep])

    # Target priors: truth plus a draw from the prior, per NED axis.
    ids = np.array([tg.target_id for tg in s.targets], dtype=np.int32)
    prior_pos, prior_cov, true_pos = [], [], []
    for tg in s.targets:
        c_en = earth.ned_to_ecef_matrix(tg.lla[0], tg.lla[1])
        cov = c_en @ np.diag(np.full(3, tg.prior_sigma_m**2)) @ c_en.T
        err_n = rngs["target"].standard_normal(3) * tg.prior_sigma_m
        true_pos.append(targets_e[tg.target_id])
        prior_pos.append(targets_e[tg.target_id] + c_en @ err_n)
        prior_cov.append(cov)
    # Terrain heights (a DTED-class map) where the scenario gives their error: the true height
    # above the ellipsoid plus one draw of the map's error (its own stream, so adding a map
    # changes no other draw).
    terrain_h = terrain_sig = None
    if any(tg.terrain_sigma_m is not None for tg in s.targets):
        terrain_sig = np.array([np.nan if tg.terrain_sigma_m is None else tg.terrain_sigma_m for tg in s.targets])
        terrain_h = np.array([tg.lla[2] for tg in s.targets]) + rngs["terrain"].standard_normal(ids.size) * np.nan_to_num(terrain_sig)
        terrain_h[np.isnan(terrain_sig)] = np.nan
    targets = TargetPriors(ids, np.array(prior_pos).reshape(-1, 3), np.array(prior_cov).reshape(-1, 3, 3),
                           terrain_h, terrain_sig)

    # ---------------------------------------------------------- alignment
    al = scenario.alignment
    k0 = profile.kinematics([0.0])
    c_en0 = earth.ned_to_ecef_matrix(k0.lla[0, 0], k0.lla[0, 1])
    ra = rngs["align"]
    dp_n = ra.standard_normal(3) * al.position_sigma_m
    dv_n = ra.standard_normal(3) * al.velocity_sigma_mps
    psi_n = ra.standard_normal(3) * np.asarray(al.attitude_sigma_rad)
    c_eb0 = c_en0 @ Rotation.from_rotvec(psi_n).as_matrix() @ k0.C_nb[0]
    alignment = Alignment(
        0.0,
        k0.r_e[0] + c_en0 @ dp_n,
        k0.v_e[0] + c_en0 @ dv_n,
        c_eb0,
        np.full(3, al.position_sigma_m),
        np.full(3, al.velocity_sigma_mps),
        np.asarray(al.attitude_sigma_rad, dtype=float),
    )

    # --------------------------------------------------------------- spec
    im = scenario.imu
    spec = SensorSpec(
        imu_rate_hz=scenario.imu_rate_hz,
        gyro_arw_rad_per_rts=im.gyro_arw_rad_per_rts,
        gyro_bias_sigma_rps=float(np.hypot(im.gyro_turn_on_sigma_rps, im.gyro_gm_sigma_rps)),
        gyro_bias_tau_s=im.gyro_gm_tau_s,
        accel_vrw_mps_per_rts=im.accel_vrw_mps_per_rts,
        accel_bias_sigma_mps2=float(np.hypot(im.accel_turn_on_sigma_mps2, im.accel_gm_sigma_mps2)),
        accel_bias_tau_s=im.accel_gm_tau_s,
        baro_rate_hz=b.rate_hz,
        baro_gm_sigma_m=b.gm_sigma_m,
        baro_gm_tau_s=b.gm_tau_s,
        baro_noise_sigma_m=b.noise_sigma_m,
        gps_rate_hz=g.rate_hz,
        pseudorange_sigma_m=e.code_loop_sigma_m,
        base_pseudorange_sigma_m=e.base_code_sigma_m,
        pseudorange_correlation_time_s=e.iono_tau_s,
        sv_clock_sigma_m=e.sv_clock_sigma_m,
        ephemeris_sigma_m=e.ephemeris_sigma_m,
        iono_zenith_sigma_m=e.iono_zenith_sigma_m,
        iono_gradient_sigma=e.iono_gradient_sigma,
        tropo_zenith_sigma_m=e.tropo_zenith_sigma_m,
        tropo_scale_height_m=e.tropo_scale_height_m,
        tropo_tau_s=e.tropo_tau_s,
        carrier_phase_sigma_m=e.carrier_phase_sigma_m,
        wavelength_m=lam,
        clock_bias_psd_m2ps=e.clock_bias_psd_m2ps,
        clock_drift_psd_m2ps3=e.clock_drift_psd_m2ps3,
        clock_bias0_sigma_m=e.clock_bias0_sigma_m,
        clock_drift0_sigma_mps=e.clock_drift0_sigma_mps,
        sar_range_sigma_m=s.errors.range_noise_sigma_m,
        sar_range_rate_sigma_mps=s.errors.range_rate_noise_sigma_mps,
        sar_range_bias_sigma_m=s.errors.range_clock_sigma_m,
        sar_range_rate_bias_sigma_mps=s.errors.doppler_sigma_mps,
        sar_propagation_speed_sigma=s.errors.propagation_speed_sigma,
        sar_frequency_sigma=s.errors.frequency_sigma,
        gps_lever_arm_b_m=np.asarray(g.lever_arm_b_m, dtype=float),
        sar_lever_arm_b_m=np.asarray(s.lever_arm_b_m, dtype=float),
        pseudorange_noise_correlation_s=e.code_loop_tau_s,
        gyro_scale_factor_sigma=im.gyro_scale_factor_sigma,
        gyro_misalignment_sigma_rad=im.gyro_misalignment_sigma_rad,
        accel_scale_factor_sigma=im.accel_scale_factor_sigma,
        accel_misalignment_sigma_rad=im.accel_misalignment_sigma_rad,
    )
    mission = Mission(
        name=scenario.name,
        receiver=receiver,
        start_time_utc=g.start_time_utc.isoformat(),
        imu=imu,
        baro=baro,
        gnss=gnss,
        sar=sar,
        targets=targets,
        alignment=alignment,
        spec=spec,
    )

    pick0 = lambda a: pick(a, 0.0)  # noqa: E731
    truth = Truth(
        seed=int(seed),
        nav_time_s=t_truth,
        nav_position_e_m=kin_truth.r_e,
        nav_velocity_e_mps=kin_truth.v_e,
        nav_C_eb=kin_truth.C_eb,
        imu_gyro_turn_on_rps=imu_err.gyro_turn_on_rps,
        imu_accel_turn_on_mps2=imu_err.accel_turn_on_mps2,
        imu_gyro_matrix=imu_err.gyro_matrix,
        imu_accel_matrix=imu_err.accel_matrix,
        imu_gm_time_s=0.5 * (ideal.t_s[1:] + ideal.t_s[:-1])[:: int(round(scenario.imu_rate_hz))],
        imu_gyro_gm_rps=imu_err.gyro_gm_rps[:: int(round(scenario.imu_rate_hz))],
        imu_accel_gm_mps2=imu_err.accel_gm_mps2[:: int(round(scenario.imu_rate_hz))],
        baro_gm_error_m=baro_gm,
        gnss_range_m=pick0(rng_true),
        gnss_clock_m=clock[0],
        gnss_sv_clock_m=pick0(sv_clk),
        gnss_ephemeris_e_m=pick(eph, 0.0),
        gnss_ephemeris_range_m=pick0(eph_range_r),
        gnss_iono_m=pick0(iono_r),
        gnss_tropo_m=pick0(tropo_r),
        gnss_code_m=pick0(code),
        gnss_phase_noise_m=pick0(phase_noise[0]),
        gnss_ambiguity_cycles=pick(amb_r, 0).astype(np.int64),
        base_range_m=pick0(rng_base) if differential else None,
        base_clock_m=clock[1] if differential else None,
        base_iono_m=pick0(iono_b) if differential else None,
        base_tropo_m=pick0(tropo_b) if differential else None,
        base_code_m=pick0(base_code) if differential else None,
        base_phase_noise_m=pick0(phase_noise[1]) if differential else None,
        base_ambiguity_cycles=pick(amb_b, 0).astype(np.int64) if differential else None,
        base_ephemeris_range_m=pick0(eph_range_b) if differential else None,
        gnss_cycle_slips=np.array([[k, sv + 1, j] for k, sv, j in slips], dtype=np.int64).reshape(-1, 3),
        gnss_outlier_m=pick0(outlier),
        sar_biases=np.asarray(biases).reshape(-1, 4),
        sar_range_noise_m=v_r[keep] if np.ndim(v_r) else np.zeros(0),
        sar_range_rate_noise_mps=v_rd[keep] if np.ndim(v_rd) else np.zeros(0),
        sar_geometric_range_m=geo_r[keep],
        sar_geometric_range_rate_mps=geo_rd[keep],
        target_id=ids,
        target_position_e_m=np.array(true_pos).reshape(-1, 3),
        alignment_position_error_n_m=dp_n,
        alignment_velocity_error_n_mps=dv_n,
        alignment_attitude_error_n_rad=psi_n,
    )
    return mission, truth, SimulationReport(skipped)
