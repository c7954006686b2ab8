"""The online estimators' IMU-interval screen: dead reckoning against time-differenced pseudoranges.

The batch smoother finds a faulty IMU interval from its factor's chi-square at the solution
(``batch._imu_fault``). Online, that chi-square grows too slowly to act on (an accelerometer
burst of 5 m/s: 1e-5 at its own epoch, 54 after 24 s, against a gate of 46; design notes), and the
code screen tests each pseudorange against the prediction's sigma only, which a position error
of tens of metres projected on four lines of sight does not fail. So iSAM2 and the fixed-lag
smoother took such a burst into the trajectory for the rest of the mission (sgps, 600 s: 40 m
error at a 5 m sigma 200 s later).

This screen tests the IMU over a span of seconds by a measurement it does not depend on: the
change of each pseudorange between an anchor epoch and the current one. The slow parts of the
range errors (ionosphere, troposphere, satellite clock and orbit: correlation times of 30 min and
more) mostly cancel in the difference (their change is in the test's budget), the receiver
clock's change is a free unknown, and what is left is mainly the code noise of the two epochs, so the difference measures the antenna's displacement to a
few metres (four satellites) whatever the absolute errors. The IMU's own displacement over the
same span, predicted from the anchor's online estimate through each interval's preintegrated
increments (dead reckoning), is good to a metre over 20 s (the anchor's velocity sigma times the
span). An accelerometer fault of a few metres per second makes the two part by that times the
time since the fault.

Two chains of dead reckoning are kept, re-anchored every ``imu_watch_span_s`` and offset by half
of it, so a fault is always watched for at least half a span before a chain re-anchors past it.
When a chain's displacement difference fails its gate (a chi-square of three rows at
``gate_sigma``), the fault's interval is found by fitting a velocity step at each candidate
interval to the chain's differences since its anchor, and ``IMU_WATCH_FLAGGED`` intervals around
the best fit are returned to the builder, which makes their factors again with the
accelerometers' noise scaled and leaves their SAR samples out, as the batch's screen does (the
trackers swap the factors and remove the SAR blocks in their solvers).
Then both chains re-anchor at the next epoch (the repaired estimate). A failure within a span of
such a repair means the repaired estimate still carries the fault, as a gyro fault's tilt does
(its displacement grows as g times the tilt times half the time squared, and the accelerometers'
noise does not free the rotation): that repair's intervals are made again with the gyros' noise
scaled too (an escalation, ``escalated``), instead of flagging new ones.

What it does not see (a development look, docs/design-notes.md): an accelerometer step under
about 1 m/s (2 m/s is found after 5 s, 1 m/s after 11-14 s, 0.5 m/s not); a gyro step of 1 mrad
(its displacement grows as g times the tilt times half the time squared; a 4.6 deg one is found
in 5 s and escalated 10-17 s after it, a heading step of that size 27-34 s after,
``benchmarks/probe_imu_watch_gyro.py``); epochs with fewer than four satellites common to the
anchor and the current epoch (not tested).
"""

from __future__ import annotations

import gtsam
import numpy as np

from fgsar.estimators.ekf.updates import gate_thresholds
from fgsar.estimators.graph.imu_rows import IMU_FAULT_SCALE
from fgsar.models import noise

# The watch's constants and statistics, shared with the EKF's watch (``fgsar.models.dead_reckoning``;
# read here as this module's names, so that a test or probe can set them for the graph alone).
from fgsar.models.dead_reckoning import (
    IMU_WATCH_ESCALATE,
    IMU_WATCH_FLAGGED,
    IMU_WATCH_MAX_REPAIRS,
    IMU_WATCH_MIN_SPAN_S,
    dead_reckoning_var,
    locate_step,
)

__all__ = ["IMU_WATCH_ESCALATE", "IMU_WATCH_FLAGGED", "IMU_WATCH_MAX_REPAIRS", "IMU_WATCH_MIN_SPAN_S", "ImuWatch"]


class _Chain:
    """One dead-reckoning chain: its anchor epoch, its state, the anchor's code residuals."""

    __slots__ = ("anchor", "t_anchor", "state", "refs", "vel_sigma", "f_max", "hist")

    def __init__(self, anchor, t_anchor, state, refs, vel_sigma):
        self.anchor, self.t_anchor, self.state, self.refs, self.vel_sigma = anchor, t_anchor, state, refs, vel_sigma
        self.f_max = 0.0  # the largest mean specific force (m/s^2) of an interval since the anchor
        self.hist = []  # (epoch, time s, displacement difference (3,), its covariance's trace, chi-square)


class ImuWatch:
    """The screen of one builder (:class:`~fgsar.estimators.graph.builder.GraphBuilder`), fed by
    its :meth:`step` (``observe``); see the module docstring."""

    def __init__(self, builder, span_s):
        self.b = builder
        self.span_s = float(span_s)
        self.chains = [None, None]
        self.gate = gate_thresholds(builder.opt.gate_sigma, 3)[3]
        self.repairs = []  # (epoch found, intervals flagged, chi-square)
        self.largest_chi2 = 0.0  # the largest statistic seen (clean-data checks)
        self._raw_rx = noise.receiver("sgps")  # the rover's own code, not station-corrected
        self._taken_last = None  # (epoch, channels taken) of the last epoch observed: the next anchor's
        self.code_var_m2 = 0.0  # the code noise's variance (white equivalent, m^2), set at an anchor
        #: Epochs of the failures that escalated the repair before them (its intervals' gyro noise
        #: scaled too).
        self.escalated = []

    def _taken(self, k):
        """Channels at epoch k whose pseudoranges no screen of the builder left out (read from the
        tail of its ``rejected`` list, which holds epoch k's last)."""
        b = self.b
        used = b.m.gnss.sv_id[k] > 0
        for e in reversed(b.rejected):
            if e[0] < k:
                break
            if e[0] == k and e[1] == "gnss":
                used[e[2]] = False
        return np.flatnonzero(used)

    def _residuals(self, k, used, r_ant):
        """Raw code residuals (m) of channels ``used`` at epoch k from the antenna at ``r_ant``."""
        g = self.b.m.gnss
        return g.rover.pseudorange_m[k, used] - np.linalg.norm(g.rover.sv_position_e_m[k, used] - r_ant, axis=-1)

    def _antenna(self, state):
        return state.position() + state.attitude().matrix() @ self.b.s.gps_lever_arm_b_m

    def _anchor(self, k, nav, vel_sigma):
        if self._taken_last is None or self._taken_last[0] != k:
            return None
        used = self._taken_last[1]
        if used.size < 4:
            return None
        b = self.b
        state = gtsam.NavState(gtsam.Rot3(nav.C_eb), nav.r_e, nav.v_e)
        ant = self._antenna(state)
        res = self._residuals(k, used, ant)
        # the range errors' variances at the anchor (their change over a span is a small part of
        # the budget, so they are not computed again at each test)
        nz = noise.gnss_noise(b.s, self._raw_rx, ant[None], b.m.gnss.rover.sv_position_e_m[k, used][None])
        self.code_var_m2 = float(nz.code_sigma_m) ** 2
        refs = dict(zip(b.m.gnss.sv_id[k, used].tolist(), zip(res.tolist(), nz.range_error_var_m2[0].tolist())))
        return _Chain(k, float(b.t[k]), state, refs, float(vel_sigma))

    def observe(self, k, pim, bias, nav_prev, vel_sigma):
        """Epoch k, after the builder made its factors: advance both chains by interval k's
        preintegrated increments ``pim`` (from ``nav_prev``, the estimate at k-1, whose 3-D
        velocity sigma is ``vel_sigma``) and test them. Returns the intervals to repair (keyframe
        f-1 to f, as ``f``), or []."""
        b = self.b
        t_k = float(b.t[k])
        taken = self._taken(k)
        for kj, j, _v in reversed(b.range_jumps):  # a range-error jump confirmed at k: not the antenna's
            if kj < k:
                break
            sat = int(b.m.gnss.sv_id[k, j])
            for c in self.chains:
                if c is not None:
                    c.refs.pop(sat, None)
        phase = (float(b.t[k - 1]) - float(b.t[0])) / self.span_s
        for i in range(2):
            c = self.chains[i]
            # chain i re-anchors when its phase (offset by half a span) passes a whole span
            due = c is None or np.floor(phase + 0.5 * i + 1e-9) != np.floor((c.t_anchor - float(b.t[0])) / self.span_s
                                                                             + 0.5 * i + 1e-9)
            if due:
                self.chains[i] = self._anchor(k - 1, nav_prev, vel_sigma)
        out = []
        f_mps2 = float(np.linalg.norm(pim.deltaVij())) / max(float(pim.deltaTij()), 1e-9)
        for c in self.chains:
            if c is None:
                continue
            c.state = pim.predict(c.state, bias)
            c.f_max = max(c.f_max, f_mps2)
            span = t_k - c.t_anchor
            if span < IMU_WATCH_MIN_SPAN_S - 1e-9:
                continue
            got = self._test(k, c, span, taken)
            if got is None:
                continue
            d, P, chi2 = got
            c.hist.append((k, t_k, d, P, chi2))
            self.largest_chi2 = max(self.largest_chi2, chi2)
            if chi2 > self.gate and len(self.repairs) < IMU_WATCH_MAX_REPAIRS and not out:
                last = self.repairs[-1] if self.repairs else None
                if (IMU_WATCH_ESCALATE and last is not None and last[0] not in self.escalated
                        and t_k - float(b.t[last[0]]) <= self.span_s):
                    # failing again within a span of a repair made with the accelerometers' noise
                    # alone: the estimate it re-anchored at still carries the fault (a tilt from a
                    # gyro fault), so that repair's intervals are made again with the gyros'
                    # noise scaled as well
                    out = list(last[1])
                    self.escalated.append(k)
                else:
                    out = self._locate(c)
                self.repairs.append((k, out, chi2))
        self._taken_last = (k, taken)
        if out:
            self.chains = [None, None]
        return out

    def _test(self, k, c, span, used):
        """The chain's displacement difference at epoch k from the channels ``used``: (d (3,), the
        trace of its covariance, chi-square) or None (fewer than four satellites common with the
        anchor)."""
        b = self.b
        ids = b.m.gnss.sv_id[k, used].tolist()
        keep = [n for n, sv in enumerate(ids) if sv in c.refs]
        if len(keep) < 4:
            return None
        used = used[keep]
        ant = self._antenna(c.state)
        ref = np.array([c.refs[ids[n]] for n in keep])  # (residual m, range-error variance m^2) at the anchor
        sv = b.m.gnss.rover.sv_position_e_m[k, used]
        rng = sv - ant
        dist = np.sqrt(np.einsum("ij,ij->i", rng, rng))
        z = b.m.gnss.rover.pseudorange_m[k, used] - dist - ref[:, 0]
        los = rng / dist[:, None]
        decay = 1.0 - np.exp(-span / b.s.pseudorange_correlation_time_s)
        w = 1.0 / (2.0 * self.code_var_m2 + 2.0 * ref[:, 1] * decay)  # both epochs' code; the errors' change
        # z = los . d + the clock's change, d the antenna's error at k less the anchor's: weighted
        # least squares with the clock eliminated (the weighted means taken out), d's information
        # A = sum w (los - mean)(los - mean)^T, and its covariance with the dead reckoning's budget
        # (A^-1 + dr I, diagonal in A's eigenvectors); ``dead_reckoning.displacement_test`` is
        # the same for many runs
        sw = w.sum()
        lc = los - (w @ los) / sw
        zc = z - (w @ z) / sw
        A = lc.T @ (lc * w[:, None])
        lam, Q = np.linalg.eigh(A)
        if lam[0] <= 1e-9 * lam[-1]:  # no geometry
            return None
        g = Q.T @ (lc.T @ (w * zc))
        dr_var = dead_reckoning_var(c.vel_sigma, span, c.f_max)
        d = Q @ (g / lam)
        return d, float(np.sum(1.0 / lam) + 3.0 * dr_var), float(np.sum(g**2 / lam / (1.0 + dr_var * lam)))

    def _locate(self, c):
        """The intervals around the best-fitting onset of a velocity step in the chain's
        differences since its anchor (each candidate interval f: zero before it, a constant and a
        rate from its start after it, least squares weighted by each difference's covariance)."""
        ks = np.array([h[0] for h in c.hist])
        ts = np.array([h[1] for h in c.hist])
        D = np.array([h[2] for h in c.hist])
        tr = np.array([h[3] for h in c.hist])
        b = self.b
        best_f = locate_step(ks, ts, D, tr, c.anchor + 1, lambda f: float(b.t[f - 1]))
        lo = max(c.anchor + 1, best_f - IMU_WATCH_FLAGGED)
        hi = min(int(ks[-1]), best_f + IMU_WATCH_FLAGGED)
        return list(range(lo, hi + 1))

    def _scale(self):
        """(gyro, accelerometer) noise scales of the last failure's repair: the gyros' too where it
        escalated."""
        gyro = bool(self.repairs) and self.repairs[-1][0] in self.escalated
        return (IMU_FAULT_SCALE if gyro else 1.0, IMU_FAULT_SCALE)

    def needs(self, f):
        """Whether interval f, returned by :meth:`observe`, is still to be repaired as this step's
        failure asks (not yet, or an escalation of an accelerometers-only repair)."""
        return self.b.imu_fault_scale.get(f) != self._scale()

    def repair(self, k, f, graph):
        """The repair of interval f found at epoch k, in the builder: its factor made again with
        the accelerometers' noise scaled (and the gyros', for an escalation; the module
        docstring), its SAR blocks left out. Those of
        epoch k itself are changed in ``graph``, the builder's step's; earlier ones are listed for
        the solvers (the builder's ``imu_replaced``, ``sar_dropped_now``)."""
        b = self.b
        if f not in b.imu_fault_scale:
            b.rejected.append((f, "imu", f))
        b.imu_fault_scale[f] = self._scale()
        factor = b._imu(f, b.preintegrate(f, b.guess[f - 1]))
        if f == k:  # this epoch's own: not in any solver yet
            graph.replace(b.imu_local, factor)
        else:
            b.imu_replaced.append((f, factor))
        blocks = []
        for i in range(len(b.sar_blocks) - 1, -1, -1):  # blocks are made in epoch order
            if b.sar_blocks[i][0] < f:
                break
            if b.sar_blocks[i][0] == f and i not in b.sar_dropped:
                blocks.append(i)
        for i in blocks:
            b.sar_dropped.add(i)
            b.rejected.extend((f, "sar", int(j)) for j in b.sar_blocks[i][2])
        if f == k and blocks:  # this step's blocks are its graph's last factors (``_sar``)
            graph.resize(min(b.sar_local))
            b.sar_local = []
        elif blocks:
            b.sar_dropped_now.extend(blocks)
