"""Marginal covariances from a QR Bayes tree (one square-root sweep) and the Estimate they go into."""

from __future__ import annotations

import time

import gtsam
import numpy as np
from scipy.linalg.lapack import dgeqrf, dtrtri
from threadpoolctl import threadpool_limits

from factors import keys as K
from fgsar.data.estimate import Estimate
from fgsar.errors import FgsarError
from fgsar.estimators.graph.solve import _unconstrained_message
from fgsar.models import earth


def marginals(tree, dims, keys):
    """Marginal covariances of ``keys`` from a Bayes tree (a QR elimination), in one top-down sweep.

    Each clique holds the conditional ``R x_F + S x_S = d`` (unit noise) on its frontal variables
    ``F`` given its separator ``S``. Going down from the root, each clique keeps a square root
    ``G`` of the joint covariance of ``F`` and ``S`` (``G G' = Sigma``),
    ``G = [[R^-1, -R^-1 S V], [0, V]]`` with ``V V' = Sigma_SS``; a child's ``V`` comes from a QR
    of the parent's ``G`` rows of the child's separator (every separator lies in its parent's
    variables). Square roots, not covariances, are propagated: on this stiff chain
    (relative positions known to 1e-5 m, absolute ones to metres, clocks in seconds) a
    covariance recursion loses 1-2 digits per clique (measured: 1e20 m^2 at the leaves of a
    300-epoch tree), while this one agrees with iSAM2's ``marginalCovariance`` to 1e-9
    relative (tested). Cost: one triangular inverse and one QR per clique, about 0.1 ms, where
    ``marginalCovariance`` walks each key's path to the root (1.9 ms a key at 1,200 epochs).
    Only the cliques of ``keys`` and their ancestors are visited.
    """
    with threadpool_limits(1, user_api="blas"):  # small matrices: BLAS threads only contend (measured 2x)
        return _marginals(tree, dims, keys)


def _marginals(tree, dims, keys):
    want = set(int(k) for k in keys)
    # The cliques the sweep visits: those holding an asked key and their paths to the root (a
    # clique's square root needs its parent's alone; the subtrees of the per-epoch scalar
    # variables, most of the tree, hold none: 1,473 of 8,128 cliques, sgps 1,200 s, measured).
    cliques, parent = {}, {}
    for key in want:
        c = tree[key]
        f = c.conditional().firstFrontalKey()
        while f not in cliques:
            cliques[f] = c
            if c.isRoot():
                parent[f] = None
                break
            c = c.parent()
            parent[f] = c.conditional().firstFrontalKey()
            f = parent[f]
    depth = {}
    for f in cliques:
        path = []
        g = f
        while g is not None and g not in depth:
            path.append(g)
            g = parent[g]
        d = -1 if g is None else depth[g]
        for h in reversed(path):
            d += 1
            depth[h] = d
    children = {}
    for p in parent.values():
        if p is not None:
            children[p] = children.get(p, 0) + 1
    store = {}  # square roots of the cliques whose children are still to come (memory: the frontier)
    out = {}
    upper = {}  # upper-triangle masks by size
    for f in sorted(cliques, key=depth.__getitem__):
        cond = cliques[f].conditional()
        ks = list(cond.keys())
        R, S = cond.R(), cond.S()
        nf, ns = R.shape[0], S.shape[1]
        Ri, info = dtrtri(R, lower=0)
        if info != 0:
            raise FgsarError(f"graph: singular conditional at variable {gtsam.Symbol(f).string()} (no information)")
        offs = {}
        pos = i = 0
        while pos < nf:
            offs[ks[i]] = (pos, pos + dims[ks[i]])
            pos += dims[ks[i]]
            i += 1
        if ns:
            Gp, offp = store[parent[f]]
            rows = []
            for k in ks[i:]:
                rows.extend(range(*offp[k]))
            qr_, _tau, _work, _info = dgeqrf(Gp[rows].T)
            mask = upper.get(ns)
            if mask is None:
                mask = upper[ns] = np.triu(np.ones((ns, ns)))
            V = (qr_[:ns] * mask).T  # Gp[rows] Gp[rows]' = V V'
            G = np.zeros((nf + ns, nf + ns))
            G[:nf, :nf] = Ri
            G[:nf, nf:] = -Ri @ (S @ V)
            G[nf:, nf:] = V
            for k in ks[i:]:
                offs[k] = (pos, pos + dims[k])
                pos += dims[k]
            left = children[parent[f]] = children[parent[f]] - 1
            if left == 0:
                del store[parent[f]]
        else:
            G = Ri
        if children.get(f):
            store[f] = (G, offs)
        for k in ks[:i]:
            if k in want:
                a, b = offs[k]
                out[k] = G[a:b] @ G[a:b].T
    return out


def _covariances(cov, values, n, target_ids, want_aircraft=True):
    """NED covariances of the aircraft at each epoch and ECEF covariances of the targets, from
    ``cov`` (key -> marginal covariance)."""
    Pp = np.full((n, 3, 3), np.nan)
    Pv = np.full((n, 3, 3), np.nan)
    Pa = np.full((n, 3, 3), np.nan)
    if want_aircraft:
        for k in range(n):
            pose = values.atPose3(K.X(k))
            c_eb = pose.rotation().matrix()
            lla = earth.ecef_to_geodetic(pose.translation())
            c_en = earth.ned_to_ecef_matrix(lla[0], lla[1])
            c_nb = c_en.T @ c_eb
            c = cov[K.X(k)]
            Pa[k] = c_nb @ c[:3, :3] @ c_nb.T
            Pp[k] = c_nb @ c[3:, 3:] @ c_nb.T
            Pv[k] = c_en.T @ cov[K.V(k)] @ c_en
    tc = np.stack([cov[K.T(int(t))] for t in target_ids]) if len(target_ids) else np.zeros((0, 3, 3))
    return Pp, Pv, Pa, tc


def _trajectory(values, n):
    poses = [values.atPose3(K.X(k)) for k in range(n)]
    pos = np.array([p.translation() for p in poses])
    att = np.array([p.rotation().matrix() for p in poses])
    vel = np.array([values.atVector(K.V(k)) for k in range(n)])
    return pos, vel, att


def _estimate(mission, name, smoothed, pos, vel, att, covs, tp, tc, elapsed, epoch_times, dim):
    bad = ~np.all(np.isfinite(pos), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise FgsarError(f"{name}: the solution is not finite from epoch {k} ({mission.gnss.time_s[k]:g} s); "
                         "implausible measurements in the input? (--huber bounds what an outlier can pull)")
    Pp, Pv, Pa = covs
    return Estimate(
        estimator=name, receiver=mission.receiver, smoothed=smoothed, time_s=mission.gnss.time_s.copy(),
        position_e_m=pos, velocity_e_mps=vel, C_eb=att, position_cov_n_m2=Pp, velocity_cov_n_m2ps2=Pv,
        attitude_cov_n_rad2=Pa, target_id=np.asarray(mission.targets.target_id, dtype=np.int32), target_position_e_m=tp,
        target_cov_e_m2=tc, innovations_standardized=np.zeros(0), compute_time_s=elapsed,
        epoch_compute_time_s=epoch_times, state_count=int(dim),
    )


def consistency(graph, values):
    """``(chi2_per_dof, dof)`` of a graph solution: twice its error over the factor rows less
    the variables' dimension (robust factors count their robust loss)."""
    rows = sum(graph.at(i).dim() for i in range(graph.size()) if graph.exists(i))
    dof = int(rows - values.dim())
    if dof <= 0:
        return float("nan"), 0
    return float(2.0 * graph.error(values) / dof), dof


def _smoothed_estimate(mission, name, graph, values, n, options, elapsed0, epoch_times, tree=None):
    """Estimate from a converged whole-mission solution, with covariances from a QR
    (square-root) elimination of all its factors (``tree``, or one made here at ``values``),
    by :func:`marginals` (measured: ``gtsam.Marginals`` (Cholesky) reports an indeterminate
    system on this graph; see the module docstring)."""
    t0 = time.perf_counter()
    tids = mission.targets.target_id
    want = [K.T(int(t)) for t in tids]
    if options.covariances:
        want += [K.X(k) for k in range(n)] + [K.V(k) for k in range(n)]
    try:
        if tree is None:
            gfg = graph.linearize(values)
            tree = gfg.eliminateMultifrontal(gtsam.Ordering.ColamdGaussianFactorGraph(gfg), gtsam.EliminateQR)
        cov = marginals(tree, values.dims(), want)
    except RuntimeError as err:
        raise FgsarError(_unconstrained_message(err)) from None
    Pp, Pv, Pa, tc1 = _covariances(cov, values, n, tids, options.covariances)
    pos, vel, att = _trajectory(values, n)
    tp = np.broadcast_to(np.array([values.atPoint3(K.T(int(t))) for t in tids]).reshape(len(tids), 3), (n, len(tids), 3))
    tc = np.broadcast_to(tc1, (n, len(tids), 3, 3))
    elapsed = elapsed0 + time.perf_counter() - t0
    est = _estimate(mission, name, 1, pos, vel, att, (Pp, Pv, Pa), tp.copy(), tc.copy(), elapsed, epoch_times,
                    values.dim())
    est.chi2_per_dof, est.chi2_dof = consistency(graph, values)
    return est
