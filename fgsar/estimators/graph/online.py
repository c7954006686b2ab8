"""The online estimators: iSAM2 (with its final smoothed solution) and the fixed-lag smoother."""

from __future__ import annotations

import time

import gtsam
import numpy as np

from factors import keys as K
from factors import linear
from fgsar.data.estimate import Estimate
from fgsar.data.mission import Mission, validate_mission
from fgsar.errors import FgsarError
from fgsar.estimators.graph.builder import GraphBuilder
from fgsar.estimators.graph.covariance import _estimate, _smoothed_estimate
from fgsar.estimators.graph.fixing import (
    AmbiguityFixer,
    _ambiguity_table,
    _fixed_dd,
    joint_ambiguities,
    resolve_ambiguities,
)
from fgsar.estimators.graph.nav import Nav
from fgsar.estimators.graph.options import FIXED_LAG_HOLD_TAUS, GraphOptions
from fgsar.estimators.graph.solve import _isam2_params, _solve_whole, _unconstrained_message, check_determined
from fgsar.models import earth, noise


def link_horizon_s(spec, fixed_lag):
    """How long (s) a satellite's range-error chain may link back across a gap.

    Fixed-lag: a satellite out of view keeps its last range-error variable in the window (as the
    EKF keeps its state), so its error comes back with it, for as long as the error is still
    correlated: ``FIXED_LAG_HOLD_TAUS`` correlation times. One variable per satellite at most, so
    the window stays bounded. iSAM2 and batch: always.
    """
    return FIXED_LAG_HOLD_TAUS * spec.pseudorange_correlation_time_s if fixed_lag else np.inf


class _Tracker:
    """The online solver: one iSAM2 (or fixed-lag smoother) fed epoch by epoch by a builder."""

    def __init__(self, builder: GraphBuilder, options: GraphOptions, fixed_lag: bool):
        self.b = builder
        self.opt = options
        self.fixed_lag = fixed_lag
        m = builder.m
        self.tids = [int(t) for t in m.targets.target_id]
        al = m.alignment
        self.nav = Nav(al.C_eb, al.position_e_m, al.velocity_e_mps)
        if fixed_lag:
            self.solver = gtsam.IncrementalFixedLagSmoother(options.lag_s, _isam2_params(options))
            if builder.link_horizon_s != link_horizon_s(builder.s, True):
                raise ValueError("fixed-lag: the builder needs link_horizon_s(spec, True)")
        else:
            self.solver = gtsam.ISAM2(_isam2_params(options))
        self.persistent = [K.T(t) for t in self.tids]
        self.imu_index = {}
        self.dd_index = {}  # epoch -> index of its double-difference rows in the solver (cpgps)
        self.sar_index = {}  # block number (builder.sar_blocks) -> factor index in the solver
        self.last_target = None
        self.pred_sigma_m = None  # the last epoch's 3-D position sigma (m): the next prediction's, for the screen
        self.prev_sigmas = None  # and its 3-D position (m) and velocity (m/s) sigmas, for the SAR screen
        self.fixer = None
        if options.fix_ambiguities and builder.rx.carrier and not fixed_lag:
            self.fixer = AmbiguityFixer(options)

    def process(self, k):
        """Add epoch k; returns the online answer at k (a dict of arrays, NED covariances)."""
        t0 = time.perf_counter()
        graph, vals, replaced = self.build(k)
        return self.absorb(k, graph, vals, t0, replaced=replaced)

    def build(self, k):
        """Epoch k's new factors and variables from the builder, predicted from this tracker's
        answer at k-1: ``(graph, values, replaced)``, ``replaced`` what the IMU watch changed in
        earlier epochs' factors: the IMU factors that replace their intervals' and the SAR blocks
        left out (the builder's ``imu_replaced`` and ``sar_dropped_now``)."""
        b, solver = self.b, self.solver
        if k == 0:
            return b.first(self.nav) + (((), ()),)
        key = K.B(int(b.seg[k - 1]))
        bias = solver.calculateEstimateConstantBias(key) if self.fixed_lag else self._bias(key)
        # SAR factors are linearized at the current target estimate.
        targets = None
        if b.sar_at.get(k) and self.last_target is not None and len(self.last_target[0]):
            targets = {t: self.last_target[0][i] for i, t in enumerate(self.tids)}
        graph, vals, _ = b.step(k, self.nav, None, bias, targets, self.pred_sigma_m, self.prev_sigmas)
        return graph, vals, (list(b.imu_replaced), list(b.sar_dropped_now))

    def keep(self, k):
        """Fixed-lag: the variables that live on after epoch k's step (target, SAR biases, the
        bias segment, held range errors, the ambiguities of arcs still tracked), re-stamped at
        each update so they stay in the window (read from the builder's state after its step k)."""
        b = self.b
        keep = self.persistent + [K.S(c) for c in b.sar_started] + [K.B(int(b.seg[k]))] + b.held_range_errors(k)
        if b.rx.carrier:
            keep += [b.arc_key(int(a)) for a in b.arc[b.prev_ids > 0]]
        return keep

    def absorb(self, k, graph, vals, t0, keep=None, replaced=((), ())):
        """Update the solver with epoch k's ``graph`` and ``vals`` (made by :meth:`build`, of
        this tracker or of the tracker it shares a builder with, :func:`isam2_and_fixed_lag`) and read the online
        answer at k; its ``compute_time_s`` is counted from ``t0``. ``keep``: fixed-lag, the
        :meth:`keep` list of epoch k when the builder has moved on (None: read now).
        ``replaced``: :meth:`build`'s, the IMU factors swapped for the earlier ones of their
        intervals and the SAR blocks removed, in the same update."""
        b, solver = self.b, self.solver
        remove = []
        imu_new, sar_out = replaced
        if imu_new:
            graph = gtsam.NonlinearFactorGraph(graph)  # the builder's graph may be another tracker's too
            for f, factor in imu_new:
                i = self._imu_factor_index(f)
                if i is None:  # fixed-lag: the interval has left the window, its information is the
                    continue  # marginal's (nothing to swap, and its variables are gone)
                remove.append(i)
                graph.add(factor)
        for i in sar_out:
            j = self._sar_factor_index(i)
            if j is not None:
                remove.append(j)
        try:
            if self.fixed_lag:
                keep = self.keep(k) if keep is None else keep
                stamp = self._stamp(float(b.t[k]))
                stamps = {int(key): stamp for key in list(vals.keys()) + keep}
                solver.update(graph, vals, stamps, remove)
            else:
                # At a target refresh, re-eliminate the targets last, into the root of the tree:
                # the clique of a target sinks by one level an epoch after its last
                # re-elimination, and its marginal and an exact estimate cost that depth (at
                # 1,200 s 0.6 s a refresh, growing with the mission, measured); re-eliminated at
                # each refresh, it is never deeper than the epochs since the last one.
                if k > 0 and self.tids and self._target_fresh(k):
                    p = self._targets_to_root(vals, K.B(int(b.seg[k])))
                    if remove:
                        p.removeFactorIndices = remove
                    res = solver.update(graph, vals, p)
                elif remove:
                    res = solver.update(graph, vals, remove)
                else:
                    res = solver.update(graph, vals)
                new_idx = res.getNewFactorsIndices()
                if k > 0:
                    self.imu_index[k] = new_idx[b.imu_local]
                for i, (f, _) in enumerate(imu_new):
                    self.imu_index[f] = new_idx[graph.size() - len(imu_new) + i]
                if b.dd_local >= 0:
                    self.dd_index[k] = new_idx[b.dd_local]
                first_block = len(b.sar_blocks) - len(b.sar_local)
                for i, loc in enumerate(b.sar_local):
                    self.sar_index[first_block + i] = new_idx[loc]
        except RuntimeError as err:
            raise FgsarError(_unconstrained_message(err)) from None
        fixed = False
        if self.fixer is not None:
            fixed = self._fix(k)
        if self.fixed_lag:
            pose = solver.calculateEstimatePose3(K.X(k))
            nav = Nav(pose.rotation().matrix(), pose.translation(), solver.calculateEstimateVector(K.V(k)))
        else:  # the linearization point (0.01 ms to read at 1,200 epochs, measured) plus the delta
            theta = solver.getLinearizationPoint()  # (a fix's update may relinearize the new variables)
            pose = theta.atPose3(K.X(k)).retract(self._delta(K.X(k)))
            nav = Nav(pose.rotation().matrix(), pose.translation(), theta.atVector(K.V(k)) + self._delta(K.V(k)))
        self.nav = nav
        lla = earth.ecef_to_geodetic(nav.r_e)
        c_en = earth.ned_to_ecef_matrix(lla[0], lla[1])
        c_nb = c_en.T @ nav.C_eb
        if self.fixed_lag:  # one joint marginal of the two: where the separators hold tracked arcs'
            # ambiguities (cpgps) each marginal walks them again (probe_lag_joint_reads_cpgps, fresh
            # seed: fixed-lag sgps 0.90, cpgps 0.94 of the time; seed 6000: 0.99 / 0.88; sigmas equal
            # to 6e-11 relative); in iSAM2's tree the two cost the same
            jm = solver.getISAM2().jointMarginalCovariance([K.X(k), K.V(k)])
            cov, cov_v = jm.at(K.X(k), K.X(k)), jm.at(K.V(k), K.V(k))
        else:
            cov, cov_v = solver.marginalCovariance(K.X(k)), solver.marginalCovariance(K.V(k))
        self.pred_sigma_m = float(np.sqrt(np.trace(cov[3:, 3:])))
        self.prev_sigmas = (self.pred_sigma_m, float(np.sqrt(np.trace(cov_v))))
        out = {
            "time_s": float(b.t[k]), "position_e_m": nav.r_e, "velocity_e_mps": nav.v_e, "C_eb": nav.C_eb,
            "attitude_cov_n_rad2": c_nb @ cov[:3, :3] @ c_nb.T, "position_cov_n_m2": c_nb @ cov[3:, 3:] @ c_nb.T,
            "velocity_cov_n_m2ps2": c_en.T @ cov_v @ c_en,
        }
        # The target moves with every epoch's data (through its correlation with the aircraft
        # at the looks); it is refreshed at each look and every ``target_every`` epochs, and
        # carried between. iSAM2 re-eliminated it at the root in this update, so its delta is
        # current (an update re-eliminates the root, and a fix's update after it the root's
        # path); the fixed-lag smoother's tree cannot be told so, and takes a full solve.
        if self._target_fresh(k) and self.tids:
            if self.fixed_lag:
                best = solver.getISAM2().calculateBestEstimate()
                pos = [best.atPoint3(K.T(t)) for t in self.tids]
            else:
                pos = [self.solver.getLinearizationPoint().atPoint3(K.T(t)) + self._delta(K.T(t)) for t in self.tids]
            self.last_target = (np.array(pos), np.array([solver.marginalCovariance(K.T(t)) for t in self.tids]))
        elif not self.tids:
            self.last_target = (np.zeros((0, 3)), np.zeros((0, 3, 3)))
        out["target_position_e_m"], out["target_cov_e_m2"] = self.last_target
        out["ambiguity_fixed"] = fixed
        if self.fixer is not None:
            width = b.m.gnss.sv_id.shape[1]
            out["ambiguity_dd_cycles"] = (_fixed_dd(b, k, solver.calculateEstimateDouble, width) if fixed
                                          else np.full(width, np.nan))
        out["compute_time_s"] = time.perf_counter() - t0
        return out

    def _imu_factor_index(self, f):
        """The solver's index of interval f's IMU factor: iSAM2's from its updates' results; the
        fixed-lag smoother's (whose update does not return them) found by its keys in the window
        (None once it has left it)."""
        if not self.fixed_lag:
            return int(self.imu_index[f])
        return self._window_index([K.X(f - 1), K.V(f - 1), K.X(f), K.V(f), K.B(int(self.b.seg[f - 1]))])

    def _sar_factor_index(self, i):
        """The solver's index of SAR block i's factor (as :meth:`_imu_factor_index`); iSAM2's
        record of it is dropped with it."""
        if not self.fixed_lag:
            return int(self.sar_index.pop(i))
        return self._window_index(self.b.sar_keys[i])

    def _window_index(self, keys):
        """The index of the newest factor on exactly ``keys`` in the fixed-lag smoother's window,
        or None when it has left the window (a repair of an interval older than the lag: the
        marginal already holds what the factor said)."""
        factors = self.solver.getISAM2().getFactorsUnsafe()
        for i in range(factors.size() - 1, -1, -1):
            if factors.exists(i) and list(factors.at(i).keys()) == keys:
                return i
        return None

    def _stamp(self, t_s):
        """Fixed-lag timestamp of the variables of an epoch at ``t_s``: the start of its block of
        ``lag_marginalize_every_s`` (the smoother's clock then advances, and marginalizes, once
        a block), or ``t_s`` itself when blocks are off."""
        every = self.opt.lag_marginalize_every_s
        if every <= 0.0:
            return t_s
        t0 = float(self.b.t[0])
        return t0 + np.floor((t_s - t0) / every + 1e-9) * every

    def _target_fresh(self, k):
        b = self.b
        return (self.last_target is None or k in b.sar_at or (k - 1) in b.sar_at or k % self.opt.target_every == 0
                or k == b.n_final - 1)

    def _targets_to_root(self, vals, bias_key):
        """iSAM2 update parameters that re-eliminate the targets after this epoch's new variables
        and its bias (constraining all the new factors' variables last instead, as iSAM2's default
        ordering does, ran out of memory on a 300 s mission: measured). The bias goes with the new
        variables because the next epoch reads it: left to the ordering, its marginal cost 15 ms
        a read at these epochs (cpgps, 1,200 s; measured)."""
        p = gtsam.ISAM2UpdateParams()
        groups = gtsam.KeyGroupMap()
        for key in list(vals.keys()) + [bias_key]:  # the new variables last...
            groups.insert2(key, 1)
        reelim = gtsam.KeyList()
        for t in self.tids:  # ...but for the targets
            groups.insert2(K.T(t), 2)
            reelim.push_back(K.T(t))
        p.constrainedKeys = groups
        p.extraReelimKeys = reelim
        return p

    def _fix(self, k):
        """Try LAMBDA on the tracked arcs every ``fix_every`` epochs while some are float."""
        arcs = self.b.arcs_at.get(k)
        if not arcs:
            return False
        order = np.argsort(arcs)
        arcs = [arcs[i] for i in order]
        keys = [self.b.arc_keys_at[k][i] for i in order]
        if self.fixer.is_fixed(arcs):
            return True
        if k % self.opt.fix_every:
            return False
        # The tracked arcs' ambiguities sit in the re-eliminated top of the tree (the newest
        # factors involve them), so their deltas are current without a full back-substitution.
        n_sd, Q = joint_ambiguities(self.solver, self.solver.calculateEstimateDouble, keys)
        at = gtsam.Values()  # the fixing rows are linear: any point serves, and a copy of the whole
        for key, x in zip(keys, n_sd):  # linearization point would cost time growing with the mission
            linear.insert_double(at, key, x)
        fixes = self.fixer.resolve(arcs, n_sd, Q, at, keys)
        if fixes.size():
            self.solver.update(fixes, gtsam.Values())
        return self.fixer.is_fixed(arcs)

    # Reading the online answer. ``calculateEstimate`` would first bring every variable's delta
    # up to date (GTSAM's wildfire back-substitution), and every clique whose separator holds a
    # root variable (the targets, the ambiguities of the tracked arcs: variables alive since
    # their first epoch) is back-substituted on that pass, so each read cost time growing with
    # the mission (cpgps, 1,200 s: 22 ms an epoch, half of iSAM2's time; measured 2026-12-17).
    # The variables read here sit at the top of the tree, and the mean of a variable's marginal
    # is its delta, computed on the path to the root only (the marginals' own cost). GTSAM still
    # brings every delta up to date itself before it checks relinearization (every
    # ``relinearizeSkip`` updates) and for the smoothed answer.

    def _delta(self, key):
        """The current delta of one variable from the tree (the mean of its marginal)."""
        return self.solver.marginalFactor(key, gtsam.EliminateQR).solve(gtsam.VectorValues()).at(key)

    def _bias(self, key):
        return self.solver.getLinearizationPoint().atConstantBias(key).retract(self._delta(key))


def _online(mission, options, fixed_lag, progress=None, smoothed=True):
    validate_mission(mission)
    check_determined(mission)
    t_start = time.perf_counter()
    b = GraphBuilder(mission, options, link_horizon_s=link_horizon_s(mission.spec, fixed_lag), complete=True,
                     keep_fold_parts=smoothed and not fixed_lag, watch_imu=True)  # the smoothed answer folds the IMU factors
    tr = _Tracker(b, options, fixed_lag)
    snaps = []
    for k in range(b.n):
        snaps.append(tr.process(k))
        if progress is not None:
            progress(k + 1, b.n)
    online = _online_answer(mission, tr, snaps, time.perf_counter() - t_start)
    if fixed_lag or not smoothed:
        return online, None
    return online, _smoothed_answer(mission, options, tr, online, snaps)


def shares_builder(mission, options):
    """Whether :func:`isam2_and_fixed_lag` runs the two on one builder: when the
    builders of the two would make the same factors (the mission no longer than the fixed-lag
    smoother's range-error link horizon, ``link_horizon_s``, so no link reaches past it) and
    iSAM2 makes no ambiguity fixes (which would move the shared predictions)."""
    t = mission.gnss.time_s
    span_s = float(t[-1] - t[0]) if t.size else 0.0
    fixer = options.fix_ambiguities and noise.receiver(mission.receiver).carrier
    return not fixer and span_s <= link_horizon_s(mission.spec, True)


def isam2_and_fixed_lag(mission: Mission, options: GraphOptions = GraphOptions(), progress=None, smoothed=True,
                        timing: dict | None = None):
    """iSAM2 and the fixed-lag smoother on one mission: ``(isam2 online, isam2 smoothed or None,
    fixed-lag)``, as :func:`isam2` and :func:`fixed_lag` give them.

    Where :func:`shares_builder` allows, the two share one builder: each epoch's factors are made
    once, from iSAM2's online answer at the epoch before; iSAM2 takes them as they are made and
    the fixed-lag smoother takes the same factors after it (each estimator's answer is its own
    solver's). iSAM2's answers are then the bit-for-bit answers of :func:`isam2`; the fixed-lag
    smoother's factors are linearized and screened at iSAM2's online answer instead of its own,
    which is the same filtered answer (marginalizing keeps the information): its answers differ
    from :func:`fixed_lag`'s by the two solvers' rounding and relinearization, and would by more
    only where a screen's test fell within that rounding of its threshold
    (``benchmarks/results/probe-online-pair.json``: 3.2e-7 m at most). Each answer's
    ``compute_time_s`` counts the shared builder in full, as if it had run alone; ``timing``, a
    dict, gets that builder's time as ``"shared_build_s"`` (0.0 when not shared), so a sum of the
    two can count it once. Otherwise the two run one after the other.
    """
    validate_mission(mission)
    check_determined(mission)
    if timing is not None:
        timing["shared_build_s"] = 0.0
    if not shares_builder(mission, options):
        online, smooth = _online(mission, options, False, progress, smoothed)
        return online, smooth, _online(mission, options, True)[0]
    t_start = time.perf_counter()
    b = GraphBuilder(mission, options, link_horizon_s=link_horizon_s(mission.spec, True), complete=True,
                     keep_fold_parts=smoothed, watch_imu=True)
    tr, lag = _Tracker(b, options, False), _Tracker(b, options, True)
    setup_s = time.perf_counter() - t_start
    # iSAM2 first, keeping each epoch's factors, then the fixed-lag smoother on them: one pass
    # after the other (interleaved epoch by epoch, the two solvers' trees and the builder shared
    # the cores' caches: build 15 %, iSAM2's updates 11 % slower; measured, sgps 1,200 s).
    snaps, lag_snaps, epochs = [], [], []
    shared_s = setup_s
    for k in range(b.n):
        t0 = time.perf_counter()
        graph, vals, replaced = tr.build(k)
        built_s = time.perf_counter() - t0
        shared_s += built_s
        epochs.append((graph, vals, lag.keep(k), built_s, replaced))
        snaps.append(tr.absorb(k, graph, vals, t0, replaced=replaced))
        if progress is not None:
            progress(k + 1, 2 * b.n)
    for k in range(b.n):
        graph, vals, keep, built_s, replaced = epochs[k]
        epochs[k] = None
        lag_snaps.append(lag.absorb(k, graph, vals, time.perf_counter() - built_s, keep, replaced))
        if progress is not None:
            progress(b.n + k + 1, 2 * b.n)
    if timing is not None:
        timing["shared_build_s"] = shared_s
    fl = _online_answer(mission, lag, lag_snaps, setup_s + sum(sn["compute_time_s"] for sn in lag_snaps))
    online = _online_answer(mission, tr, snaps, setup_s + sum(sn["compute_time_s"] for sn in snaps))
    return online, (_smoothed_answer(mission, options, tr, online, snaps) if smoothed else None), fl


def _online_answer(mission, tr, snaps, elapsed):
    """The online Estimate of tracker ``tr`` from its per-epoch answers ``snaps``."""
    b, solver = tr.b, tr.solver
    stack = lambda key: np.stack([sn[key] for sn in snaps])  # noqa: E731
    pos, vel, att = stack("position_e_m"), stack("velocity_e_mps"), stack("C_eb")
    Pp, Pv, Pa = stack("position_cov_n_m2"), stack("velocity_cov_n_m2ps2"), stack("attitude_cov_n_rad2")
    tp, tc = stack("target_position_e_m"), stack("target_cov_e_m2")
    times = np.array([sn["compute_time_s"] for sn in snaps])
    name = "fixed-lag" if tr.fixed_lag else "isam2"
    online = _estimate(mission, name, 0, pos, vel, att, (Pp, Pv, Pa), tp, tc, elapsed, times,
                       solver.getLinearizationPoint().dim())
    if tr.fixer is not None:
        online.ambiguity_fixed = np.array([sn["ambiguity_fixed"] for sn in snaps], dtype=bool)
        online.ambiguity_dd_cycles = stack("ambiguity_dd_cycles")
    online.rejected_measurements = len(b.rejected)
    online.rejected_by_kind = b.rejected_by_kind()
    return online


def _smoothed_answer(mission, options, tr, online, snaps):
    """iSAM2's final whole-mission answer from tracker ``tr`` after its last epoch (``online``:
    its online Estimate, whose chi-square it takes)."""
    b, solver, n = tr.b, tr.solver, tr.b.n
    elapsed = online.compute_time_s
    times = np.array([sn["compute_time_s"] for sn in snaps])
    imu_index = np.full(n, -1)
    for k, i in tr.imu_index.items():
        imu_index[k] = i
    # Smoothed: iterate iSAM2 to convergence on the whole graph, covariances by QR.
    t0 = time.perf_counter()
    values = _converge(solver, n, options)
    factors = solver.getFactorsUnsafe()
    graph = gtsam.NonlinearFactorGraph()
    slot = {}
    for i in range(factors.size()):
        if factors.exists(i):
            slot[i] = graph.size()
            graph.add(factors.at(i))
    tree, iterations = None, 0
    whole = lambda values: _solve_whole(graph, values, options, n_epochs=n)  # noqa: E731  (as the batch smoother)
    for _ in range(options.isam2_max_outer):
        if not any(b.rebuild_due(values)):
            break
        for i, f in b.sar_factors_at(values):
            graph.replace(slot[int(tr.sar_index[i])], f)
        # The double-difference rows were linearized at the online predictions (metres off in the
        # first epochs after the alignment): at the solution they move it by centimetres (measured).
        for k, f in b.dd_factors_at(values):
            graph.replace(slot[int(tr.dd_index[k])], f)
        # Recompensate the IMU factors at the smoothed trajectory and solve the whole factor
        # set at once: swapping 1,200 factors inside the incremental tree costs 80 s a swap at
        # 600 epochs (measured).
        for k, f in b.imu_factors_at(values):
            graph.replace(slot[int(imu_index[k])], f)
        values, tree, its = whole(values)
        iterations += its
    flags = None
    if tr.fixer is not None:  # what the whole mission fixes beyond the online fixes
        fixes, flags, _ = resolve_ambiguities(graph, values, b, options, tr.fixer)
        if fixes.size():
            graph.push_back(fixes)
            values, tree, its = whole(values)
            iterations += its
    smoothed = _smoothed_estimate(mission, "isam2", graph, values, n, options, elapsed + time.perf_counter() - t0,
                                  times, tree)
    smoothed.solver_iterations = iterations
    smoothed.rejected_measurements = len(b.rejected)
    smoothed.rejected_by_kind = b.rejected_by_kind()
    online.chi2_per_dof, online.chi2_dof = smoothed.chi2_per_dof, smoothed.chi2_dof  # the same data, at the end
    if flags is not None:
        smoothed.ambiguity_fixed, smoothed.ambiguity_dd_cycles = flags, _ambiguity_table(b, flags, values.atDouble)
    return smoothed


def _converge(solver, n, options):
    """Run iSAM2 updates (relinearizing) until the trajectory moves less than 0.1 mm."""
    values = solver.calculateBestEstimate()
    for _ in range(options.max_iterations):
        solver.update()
        new = solver.calculateBestEstimate()
        moved = max(float(np.linalg.norm(new.atPose3(K.X(k)).translation() - values.atPose3(K.X(k)).translation()))
                    for k in range(n))
        values = new
        if moved < 1e-4:
            break
    return values


def isam2(mission: Mission, options: GraphOptions = GraphOptions(), progress=None, smoothed=True):
    """Incremental estimation, epoch by epoch as the data would arrive in flight.

    Returns ``(online, smoothed)``: the estimate available at each epoch (with
    its covariance) and the final whole-mission solution (None when ``smoothed`` is False: the
    whole-mission solution is the batch smoother's, to 1 cm, at a quarter to a third of iSAM2's
    time, ``benchmarks/results/probe-online-reads.json``).
    """
    return _online(mission, options, False, progress, smoothed)


def fixed_lag(mission: Mission, options: GraphOptions = GraphOptions(), progress=None) -> Estimate:
    """Bounded-memory online smoothing over the last ``options.lag_s`` seconds."""
    return _online(mission, options, True, progress)[0]
