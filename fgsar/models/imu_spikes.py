"""Spikes in the IMU's increments, found and repaired before an estimator integrates them.

One increment far from its neighbours (a data-bus bit flip, a dropped or doubled frame, a
recording glitch) is integrated by every estimator into a velocity or attitude step that the
rest of the mission pays for: one accelerometer increment +1 m/s (100 m/s^2 over 10 ms) put the
targets of the EKF, the batch smoother and iSAM2 118-159 m off, and +5 m/s put iSAM2's 714 m off,
while their gates saw nothing they could act on (``docs/design-notes.md``). Such a fault is plain
in the IMU's own stream: an aircraft's specific force and body rate change smoothly at 100 Hz.

The test, per axis, of specific force ``dv/dt`` and body rate ``dtheta/dt``: a sample farther
than a threshold from the median of the ``2 * HALF_WINDOW_SAMPLES + 1`` samples around it
(truncated at the data's ends) is a spike, and its failing axes are replaced by that median.
The median follows a step or a ramp exactly (a manoeuvre's onset is never a spike) and stays at
the neighbours' value while up to ``HALF_WINDOW_SAMPLES`` samples of the window are bad.
The threshold is the larger of a physical floor and ``SPIKE_NOISE_SIGMAS`` times the sensor's
white noise per sample (the Mission's ``SensorSpec``), so a noisy IMU is not repaired into a
smooth one. Clean missions: ``benchmarks/results/dev-imu-spikes.json``.

A burst, longer than the median can hold (5 to ``BURST_MAX_SAMPLES`` samples: a corrupt stretch
of frames), is found by its edges instead: the stream jumps by more than the threshold between
two adjacent samples and jumps back by about as much (``BURST_EDGE_AGREEMENT``) later; the samples
between lose the two jumps' mean, each fitted with a line through the samples beside it (the
airframe's own change across the edge is the line's), so what the airframe did is kept. A jump with no
jump back (a sensor's new bias), a burst that fades in under the floors, or one longer than
``BURST_MAX_SAMPLES`` is left to the estimators' screens (the batch's IMU screen, the online IMU
watch, the EKF's majority rule). ``benchmarks/probe_imu_bursts_fresh.py`` (the first try, its
offset the jumps' mean: ``probe_imu_bursts``).

The test uses ``HALF_WINDOW_SAMPLES`` samples after each one, a latency of 40 ms at 100 Hz that a
real-time system pays (the online estimators run from a Mission use them; the live estimator
screens what it has been fed, the last samples of each interval with a window truncated there).
"""

from __future__ import annotations

import numpy as np

G0_MPS2 = 9.80665
#: Half-width of the median window, in samples (a CHOICE: 9 samples, 90 ms at 100 Hz; robust to
#: up to 4 bad samples in a row, short against any manoeuvre).
HALF_WINDOW_SAMPLES = 4
#: Physical floors of the test (CHOICES): 4 g of specific force and 1 rad/s (57 deg/s) of body
#: rate away from the window's median within one sample. Far beyond a manoeuvre's change in
#: 10-40 ms (fighter g-onset rates are below ~15 g/s, i.e. 0.6 g in 40 ms; roll accelerations
#: below ~10 rad/s^2), above a touchdown's or turbulence's transient as a navigation-grade
#: IMU's 10 ms increment sees it, and far below the Mission check's 100 g / 30 rad/s.
SPIKE_FLOOR_SPECIFIC_FORCE_MPS2 = 4.0 * G0_MPS2
SPIKE_FLOOR_BODY_RATE_RPS = 1.0
#: Multiple of the white noise per sample below which no sample is a spike (a CHOICE: 20 sigmas,
#: never reached by Gaussian noise in any mission length).
SPIKE_NOISE_SIGMAS = 20.0
#: Bursts (longer than ``HALF_WINDOW_SAMPLES``, which the median follows): the stream jumps by more
#: than the threshold from one sample to the next (no airframe does, by the floors' argument) and
#: jumps back by about as much within ``BURST_MAX_SAMPLES`` (a CHOICE: 1 s at 100 Hz, a corrupt
#: stretch of frames rather than a sensor's new bias, which has no edge back); "about": the two
#: jumps' sum within ``BURST_EDGE_AGREEMENT`` of the first's size (a CHOICE, 0.25: far wider
#: than the noise of two differences, narrower than a second fault's step).
BURST_MAX_SAMPLES = 100
BURST_EDGE_AGREEMENT = 0.25


def thresholds(spec, dt_s):
    """(body rate rad/s, specific force m/s^2) thresholds for samples of step ``dt_s``."""
    return (max(SPIKE_FLOOR_BODY_RATE_RPS, SPIKE_NOISE_SIGMAS * spec.gyro_arw_rad_per_rts / np.sqrt(dt_s)),
            max(SPIKE_FLOOR_SPECIFIC_FORCE_MPS2, SPIKE_NOISE_SIGMAS * spec.accel_vrw_mps_per_rts / np.sqrt(dt_s)))


def _repair(rate, limit, start=0):
    """Spikes of ``rate`` (..., n, 3) at samples ``start`` on; returns (index tuples, medians) of
    the failing axes. Only a sample near an adjacent difference above ``limit / h`` can be a
    spike (a sample ``limit`` above its window's median is that much above some sample of the
    window, at most ``h`` adjacent differences away), so medians are taken there only."""
    h = HALF_WINDOW_SAMPLES
    n = rate.shape[-2]
    lo = max(start - 2 * h, 0)
    big = (np.abs(np.diff(rate[..., lo:, :], axis=-2)) > limit / h).any(-1)  # (..., n - lo - 1)
    if not big.any():
        return (), None
    lead = np.argwhere(big)
    # Candidates: the samples within 2 h of a big difference (h suffices; the margin is cheap).
    off = np.arange(-2 * h, 2 * h + 2)
    cand = lead[:, None, :].repeat(off.size, axis=1)
    cand[..., -1] += lo + off
    cand = cand.reshape(-1, lead.shape[1])
    cand = cand[(cand[:, -1] >= start) & (cand[:, -1] < n)]
    cand = np.unique(cand, axis=0)
    pad = np.full(rate.shape[:-2] + (n + 2 * h, 3), np.nan)
    pad[..., h : h + n, :] = rate
    win = np.stack([pad[tuple(cand[:, :-1].T) + (cand[:, -1] + j,)] for j in range(2 * h + 1)], axis=1)
    med = np.nanmedian(win, axis=1)  # (m, 3)
    value = rate[tuple(cand[:, :-1].T) + (cand[:, -1],)]
    bad = np.abs(value - med) > limit
    rows, axes = np.nonzero(bad)
    return tuple(cand[rows].T) + (axes,), med[rows, axes]


def _step(r, e, before, after):
    """The step of ``r`` (n,) between samples ``e`` and ``e + 1``, fitted with a line through the
    ``before`` samples up to ``e`` and the ``after`` samples from ``e + 1`` (least squares: offset,
    slope, step), so that the airframe's own change across the edge (a roll's onset) is the
    line's, not the step's."""
    j = np.arange(max(e - before + 1, 0), min(e + after, r.size - 1) + 1)
    A = np.stack([np.ones(j.size), j - e - 0.5, (j > e).astype(float)], axis=1)
    return float(np.linalg.lstsq(A, r[j], rcond=None)[0][2])


def _bursts(rate, limit, start=0):
    """Bursts of ``rate`` (n, 3) whose first sample is at ``start`` or later: a jump between
    adjacent samples beyond ``limit``, then one of the opposite sign whose sum with it is within
    ``BURST_EDGE_AGREEMENT`` of its size, ``HALF_WINDOW_SAMPLES + 1`` to ``BURST_MAX_SAMPLES``
    samples later. Returns (samples, axes, offsets): every sample of each burst on its axis, and
    the burst's offset (the two jumps' mean size, signed, each by :func:`_step`), which the
    repair takes off."""
    rows, axes, offs = [], [], []
    d = np.diff(rate, axis=0)  # d[k] = rate[k + 1] - rate[k]
    for ax in range(rate.shape[1]):
        edges = np.flatnonzero(np.abs(d[:, ax]) > limit)
        i = 0
        while i < edges.size:
            e1 = edges[i]
            later = edges[(edges > e1 + HALF_WINDOW_SAMPLES) & (edges <= e1 + BURST_MAX_SAMPLES)]
            back = later[np.abs(d[later, ax] + d[e1, ax]) <= BURST_EDGE_AGREEMENT * abs(d[e1, ax])]
            if e1 + 1 >= start and back.size:
                e2 = back[0]
                w = min(HALF_WINDOW_SAMPLES, int(e2 - e1))
                off = 0.5 * (_step(rate[:, ax], e1, HALF_WINDOW_SAMPLES, w)
                             - _step(rate[:, ax], e2, w, HALF_WINDOW_SAMPLES))
                rows.append(np.arange(e1 + 1, e2 + 1))
                axes.append(np.full(e2 - e1, ax))
                offs.append(np.full(e2 - e1, off))
                i = int(np.searchsorted(edges, e2, side="right"))
            else:
                i += 1
    if not rows:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    return np.concatenate(rows), np.concatenate(axes), np.concatenate(offs)


def repaired(time_s, dtheta_b_rad, dv_b_mps, spec, start=0):
    """The increments with their spikes repaired, and the mask of samples repaired.

    ``time_s`` (n + 1,), the increments (..., n, 3) (leading axes: runs). Returns ``(dtheta, dv,
    mask)``: the inputs themselves when nothing is repaired, else repaired copies; ``mask``
    (..., n) bool, the samples with any axis repaired. ``start``: test only samples from there
    on (the samples before it are the windows' context; the live estimator's new samples).
    """
    dt = np.diff(np.asarray(time_s, float))
    step = float(np.median(dt))
    w_limit, f_limit = thresholds(spec, step)
    mask = np.zeros(np.shape(dv_b_mps)[:-1], dtype=bool)
    out = []
    for inc, limit in ((dtheta_b_rad, w_limit), (dv_b_mps, f_limit)):
        inc = np.asarray(inc, float)
        copied = False
        for lead in np.ndindex(inc.shape[:-2]):  # one run at a time: the rates' memory stays one run's
            idx, med = _repair(inc[lead] / dt[:, None], limit, start)
            if med is not None and med.size:
                if not copied:
                    inc, copied = inc.copy(), True
                inc[lead][idx] = med * dt[idx[0]]
                mask[lead][idx[0]] = True
            rows, axes, offs = _bursts(inc[lead] / dt[:, None], limit, start)
            if rows.size:
                if not copied:
                    inc, copied = inc.copy(), True
                inc[lead][rows, axes] -= offs * dt[rows]
                mask[lead][rows] = True
        out.append(inc)
    return out[0], out[1], mask
