"""The batch's code level screen: one satellite's code step under the jump test's reach, found at
the solution and given to the satellite's range error at its onset.

The build's one-epoch jump test (``gnss_rows.GnssRows._range_jumps``) needs 5 sqrt(2) white code
sigmas (8.3 m on dgps); a smaller step of one satellite's pseudoranges (a multipath or tracking
fault, a satellite clock step) is held by the range error's Gauss-Markov chain and pulls the
whole trajectory (dgps, one satellite +5 / +10 m: the batch 3.55 / 4.61 m pooled RMS, mean
position NEES 43 / 77, against 0.75 m and 3.1 clean; ``benchmarks/probe_code_step_reach.py``).
A level test while the graph is built (``GnssRows._range_levels``) found such steps, but it tests
the residuals at the guess (the EKF's trajectory), where an IMU fault's position error projects
on each line of sight differently and looks like one satellite's step (a sub-floor pitch burst on
dgps: a false jump, the batch 0.93 -> 4.24 m), so it is off.

This screen tests after the batch's IMU screens, at the solution: there an IMU fault the screens
found is left out, and its error is gone from the residuals. Each satellite's code residual at
the solution's antenna (station-corrected for dgps; the single difference, rover less station,
for cpgps), less the median of the others' at the epoch (the clock), is a series over the epochs
it is taken in; the difference of its mean over the ``CODE_LEVEL_WINDOW`` epochs from an epoch on
and over as many before, over that difference's sigma (white code noise with the median's
share), is scanned over every epoch and satellite (``level_scan``). The largest, beyond
``gate_sigma``, is a step at that epoch of that size: the batch builds and solves again with the
step given (the satellite's range-error link at that epoch free, ``noise.JUMP_STEP_SIGMAS`` times
the size; cpgps, whose double differences have no range-error chain, leaves the satellite's code
rows out from the onset and keeps its carrier), the IMU screens run again, and the screen looks
again (at most ``MAX_CODE_STEPS``). A step let through (the build's jump test, or given) is taken
out of its satellite's residuals, and no window straddles it, a change of the satellites in view,
or more than a window's epochs missing; a pseudorange held out, or an epoch with fewer than four
satellites taken, is a value skipped (``SKIP_HELD``).
"""

from __future__ import annotations

import gtsam
import numpy as np

from fgsar.errors import FgsarError
from fgsar.models import noise

#: The epochs in each of the screen's two windows (a CHOICE, from a development look on tuning
#: seeds; at 1 Hz the difference of two means is sqrt(2 / W) of one residual's sigma).
CODE_LEVEL_WINDOW = 10
#: A pseudorange held out (a screen's, or the jump test's first failure, often a step's first
#: epoch) is a value skipped inside a window, and only a change of the satellites in view ends
#: one (True, the default since the pre-registered ``benchmarks/probe_code_levels_held.py``: dgps,
#: 40 stepped runs, pooled RMS 1.98 -> 0.96 m, NEES 13.9 -> 3.3, three more steps found, nothing
#: else touched); False: any value missing, or a change of the satellites taken, ends a window
#: (the screen as first adopted, 9fa755e, which missed a step whose first epoch the jump test
#: held out).
SKIP_HELD = True
#: At most this many code steps are given, one a solve (a CHOICE: a mission with more needs its
#: receiver looked at, not screened).
MAX_CODE_STEPS = 3


def code_level_residuals(mg, values):
    """(residuals (n, m) m, NaN where not taken; taken (n, m) bool): each channel's code residual at
    the solution's antenna (station-corrected for dgps; cpgps the single difference, rover less
    station), and whether the graph took that pseudorange."""
    b = mg.builder
    g = b.m.gnss
    n = g.sv_id.shape[0]
    taken = g.sv_id > 0
    for e in b.rejected:
        if e[1] == "gnss" and e[0] < n:
            taken[e[0], e[2]] = False
    poses = gtsam.utilities.extractPose3(values)  # [R row-major, t] of each Pose3, in key order: X(0..n-1)
    if poses.shape[0] != n:
        raise FgsarError(f"graph: the code level screen expects {n} poses in the solution, found {poses.shape[0]}")
    ant = poses[:, 9:] + poses[:, :9].reshape(n, 3, 3) @ b.s.gps_lever_arm_b_m
    pr = g.rover.pseudorange_m
    rng = np.linalg.norm(g.rover.sv_position_e_m - ant[:, None, :], axis=-1)
    if b.rx.station_corrected:
        pr = noise.dgps_corrected(pr, g.base.pseudorange_m, g.base.sv_position_e_m, g.base_position_e_m)
    elif b.rx.carrier:  # the single differences: rover less station
        pr = pr - g.base.pseudorange_m
        rng = rng - np.linalg.norm(g.base.sv_position_e_m - g.base_position_e_m, axis=-1)
    res = pr - rng
    return np.where(taken, res, np.nan), taken


def _less_others_median(res, taken):
    """(x (n, m), others (n,)): each taken channel's residual less the median of the others taken
    at its epoch (NaN elsewhere, and at epochs with fewer than four taken), and how many others."""
    n, m = res.shape
    count = taken.sum(axis=1)
    x = np.full((n, m), np.nan)
    for c in np.unique(count[count >= 4]):
        rows = np.flatnonzero(count == c)
        # the taken channels of each row, in channel order, and for each the others' indices
        cols = np.argsort(~taken[rows], axis=1, kind="stable")[:, :c]
        vals = np.take_along_axis(res[rows], cols, axis=1)
        others = np.array([[i for i in range(c) if i != j] for j in range(c)])
        med = np.median(vals[:, others], axis=-1)
        xr = np.full((rows.size, m), np.nan)
        np.put_along_axis(xr, cols, vals - med, axis=1)
        x[rows] = xr
    return x, count - 1


def level_scan(x, var, starts, window, max_gap=None):
    """The largest level change of the series ``x`` (n,; NaN where not taken, each value's variance
    ``var``): within each segment (a new one where ``starts`` is True, or after more than
    ``max_gap`` values missing, default ``window``; the missing values inside one skipped), the
    mean over ``window`` values from each value on less the mean over as many before, over that
    difference's sigma. Returns (statistic, onset index, change) or None (no segment of two
    windows)."""
    W = int(window)
    gap = W if max_gap is None else int(max_gap)
    idx = np.flatnonzero(np.isfinite(x))
    if idx.size < 2 * W:
        return None
    brk = np.cumsum(np.asarray(starts, bool))[idx]  # the segment each value is in
    new = np.r_[True, (brk[1:] != brk[:-1]) | (np.diff(idx) > gap + 1)]
    bounds = np.r_[np.flatnonzero(new), idx.size]
    best = None
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        if hi - lo < 2 * W:
            continue
        sel = idx[lo:hi]
        c = np.r_[0.0, np.cumsum(x[sel])]
        cv = np.r_[0.0, np.cumsum(var[sel])]
        on = np.arange(W, hi - lo - W + 1)  # the onset's position among the segment's values
        diff = (c[on + W] - 2.0 * c[on] + c[on - W]) / W
        stat = np.abs(diff) / (np.sqrt(cv[on + W] - cv[on - W]) / W)
        i = int(np.argmax(stat))
        if best is None or stat[i] > best[0]:
            best = (float(stat[i]), int(sel[on[i]]), float(diff[i]))
    return best


def code_level_step(mg, values, gate_sigma, window=CODE_LEVEL_WINDOW, given=()):
    """The largest code level step at the solution ``values`` beyond ``gate_sigma``: ``((satellite,
    onset epoch, step m, statistic) or None, the largest statistic)``. ``given``: the (satellite,
    onset epoch, step m) of the steps already given to the build."""
    b = mg.builder
    g = b.m.gnss
    res, taken = code_level_residuals(mg, values)
    n = res.shape[0]
    # the steps already let through (the build's jump test, ``given``): taken out of their
    # satellite's residuals from their epoch on, and no window straddles their epoch, for any
    # satellite (each one's median of the others moved there)
    let = [(int(g.sv_id[k, j]), int(k), float(v)) for k, j, v in b.range_jumps]
    let += [(int(sat), int(k), float(v)) for sat, k, v in given]
    cut = np.zeros(n, bool)
    for sat, k, v in let:
        res[k:][g.sv_id[k:] == sat] -= v
        cut[k] = True
    x, n_others = _less_others_median(res, taken)
    sig_pr = noise.code_sigma_m(b.s, b.rx.differential)
    var = sig_pr**2 * (1.0 + np.pi / (2.0 * np.maximum(n_others, 1)))  # (n,): the median's share counted
    # the satellites in view at each epoch: no window straddles a change of them (the median of
    # the others would change by their range errors' differences, metres on sgps); a pseudorange
    # held out (a screen's, the jump test's first failure, often a step's first epoch) is a value
    # skipped, not a change
    ids = np.where((g.sv_id > 0) if SKIP_HELD else taken, g.sv_id, 0)
    ids.sort(axis=1)
    starts = np.r_[True, np.any(ids[1:] != ids[:-1], axis=1)] | cut
    best, largest = None, 0.0
    for sat in np.unique(g.sv_id[taken]):
        sat = int(sat)
        mine = g.sv_id == sat
        xk = np.where(np.isfinite(x) & mine, x, 0.0).sum(axis=1)  # its value at each epoch (one channel)
        xk[~(np.isfinite(x) & mine).any(axis=1)] = np.nan
        got = level_scan(xk, var, starts, window, None if SKIP_HELD else 0)
        if got is None:
            continue
        largest = max(largest, got[0])
        if got[0] > gate_sigma and (best is None or got[0] > best[3]):
            best = (sat, got[1], got[2], got[0])
    return best, largest
