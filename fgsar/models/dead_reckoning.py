"""The IMU watch's statistics, shared by the online graph estimators' screen
(``fgsar.estimators.graph.imu_watch``) and the EKF's (``fgsar.estimators.ekf.imu_watch``).

A dead-reckoning chain carries the IMU's motion from an anchor epoch's estimate; the change of
each pseudorange since the anchor, less the chain's predicted range change, measures the chain's
displacement error with the receiver clock's change a free unknown. :func:`displacement_test`
solves for that displacement (weighted least squares, the clock eliminated) and tests it against
the dead reckoning's own budget; :func:`locate_step` finds the interval where a velocity step
best explains a chain's displacements since its anchor. numpy only. The graph's watch keeps its
own one-run form of the first (``graph.imu_watch.ImuWatch._test``, the same statistic: its last
bits decide ties of the locator between candidate onsets, so its answers stay those measured by
the probes before this module); the EKF's runs use the vectorized one here. The graph module's
docstring has the why.
"""

from __future__ import annotations

import numpy as np

#: Intervals flagged for one failure: the best-fitting onset's and one on each side (a CHOICE:
#: with four satellites a difference's sigma is about 3-4 m per axis, so a 5 m/s fault's onset is
#: fixed to about a second at the gate).
IMU_WATCH_FLAGGED = 1
#: At most this many failures are repaired in a mission (a CHOICE, as the batch's
#: ``MAX_IMU_FAULTS``: a record with more needs looking at, not screening).
IMU_WATCH_MAX_REPAIRS = 5
#: Escalate a repair when the watch fails again within a span of it (the graph module's
#: docstring; a CHOICE, ``benchmarks/probe_imu_watch_gyro.py``).
IMU_WATCH_ESCALATE = True
#: The least span (s) tested after an anchor (a CHOICE: below it the displacement a fault makes
#: is within the code noise).
IMU_WATCH_MIN_SPAN_S = 2.0
#: The tilt (rad) the dead reckoning's budget allows for the anchor's attitude error, times the
#: specific force and half the span squared (a CHOICE: about six times the U-2 scenario's
#: alignment attitude sigmas, 0.008-0.01 deg or 1.4-1.7e-4 rad; a fighter's turns at 9 g then give
#: 4 m over 10 s).
IMU_WATCH_TILT_RAD = 1e-3
#: A chain's failure is judged by its displacements since the anchor, fitted as a jump (a code
#: step: one satellite's pseudoranges stepped, which four rows with the clock unknown make a
#: displacement of, constant from the step on) and as a ramp (the IMU's velocity error, which moves
#: the antenna from the start of an interval on), each over a constant for the anchor's own noise
#: (:func:`jump_or_ramp`, six parameters each): the better fit decides; a jump anchors the chain
#: again with no repair.
#: While the jump's fit has no more than this many tested epochs from its onset on (one epoch after
#: a step fits either exactly) the failure is held, at most this many epochs (a CHOICE: 4 s at 1 Hz
#: of delay to a repair against a code step's false one). Why: a four-channel receiver's chain has
#: no redundancy against one bad row at an epoch; the time history has. On per (filter, receiver)
#: cell, ``EkfOptions.imu_watch_code_steps``. The graph's watch has none: on the development
#: records (tuning seed 1001, sgps and dgps, iSAM2 and fixed-lag, a satellite +10 m and +30 m) its
#: code screen or range-error jump test took the stepped satellite out of its chains first, and a
#: prototype of the judgement there changed no answer.
IMU_WATCH_CODE_STEP_EPOCHS = 4


def dead_reckoning_var(vel_sigma_mps, span_s, f_max_mps2):
    """The dead reckoning's variance (m^2) per axis over ``span_s`` from an anchor whose 3-D
    velocity sigma is ``vel_sigma_mps``, with the tilt allowance ``IMU_WATCH_TILT_RAD`` times the
    largest specific force ``f_max_mps2`` since the anchor."""
    return (vel_sigma_mps * span_s) ** 2 + (IMU_WATCH_TILT_RAD * f_max_mps2 * 0.5 * span_s**2) ** 2


def displacement_test(z, los, w, dr_var):
    """The displacement of a chain's antenna against the code, and its chi-square.

    ``z`` (..., m): each channel's pseudorange now less the chain's predicted range, less its
    residual at the anchor (m); ``los`` (..., m, 3): unit lines of sight; ``w`` (..., m): the
    weights (1 / the difference's variance; 0 for a channel not used); ``dr_var`` (...): the dead
    reckoning's variance per axis (:func:`dead_reckoning_var`). ``z = los . d + the clock's
    change``: weighted least squares with the clock eliminated (the weighted means taken out), d's
    information ``A = sum w (los - mean)(los - mean)^T``, its covariance with the dead reckoning's
    budget ``A^-1 + dr I`` (diagonal in A's eigenvectors).

    Returns ``d`` (..., 3), the trace of its covariance (...), the chi-square of three rows (...)
    and ``ok`` (...): False where the geometry gives no test (A singular, or no weight at all)."""
    sw = w.sum(axis=-1)
    ok = sw > 0.0
    sw = np.where(ok, sw, 1.0)
    lc = los - np.einsum("...m,...mi->...i", w, los)[..., None, :] / sw[..., None, None]
    zc = z - np.einsum("...m,...m->...", w, z)[..., None] / sw[..., None]
    A = np.einsum("...mi,...m,...mj->...ij", lc, w, lc)
    lam, Q = np.linalg.eigh(A)
    ok &= lam[..., 0] > 1e-9 * lam[..., -1]
    lam = np.where(ok[..., None], lam, 1.0)
    g = np.einsum("...ji,...j->...i", Q, np.einsum("...mi,...m->...i", lc, w * zc))
    d = np.einsum("...ij,...j->...i", Q, g / lam)
    dr = np.asarray(dr_var, dtype=float)
    trace = np.sum(1.0 / lam, axis=-1) + 3.0 * dr
    chi2 = np.sum(g**2 / lam / (1.0 + dr[..., None] * lam), axis=-1)
    return d, trace, chi2, ok


def step_fits(ks, ts, D, tr, first, start_time_s):
    """The fits of a velocity step's onset to a chain's displacements: ``ks`` (h,) the epochs
    tested since the anchor, ``ts`` (h,) their times (s), ``D`` (h, 3) the displacements, ``tr``
    (h,) their covariances' traces; candidate intervals f = ``first`` .. ``ks[-1]``, starting at
    ``start_time_s(f)``; each fit zero before f, a constant and a rate from its start after it,
    least squares weighted by 3 / trace. Returns the candidates (c,) and each fit's weighted
    residual sum of squares (c,)."""
    w = 3.0 / tr
    fs = np.arange(first, int(ks[-1]) + 1)
    rss = np.zeros(fs.size)
    for n, f in enumerate(fs):
        t0 = start_time_s(int(f))
        after = ks >= f
        rss[n] = float(np.sum(w[~after] * np.sum(D[~after] ** 2, axis=1)))
        if after.any():
            A = np.stack([np.ones(after.sum()), ts[after] - t0], axis=1) * np.sqrt(w[after])[:, None]
            Y = D[after] * np.sqrt(w[after])[:, None]
            coef, *_ = np.linalg.lstsq(A, Y, rcond=None)
            rss[n] += float(np.sum((Y - A @ coef) ** 2))
    return fs, rss


def jump_or_ramp(ks, ts, D, tr, first, start_time_s):
    """A chain's displacements since its anchor, fitted two ways: each a constant over all of
    them (the anchor's own code noise, in every later residual alike) and a jump (a constant from
    an epoch f on: one satellite's pseudoranges stepped at f, the displacement that four rows with
    the clock unknown make of it) or a ramp (a rate from the start of interval f on,
    ``start_time_s(f)``: the IMU's velocity error, which cannot move the antenna at once); six
    parameters each. ``ks``, ``ts``, ``D``, ``tr`` as in :func:`step_fits`; candidates f from the
    second epoch tested after ``first`` on (a jump at the first is the anchor's constant). Returns
    ``(f, rss, n)`` of each, jump first: the best candidate, its weighted residual sum of squares,
    and the epochs tested from it on; ``None`` with fewer than three epochs."""
    if ks.size < 3:
        return None
    sw = np.sqrt(3.0 / tr)
    Y = D * sw[:, None]
    out = []
    for ramp in (False, True):
        best = (0, np.inf, 0)
        for f in ks[1:]:
            after = ks >= f
            x = np.where(after, ts - start_time_s(int(f)), 0.0) if ramp else after.astype(float)
            A = np.stack([np.ones(ks.size), x], axis=1) * sw[:, None]
            coef, *_ = np.linalg.lstsq(A, Y, rcond=None)
            rss = float(np.sum((Y - A @ coef) ** 2))
            if rss < best[1]:
                best = (int(f), rss, int(after.sum()))
        out.append(best)
    return tuple(out)


def locate_step(ks, ts, D, tr, first, start_time_s):
    """The best candidate of :func:`step_fits` (the first of equal fits).

    Candidates with the same epochs after them and two points fitted exactly tie: the round-off of
    the displacements picks among them, as it did before this module (the graph's watch; the
    EKF's takes every tied candidate, ``fgsar.estimators.ekf.imu_watch``)."""
    fs, rss = step_fits(ks, ts, D, tr, first, start_time_s)
    return int(fs[int(np.argmin(rss))])
