"""GPS: nominal 24-slot constellation, receiver channel selection, and the
truth error models of the stand-alone, differential and carrier-phase receivers.

Constellation (parameters.md, "GPS constellation without an almanac file"):
the 24-slot nominal constellation of the GPS SPS Performance Standard (2001)
Table 3-1 / Kaplan Table 3.1, epoch 0000Z 1 July 1993, circular orbits of
radius 26,559.7 km at 55 deg inclination, nodal regression -4.4874e-7 deg/s,
Greenwich hour angle 18h36m14.4s at the epoch; RAANs inertial at the epoch.

Signal travel: the satellite position is taken at the transmit time found by
light-time iteration and rotated into the ECEF frame of the receive time
(Earth rotation during travel, the Sagnac term), so the geometric range is
``|r_sv - r_antenna|`` with both in the receive-time ECEF frame. The Mission
carries the *broadcast* position in that frame (true position plus the
ephemeris error, a truth state).

Error model, all in metres (each value a default of :class:`GpsErrorModel`,
with its source):

- receiver clock, two states (bias, drift): PSDs ``S_b = h0/2 c^2 = 0.009
  m^2/s`` and ``S_d = 2 pi^2 h_-2 c^2 = 0.0355 m^2/s^3`` from the TCXO Allan
  parameters of Brown & Hwang (parameters.md); initial 10 m / 0.1 m/s
  (Groves' filter start, used as the truth spread: CHOICE);
- satellite clock: Gauss-Markov, sigma 0.7 m, tau 2 h; ephemeris: Gauss-Markov
  per ECEF axis, sigma 0.4 m, tau 2 h. CHOICE: splits Groves' 1.0 m
  signal-in-space budget between clock and orbit (0.7 m each, 3-D for the
  orbit); correlation times of hours are usual (parameters.md);
- ionosphere: per satellite zenith delay Gauss-Markov, sigma 2.0 m (Groves
  zenith iono), tau 30 min (CHOICE), thin-shell obliquity at 350 km; the base
  station sees the same zenith delay plus a spatial-gradient part, a unit
  Gauss-Markov (tau 30 min) times 2 ppm of the current baseline (CHOICE: 1-2
  ppm is the usual quiet-ionosphere gradient; parameters.md says residuals
  grow with distance). Code delayed, carrier advanced;
- troposphere: per receiver zenith residual Gauss-Markov, sigma 0.2 m at sea
  level (Groves), scaled by ``exp(-h / 7 km)`` (CHOICE: one exponential
  scale height), tau 1 h (CHOICE), mapped by ``1 / sin(el)``;
- code-tracking loop: rover Gauss-Markov, sigma 1.0 m (Groves code tracking),
  tau 0.5 s (CHOICE: a 1-2 Hz loop); base station white, sigma 0.3 m (CHOICE:
  a surveyed reference receiver with a choke-ring antenna);
- carrier-phase noise: white, sigma 3 mm (parameters.md: "a few mm");
- integer ambiguities: a new arbitrary integer in [-500, 500] cycles (CHOICE:
  the value is arbitrary, only integrality matters) for every tracking arc of
  every satellite at every receiver; no cycle slips unless the scenario asks
  (``cycle_slip_rate_per_h``: rover slips of a random non-zero integer up to
  ``cycle_slip_max_cycles``, recorded in the truth).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from fgsar.constants import C_MPS, L1_HZ, L1_WAVELENGTH_M  # noqa: F401  (re-exported)
from fgsar.models import earth

ALMANAC_EPOCH = datetime(1993, 7, 1, tzinfo=UTC)
ORBIT_RADIUS_M = 26_559_700.0
INCLINATION_RAD = np.radians(55.0)
NODAL_RATE_RPS = np.radians(-4.4874e-7)
GHA_EPOCH_RAD = np.radians((18.0 + 36.0 / 60.0 + 14.4 / 3600.0) * 15.0)
MEAN_MOTION_RPS = np.sqrt(earth.GM_M3PS2 / ORBIT_RADIUS_M**3)

_PLANES = {
    "A": (272.847, (268.126, 161.786, 11.676, 41.806)),
    "B": (332.847, (80.956, 173.336, 309.976, 204.376)),
    "C": (32.847, (111.876, 11.796, 339.666, 241.556)),
    "D": (92.847, (135.226, 265.446, 35.156, 167.356)),
    "E": (152.847, (197.046, 302.596, 66.066, 333.686)),
    "F": (212.847, (238.886, 345.226, 105.206, 135.346)),
}
#: Slot names in id order: satellite id k (1..24) is SLOT_NAMES[k - 1].
SLOT_NAMES = tuple(f"{p}{i + 1}" for p in _PLANES for i in range(4))
_RAAN0 = np.radians([_PLANES[p][0] for p in _PLANES for _ in range(4)])
_U0 = np.radians([u for p in _PLANES for u in _PLANES[p][1]])
N_SATELLITES = 24


def satellite_states_ecef(t_epoch_s):
    """True ECEF positions and velocities of the 24 slots.

    Parameters
    ----------
    t_epoch_s : array_like, shape (n,) or (n, 24)
        Seconds since the almanac epoch (0000Z 1 July 1993); with shape
        (n, 24), column k is the time at which satellite k is evaluated.

    Returns
    -------
    r_e, v_e : ndarray, shape (n, 24, 3)
        Position (m) and velocity relative to ECEF (m/s).
    """
    t = np.atleast_1d(np.asarray(t_epoch_s, dtype=float))
    if t.ndim == 1:
        t = t[:, None]
    raan = _RAAN0[None] + NODAL_RATE_RPS * t
    u = _U0[None] + MEAN_MOTION_RPS * t
    lon_node = raan - (GHA_EPOCH_RAD + earth.OMEGA_IE_RPS * t)  # node longitude in ECEF
    dlon = NODAL_RATE_RPS - earth.OMEGA_IE_RPS
    ci, si = np.cos(INCLINATION_RAD), np.sin(INCLINATION_RAD)
    cu, su = np.cos(u), np.sin(u)
    co, so = np.cos(lon_node), np.sin(lon_node)
    a = ORBIT_RADIUS_M
    r = a * np.stack([co * cu - so * su * ci, so * cu + co * su * ci, su * si], axis=-1)
    n = MEAN_MOTION_RPS
    v = a * np.stack(
        [
            -so * dlon * cu - co * su * n - (co * dlon * su + so * cu * n) * ci,
            co * dlon * cu - so * su * n + (-so * dlon * su + co * cu * n) * ci,
            cu * n * si,
        ],
        axis=-1,
    )
    return r, v


def _rot_z_apply(angle, vec):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack(
        [c * vec[..., 0] - s * vec[..., 1], s * vec[..., 0] + c * vec[..., 1], vec[..., 2]], axis=-1
    )


def signal_geometry(t_epoch_s, r_rx_e):
    """Satellite positions at transmit time, in the receive-time ECEF frame.

    Parameters
    ----------
    t_epoch_s : ndarray, shape (n,)  receive times since the almanac epoch (s)
    r_rx_e : ndarray, shape (n, 3)  receiver (antenna) positions (m)

    Returns
    -------
    r_sv_e : ndarray, shape (n, 24, 3)  satellite positions (m)
    range_m : ndarray, shape (n, 24)  geometric ranges (m)
    """
    t = np.asarray(t_epoch_s, dtype=float)
    r_rx = np.asarray(r_rx_e, dtype=float)[:, None, :]
    tau = np.full((t.size, N_SATELLITES), 0.07)
    for _ in range(4):  # converges to well below 1e-12 s
        r_tx, _ = satellite_states_ecef(t[:, None] - tau)
        r_sv = _rot_z_apply(-earth.OMEGA_IE_RPS * tau, r_tx)
        rng = np.linalg.norm(r_sv - r_rx, axis=-1)
        tau = rng / C_MPS
    return r_sv, rng


def elevation(r_sv_e, r_rx_e):
    """Elevation angles (rad) of satellites seen from receivers, shape (n, m)."""
    lla = earth.ecef_to_geodetic(r_rx_e)
    c_en = earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])
    los = r_sv_e - r_rx_e[:, None, :]
    los /= np.linalg.norm(los, axis=-1, keepdims=True)
    down = np.einsum("nj,nmj->nm", c_en[:, :, 2], los)
    return np.arcsin(np.clip(-down, -1.0, 1.0))


def gdop(r_sv_e, r_rx_e):
    """Geometric dilution of precision for satellite sets, shape (...).

    ``r_sv_e`` (..., k, 3), ``r_rx_e`` (..., 3). GDOP = sqrt(trace((H'H)^-1)),
    ``H = [-u, 1]``.
    """
    los = r_sv_e - r_rx_e[..., None, :]
    u = los / np.linalg.norm(los, axis=-1, keepdims=True)
    h = np.concatenate([-u, np.ones(u.shape[:-1] + (1,))], axis=-1)
    hth = np.einsum("...ki,...kj->...ij", h, h)
    with np.errstate(invalid="ignore"):
        det = np.linalg.det(hth)
    out = np.full(hth.shape[:-2], np.inf)
    ok = np.abs(det) > 1e-12
    out[ok] = np.sqrt(np.trace(np.linalg.inv(hth[ok]), axis1=-2, axis2=-1))
    return out


def select_channels(r_sv_e, r_rx_e, visible, channels):
    """Satellites tracked at each epoch.

    With ``channels`` given, the subset of that size with the lowest GDOP among
    the visible satellites (the paper's four-channel receiver); with
    ``channels=None``, all visible satellites (all-in-view).

    Returns
    -------
    ids : ndarray of int, shape (n, width)
        Satellite indices (0-based slot index), -1 in unused channels. A
        satellite keeps its channel while it is tracked (as in a receiver);
        a new one takes a free channel.
    """
    n = visible.shape[0]
    if channels is None:
        width = int(visible.sum(axis=1).max())
        ids = np.full((n, width), -1, dtype=int)
        for i in range(n):
            v = np.flatnonzero(visible[i])
            ids[i, : v.size] = v
        return _stable_channels(ids)
    ids = np.full((n, channels), -1, dtype=int)
    masks, inverse = np.unique(visible, axis=0, return_inverse=True)
    for g, mask in enumerate(masks):
        epochs = np.flatnonzero(inverse.ravel() == g)
        vis = np.flatnonzero(mask)
        if vis.size < channels:
            raise ValueError(
                f"only {vis.size} satellites above the mask at t index {epochs[0]}; "
                f"a {channels}-channel receiver needs {channels}"
            )
        combos = np.array(list(itertools.combinations(vis, channels)))  # (c, k)
        sv = r_sv_e[epochs][:, combos]  # (e, c, k, 3)
        d = gdop(sv, r_rx_e[epochs][:, None, :])  # (e, c)
        ids[epochs] = combos[np.argmin(d, axis=1)]
    return _stable_channels(ids)


def _stable_channels(ids):
    """Reorder each epoch's channels so that continuing satellites keep their channel."""
    out = ids.copy()
    for i in range(1, ids.shape[0]):
        prev = out[i - 1]
        now = [s for s in ids[i] if s >= 0]
        row = np.full(ids.shape[1], -1, dtype=ids.dtype)
        for c, sv in enumerate(prev):
            if sv >= 0 and sv in now:
                row[c] = sv
        free = [c for c in range(ids.shape[1]) if row[c] < 0]
        for sv in now:
            if sv not in row:
                row[free.pop(0)] = sv
        out[i] = row
    return out


@dataclass(frozen=True)
class GpsErrorModel:
    """Truth error model of the GPS receivers (SI units); sources in the module docstring."""

    clock_bias_psd_m2ps: float = 0.009
    clock_drift_psd_m2ps3: float = 0.0355
    clock_bias0_sigma_m: float = 10.0
    clock_drift0_sigma_mps: float = 0.1
    sv_clock_sigma_m: float = 0.7
    sv_clock_tau_s: float = 7200.0
    ephemeris_sigma_m: float = 0.4
    ephemeris_tau_s: float = 7200.0
    iono_zenith_sigma_m: float = 2.0
    iono_tau_s: float = 1800.0
    iono_gradient_sigma: float = 2e-6
    tropo_zenith_sigma_m: float = 0.2
    tropo_scale_height_m: float = 7000.0
    tropo_tau_s: float = 3600.0
    code_loop_sigma_m: float = 1.0
    code_loop_tau_s: float = 0.5
    base_code_sigma_m: float = 0.3
    carrier_phase_sigma_m: float = 0.003
    ambiguity_range_cycles: int = 500
    #: Cycle slips of the rover carrier phase, per tracked satellite (1/s); 0 (off)
    #: by default, for the reliability work. Each slip adds a non-zero integer of at
    #: most ``cycle_slip_max_cycles`` cycles from its epoch on.
    cycle_slip_rate_per_s: float = 0.0
    cycle_slip_max_cycles: int = 10
    #: Pseudorange outliers of the rover, for the reliability work: each rover pseudorange is
    #: an outlier with this probability (0, off, by default) and then carries an extra
    #: error drawn from N(0, pseudorange_outlier_sigma_m^2) (a CHOICE: 30 m, "a few tens of
    #: metres" as in the reliability issue; multipath or a tracking fault).
    pseudorange_outlier_probability: float = 0.0
    pseudorange_outlier_sigma_m: float = 30.0
