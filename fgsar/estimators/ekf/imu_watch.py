"""The EKF's IMU-interval watch: its dead reckoning against time-differenced pseudoranges.

The EKF's innovation gate and its widening of the prediction (``Updates._inflated``) act when an
update fails; an IMU fault under the spike repair's floors (an accelerometer step of 1-2 m/s, a
gyro burst of a few degrees) does not make one fail: the filter takes it into its navigation
states a little at each epoch, with the sigmas of a clean flight (a development look, tuning
seeds 1001-1002, U-2 600 s: sgps, a 1 m/s step, 11-31 m RMS with position NEES 100-117;
``ekf-paper``, a 4.6 deg gyro burst, 85-140 m with NEES 270-660).

This is the online graph estimators' screen (``fgsar.estimators.graph.imu_watch``, whose
docstring has the why, with ``fgsar.models.dead_reckoning``'s statistics), for a filter of many
runs at once. Two dead-reckoning chains per run are anchored at the filter's estimate after an
epoch (the second offset by half a span) and carried by the same compensated increments as the
filter's mechanization. Their state is kept as the chain's deviation from the filter's nominal
state, in the filter's navigation error states (position, velocity, attitude): the propagation
carries it by the transition's navigation block, and each feedback of a correction into the
nominal state moves it by that correction. That is the chain's own integration to first order;
the deviations it carries are the filter's corrections since the anchor (metres, milliradians).

A failure of a chain's test (a chi-square of three rows at ``gate_sigma``) locates the interval of
the best-fitting velocity step (every onset tied with it, and ``IMU_WATCH_FLAGGED`` each side),
and the filter processes that
run's epochs since the checkpoint before those intervals again (``replay.Replay``) with its
velocity freed on them (``IMU_WATCH_FREED_VELOCITY_SIGMA_MPS`` added to its covariance at each),
as the graph makes their factors again with the accelerometers' noise scaled: the measurements
since the fault then tell the filter what the IMU did not. A second failure within a span of a
repair (the graph's escalation: a gyro fault's tilt, which freeing the velocity does not free)
replays that repair's intervals with the attitude freed too (``IMU_WATCH_FREED_TILT_SIGMA_RAD``).
The repaired run's chains anchor again at the repaired estimate.

A first form widened the covariance at the finding instead of replaying (the updates since the
fault kept; ``benchmarks/probe_ekf_imu_watch.py``, 2026-12-25): it made gyro faults worse (the
full EKF on sgps, one run 5.9 -> 109 m; pooled over 48 faulty runs 11.6 -> 17.5 m), because the
filter's slow states (the range errors) had taken the fault's position error in by then.

What a replay does not redo: the Estimate's record of the epochs between the fault and its
finding (the online estimates, as the filter gave them then). The SAR samples of those epochs are
taken again with the replayed navigation (the graph's watch leaves them out).

A gyro fault is a step of the attitude, which a velocity step fits late or not at all (a heading
error makes no displacement until the aircraft turns): with ``attitude_first``
(``EkfOptions.imu_watch_attitude_first``) each repair frees the attitude with the velocity at its
first replay, so the measurements since set it again wherever the located onset falls, and a
second failure within a span replays nothing (there is nothing more to free).

A chain of four rows with the clock unknown (the U-2's four-channel receiver) turns one
satellite's pseudorange step into a displacement, and its test has no redundancy at an epoch:
with ``code_steps`` (``EkfOptions.imu_watch_code_steps``) a failing chain's displacements since its
anchor are fitted as a jump (a code step, constant from its epoch on) and as a ramp (the IMU's
velocity error, moving the antenna from an interval's start on), each over a constant for the
anchor's own noise (``dead_reckoning.jump_or_ramp``); the jump fitting better anchors the chain
again with no repair, and a failure the jump fits from too few epochs on is held a few epochs
(``IMU_WATCH_CODE_STEP_EPOCHS``). On by default where the pre-registered
``benchmarks/probe_ekf_imu_code_step.py`` held: ``ekf-paper`` on sgps and cpgps
(``options.IMU_WATCH_CODE_STEPS_BY_RECEIVER``).

On by default where the pre-registered ``benchmarks/probe_ekf_imu_replay.py`` held (the full EKF
on sgps and dgps, ``ekf-paper`` on dgps) and, with the attitude freed first, where
``benchmarks/probe_ekf_imu_attitude.py`` held (``ekf-paper`` on every receiver; its sgps pooled RMS
over 48 faulty runs 79.1 m without the watch, 24.8 m with the velocity form, 9.3 m with this one);
``options.IMU_WATCH_SPAN_S_BY_RECEIVER``, ``options.IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER``.
"""

from __future__ import annotations

import warnings

import numpy as np

from fgsar.estimators.ekf.updates import gate_thresholds
from fgsar.models import earth, noise
from fgsar.models.attitude import skew
from fgsar.models.dead_reckoning import (
    IMU_WATCH_CODE_STEP_EPOCHS,
    IMU_WATCH_ESCALATE,
    IMU_WATCH_FLAGGED,
    IMU_WATCH_MAX_REPAIRS,
    IMU_WATCH_MIN_SPAN_S,
    dead_reckoning_var,
    displacement_test,
    jump_or_ramp,
    step_fits,
)

#: The velocity sigma (m/s) a replay adds on each flagged interval, the accelerometers' noise
#: freed there (a CHOICE: the graph scales that noise by 1e10, 300 m/s on the U-2's 1 s interval;
#: in a filter's covariance beside attitude variances of 1e-9 rad^2 that invites round-off, and
#: 30 m/s is six times the largest step a burst under the spike repair's 4 g floor makes in 100 ms).
IMU_WATCH_FREED_VELOCITY_SIGMA_MPS = 30.0
#: The tilt sigma (rad) an escalated replay adds on each flagged interval, the gyros' noise freed
#: there (a CHOICE: 0.1 rad, 5.7 deg, above the 4.6 deg a burst of ten gyro increments of 8 mrad
#: under the spike floors makes).
IMU_WATCH_FREED_TILT_SIGMA_RAD = 0.1
#: Candidate onsets whose fits' weighted residual sums of squares are within this of the best's
#: are taken as tied (a CHOICE: far under the fits' noise, a chi-square of order one per epoch,
#: and far over their round-off).
IMU_WATCH_TIE_CHI2 = 1e-6
#: How far above the best onset's weighted residual sum of squares a candidate's may lie and be
#: flagged too (0: the ties alone, the form ``benchmarks/probe_ekf_imu_replay.py`` judged). 4 was
#: tried by the pre-registered ``benchmarks/probe_ekf_imu_onset.py`` and not adopted (2026-12-25:
#: 3 % worse pooled for ``ekf-paper`` on dgps; on cpgps's full EKF, the case it was made for,
#: 1.12 -> 0.93 m, still above the filter without the watch, 0.88 m).
IMU_WATCH_ONSET_CHI2 = 0.0
#: A pseudorange the filter's code screen left out at the test epoch is tested by the watch too
#: when its residual change since the anchor is within this (m) of the median of the chain's rows'
#: (a CHOICE: four times the largest position error a fault under the spike floors makes within the
#: watch's reach, 5 m/s for 50 s; far under a gross record's 1e4-1e7 m). Why: with four satellites
#: a prediction fault makes the screen leave one row out at each epoch, and a chain needs four (its
#: clock unknown); testing the left-out rows unguarded made a false IMU repair on each gross
#: pseudorange record (a development look, design notes). 0: the rows the screen took only, the
#: default: 1,000 m was not adopted by the pre-registered ``benchmarks/probe_ekf_imu_screened.py``
#: (2026-12-25: better on every cell's IMU faults, the full EKF sgps 5.75 -> 5.25 m, NEES 4.1 -> 3.0,
#: but one satellite's +30 m step made ``ekf-paper`` dgps repair falsely, 1.9 -> 3.2 m pooled).
IMU_WATCH_SCREENED_MAX_M = 0.0
_NAV = 9  # the navigation error states (position, velocity, attitude), first in the layout


class _Chains:
    """Two dead-reckoning chains of every run: anchors, deviations, the anchors' code residuals."""

    def __init__(self, R, n_sats):
        self.anchor = np.full((2, R), -1)  # the anchor epoch, -1: none
        self.t_anchor = np.zeros((2, R))
        self.delta = np.zeros((2, R, _NAV))  # nominal less chain, in the error states' convention
        self.res = np.zeros((2, R, n_sats))  # raw code residual at the anchor, by satellite slot (m)
        self.var = np.zeros((2, R, n_sats))  # its range-error budget's variance (m^2)
        self.ok = np.zeros((2, R, n_sats), dtype=bool)  # a reference for the satellite
        self.vel_sigma = np.zeros((2, R))  # the anchor's 3-D velocity sigma (m/s)
        self.f_max = np.zeros((2, R))  # the largest mean specific force of an interval since (m/s^2)
        self.hist = ([], [])  # per chain: (epoch, time s, d (R, 3), trace (R,), tested (R,))
        self.hold_k = np.full((2, R), -1)  # a failure held since this epoch, -1: none


class ImuWatch:
    """The watch of one :class:`~fgsar.estimators.ekf.filter._Filter` (its runs at once): fed
    by :meth:`propagate` (each propagation step), :meth:`fed_back` (each feedback), :meth:`forget`
    (a satellite's confirmed range-error jump) and :meth:`observe` (each GNSS epoch, after its
    updates); see the module docstring."""

    def __init__(self, filt, span_s, attitude_first=False, code_steps=False):
        self.f = filt
        self.span_s = float(span_s)
        self.attitude_first = bool(attitude_first)
        self.code_steps_judged = bool(code_steps)
        R = filt.R
        self.gate = gate_thresholds(filt.opt.gate_sigma, 3)[3]
        self.c = _Chains(R, filt.n_sats)
        self.raw_rx = noise.receiver("sgps")  # the rover's own code, not station-corrected
        self.tau_s = filt.spec.pseudorange_correlation_time_s
        self.code_var_m2 = np.nan  # the code noise's variance (white equivalent, m^2), set at an anchor
        self.t = filt.missions[0].gnss.time_s
        self.sv_id = filt.missions[0].gnss.sv_id
        self.dv_int = np.zeros((R, 3))
        self.dt_int = 0.0
        # Epochs of checkpoints the repairs can reach back to (``Replay``): a chain's anchor is at
        # most about a span back, an escalation's intervals about two
        dt_min = float(np.min(np.diff(self.t))) if self.t.size > 1 else 1.0
        self.reach = int(np.ceil(2.5 * self.span_s / max(dt_min, 1e-3))) + 4
        # per run: (epoch found, intervals, chi-square, escalated, replayed)
        self.repairs = [[] for _ in range(R)]
        self.largest_chi2 = np.zeros(R)  # the largest statistic, per run (clean-data checks)
        self.count = np.zeros(R, dtype=np.int64)  # repairs made, per run
        self.code_steps = np.zeros(R, dtype=np.int64)  # failures judged code steps, per run

    # ------------------------------------------------------------ hooks
    def propagate(self, phi, dv_b, dt_s):
        """A propagation step: ``phi`` (R, n, n) its transition, ``dv_b`` (R, s, 3) the
        compensated velocity increments it integrated over ``dt_s``."""
        self.c.delta = np.einsum("rij,crj->cri", phi[:, :_NAV, :_NAV], self.c.delta)
        self.dv_int += dv_b.sum(axis=1)
        self.dt_int += float(dt_s)

    def fed_back(self, x):
        """A feedback of the navigation error states ``x[:, :9]`` into the nominal state."""
        self.c.delta -= x[None, :, :_NAV]

    def forget(self, runs, slots):
        """Satellites (slots) whose range-error jump was confirmed in ``runs``: not the antenna's."""
        self.c.ok[:, runs, slots] = False

    # ------------------------------------------------------------ the test
    @staticmethod
    def _c_en(nav):
        lla = earth.ecef_to_geodetic(nav.r_e)
        return earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1])

    def _antenna(self, nav, delta, c_en):
        """The chains' antennas (..., R, 3) in ECEF: the nominal state less the deviations
        ``delta`` (..., R, 9) (``c_en``: the nominal state's NED-to-ECEF rotation)."""
        r = nav.r_e - np.einsum("rij,...rj->...ri", c_en, delta[..., :3])
        tilt = np.eye(3) + skew(delta[..., 6:9])  # C_nb of the chain = (I + [psi x]) C_nb of the nominal
        C_eb = c_en @ tilt @ np.swapaxes(c_en, -1, -2) @ nav.C_eb
        return r + np.einsum("...rij,j->...ri", C_eb, self.f.spec.gps_lever_arm_b_m)

    def _residual(self, k, ant):
        """Raw code residuals (..., R, C) at epoch k from antennas ``ant`` (..., R, 3), and the
        lines of sight."""
        sv = self.f.obs["rover", "sv_position_e_m"][:, k]
        rng = sv - ant[..., None, :]
        dist = np.sqrt(np.einsum("...cj,...cj->...c", rng, rng))
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.f.obs["rover", "pseudorange_m"][:, k] - dist, rng / dist[..., None]

    def _anchor(self, i, runs, k, nav, P, taken):
        c, f = self.c, self.f
        ids = self.sv_id[k]
        ch = np.flatnonzero(ids > 0)
        c.anchor[i, runs] = -1
        c.hold_k[i, runs] = -1
        c.ok[i, runs] = False
        if ch.size == 0:
            return
        ant = self._antenna(nav, np.zeros((f.R, _NAV)), self._c_en(nav))
        res, _ = self._residual(k, ant)
        nz = noise.gnss_noise(f.spec, self.raw_rx, ant, f.obs["rover", "sv_position_e_m"][:, k][:, ch])
        self.code_var_m2 = float(nz.code_sigma_m) ** 2
        slots = f.sat_slot[ids[ch]]
        use = taken[:, ch] & runs[:, None]
        r, j = np.nonzero(use)
        c.res[i, r, slots[j]] = res[r, ch[j]]
        c.var[i, r, slots[j]] = nz.range_error_var_m2[r, j]
        c.ok[i, r, slots[j]] = True
        go = runs & (np.count_nonzero(use, axis=1) >= 4)
        c.anchor[i, go] = k
        c.t_anchor[i, go] = self.t[k]
        c.delta[i, go] = 0.0
        c.vel_sigma[i, go] = np.sqrt(np.trace(P[go][:, 3:6, 3:6], axis1=1, axis2=2))
        c.f_max[i, go] = 0.0

    def _test(self, k, nav, taken, c_en):
        """Both chains at epoch k, in one pass: (d (2, R, 3), trace (2, R), chi-square (2, R),
        tested (2, R)), or None where no run's chain is due a test."""
        c, f = self.c, self.f
        ids = self.sv_id[k]
        span = self.t[k] - c.t_anchor
        live = (c.anchor >= 0) & (span >= IMU_WATCH_MIN_SPAN_S - 1e-9)
        if not live.any():
            return None
        slots = f.sat_slot[np.maximum(ids, 0)]
        ant = self._antenna(nav, c.delta, c_en)
        res, los = self._residual(k, ant)
        use = taken & (ids > 0)[None, :] & c.ok[:, :, slots] & live[..., None]
        if IMU_WATCH_SCREENED_MAX_M > 0.0:
            # the rows the screen left out, within the guard of the chain's rows' median change
            cand = np.isfinite(res) & (ids > 0)[None, :] & c.ok[:, :, slots] & live[..., None]
            dz = np.where(cand, res - c.res[:, :, slots], np.nan)
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a chain without rows: all NaN
                med = np.nanmedian(dz, axis=-1, keepdims=True)
                use = use | (cand & (np.abs(dz - med) < IMU_WATCH_SCREENED_MAX_M))
        z = np.where(use, res - c.res[:, :, slots], 0.0)
        los = np.where(use[..., None], los, 0.0)
        decay = 1.0 - np.exp(-span / self.tau_s)
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(use, 1.0 / (2.0 * self.code_var_m2 + 2.0 * c.var[:, :, slots] * decay[..., None]), 0.0)
        dr = dead_reckoning_var(c.vel_sigma, span, c.f_max)
        d, tr, chi2, ok = displacement_test(z, los, w, dr)
        tested = live & ok & (np.count_nonzero(use, axis=-1) >= 4)
        return d, tr, np.where(tested, chi2, 0.0), tested

    def observe(self, k, n, st, taken):
        """GNSS epoch k (event ``n`` of the filter's loop), after its updates and feedback: test
        both chains of every run, repair the runs that fail (their state in the loop's ``st``
        replayed), anchor the chains that are due. ``taken`` (R, C): the channels whose
        pseudoranges no screen left out at k."""
        c = self.c
        f_int = np.linalg.norm(self.dv_int, axis=1) / max(self.dt_int, 1e-9)
        self.dv_int[:] = 0.0
        self.dt_int = 0.0
        fails = []
        c.f_max = np.maximum(c.f_max, f_int)
        got = self._test(k, st.nav, taken, self._c_en(st.nav))
        for i in range(2 if got is not None else 0):
            d, tr, chi2, tested = (g[i] for g in got)
            if not tested.any():
                continue
            c.hist[i].append((k, self.t[k], d, tr, tested))
            self.largest_chi2 = np.maximum(self.largest_chi2, chi2)
            bad = tested & (chi2 > self.gate)
            if self.code_steps_judged:
                bad = self._judge(i, k, tested, bad)
            fails.append((i, chi2, bad))
        failed = np.zeros(self.f.R, dtype=bool)
        for i, chi2, bad in fails:
            for r in np.flatnonzero(bad & ~failed):
                if self.count[r] >= IMU_WATCH_MAX_REPAIRS:
                    continue
                failed[r] = True
                self._repair(r, i, k, n, float(chi2[r]), st)
        c.anchor[:, failed] = -1
        c.hold_k[:, failed] = -1
        t0 = self.t[0]
        for i in range(2):
            phase = np.floor((self.t[k] - t0) / self.span_s + 0.5 * i + 1e-9)
            due = (c.anchor[i] < 0) | (np.floor((c.t_anchor[i] - t0) / self.span_s + 0.5 * i + 1e-9) != phase)
            if due.any():
                self._anchor(i, due, k, st.nav, st.P, taken)
            start = c.anchor[i][c.anchor[i] >= 0]
            if start.size:
                oldest = int(start.min())
                c.hist[i][:] = [h for h in c.hist[i] if h[0] > oldest]
            else:
                c.hist[i].clear()

    # ------------------------------------------------------------ a code step or the IMU's
    def _judge(self, i, k, tested, bad):
        """Chain i at epoch k: its failures, and the failures it holds, judged a code step or the
        IMU's (``IMU_WATCH_CODE_STEP_EPOCHS``). A code step anchors the chain again (below, at k);
        returns the failures to repair now."""
        c = self.c
        out = bad.copy()
        for r in np.flatnonzero((bad | (c.hold_k[i] >= 0)) & tested):
            a = int(c.anchor[i, r])
            rows = [h for h in c.hist[i] if h[0] > a and h[4][r]]
            fits = jump_or_ramp(np.array([h[0] for h in rows]), np.array([h[1] for h in rows]),
                                np.array([h[2][r] for h in rows]), np.array([h[3][r] for h in rows]), a + 1,
                                lambda f: float(self.t[f - 1]))
            if fits is None:
                continue  # too few epochs to judge: repaired as it fails
            (_, rj, nj), (_, rv, _) = fits
            if c.hold_k[i, r] < 0:
                c.hold_k[i, r] = k
            early = nj <= IMU_WATCH_CODE_STEP_EPOCHS and k - c.hold_k[i, r] < IMU_WATCH_CODE_STEP_EPOCHS
            if early and rj <= rv:
                out[r] = False  # held: one epoch after a step fits either way
                continue
            c.hold_k[i, r] = -1
            if rj < rv:
                out[r] = False
                self.code_steps[r] += 1
                c.anchor[i, r] = -1  # anchored again below, at k
        return out

    # ------------------------------------------------------------ the repair
    def _repair(self, r, i, k, n, chi2, st):
        """Run r failed chain i at epoch k: its epochs since the flagged intervals replayed with the
        velocity freed on them (and the attitude, ``attitude_first``), or, for a second failure
        within a span of such a repair, that repair's intervals with the attitude freed too; with
        ``attitude_first`` there is nothing more to free then, and no replay is made (the same
        replay again would give the state the run has)."""
        last = self.repairs[r][-1] if self.repairs[r] else None
        if (IMU_WATCH_ESCALATE and last is not None and not last[3]
                and self.t[k] - self.t[last[0]] <= self.span_s):
            intervals, escalated = last[1], True
        else:
            intervals, escalated = self._locate(r, i), False
        q = np.zeros(self.f.L.n)
        q[3:6] = IMU_WATCH_FREED_VELOCITY_SIGMA_MPS**2
        if escalated or self.attitude_first:
            q[6:9] = IMU_WATCH_FREED_TILT_SIGMA_RAD**2
        if escalated and self.attitude_first:
            made = False
        else:
            made = self.f.replay(r, min(intervals) - 1, n, st, {f: np.diag(q) for f in intervals})
        self.repairs[r].append((k, intervals, chi2, escalated, made))
        self.count[r] += 1

    def _locate(self, r, i):
        """Run r's intervals around the best-fitting onset of a velocity step in chain i's
        displacements since its anchor (``dead_reckoning.step_fits``), every tied onset among them."""
        a = int(self.c.anchor[i, r])
        rows = [h for h in self.c.hist[i] if h[0] > a and h[4][r]]
        ks = np.array([h[0] for h in rows])
        fs, rss = step_fits(ks, np.array([h[1] for h in rows]), np.array([h[2][r] for h in rows]),
                            np.array([h[3][r] for h in rows]), a + 1, lambda f: float(self.t[f - 1]))
        # every candidate that fits about as well as the best: within round-off (the onsets before
        # the first epoch tested fit two points exactly alike, and a batch of runs rounds
        # otherwise than a run alone; the graph's takes the first), and within
        # ``IMU_WATCH_ONSET_CHI2`` (a tilt's displacement grows with the time squared, which a
        # velocity step fits best with a later onset)
        tied = fs[rss <= rss.min() + max(IMU_WATCH_TIE_CHI2, IMU_WATCH_ONSET_CHI2)]
        lo, hi = max(a + 1, int(tied.min()) - IMU_WATCH_FLAGGED), min(int(ks[-1]), int(tied.max()) + IMU_WATCH_FLAGGED)
        return list(range(lo, hi + 1))
