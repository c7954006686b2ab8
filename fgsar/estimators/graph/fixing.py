"""Integer ambiguity resolution on the graph's float solution (LAMBDA, fed back as factors)."""

from __future__ import annotations

import gtsam
import numpy as np

from factors import keys as K
from factors import linear
from fgsar.errors import FgsarError
from fgsar.estimators import ambiguity
from fgsar.estimators.graph.solve import _isam2_params, _unconstrained_message


class AmbiguityFixer:
    """The integer combinations of single-difference ambiguities held fixed so far.

    Resolution is LAMBDA (:mod:`fgsar.estimators.ambiguity`) on the double differences of a set
    of arcs against its first arc (any reference gives the same integer lattice);
    each accepted combination that is not already implied by the fixed ones becomes
    a linear factor on the ``N`` variables with sigma
    ``options.fixed_ambiguity_sigma_cycles``. An epoch counts as fixed when every
    double difference of its arcs is implied by the fixed combinations.
    """

    def __init__(self, options):
        self.sigma = options.fixed_ambiguity_sigma_cycles
        self.rows = {}  # arc -> column
        self.fixed = np.zeros((0, 0))
        self.last = None  # the last Fix

    def _col(self, a):
        if a not in self.rows:
            self.rows[a] = len(self.rows)
            self.fixed = np.hstack([self.fixed, np.zeros((self.fixed.shape[0], 1))])
        return self.rows[a]

    def _dd(self, arcs):
        R = np.zeros((len(arcs) - 1, len(self.rows)))
        for r, a in enumerate(arcs[1:]):
            R[r, self.rows[a]] = 1.0
            R[r, self.rows[arcs[0]]] = -1.0
        return R

    def is_fixed(self, arcs):
        if len(arcs) < 2 or not self.fixed.shape[0] or any(a not in self.rows for a in arcs):
            return False
        R = self._dd(arcs)
        base = np.linalg.matrix_rank(self.fixed)
        return bool(np.linalg.matrix_rank(np.vstack([self.fixed, R])) == base)

    def resolve(self, arcs, n_float, Q, at, keys=None):
        """LAMBDA on arcs' float SD ambiguities ``n_float`` (cycles), joint covariance ``Q``.

        Returns a graph of the factors for the newly fixed combinations (possibly empty), on
        ``keys``, the arcs' variables (None: each arc's first, ``K.N(a)``; the spans of an arc are
        equated, ``GraphOptions.ambiguity_span_s``, so any of its variables serves).
        """
        arcs = list(arcs)
        keys = [K.N(a) for a in arcs] if keys is None else list(keys)
        out = gtsam.NonlinearFactorGraph()
        if len(arcs) < 2:
            return out
        for a in arcs:
            self._col(a)
        D = np.hstack([-np.ones((len(arcs) - 1, 1)), np.eye(len(arcs) - 1)])
        fix = ambiguity.resolve(D @ n_float, D @ Q @ D.T)
        self.last = fix
        if not fix.fixed:
            return out
        C = fix.combinations @ D
        rank = np.linalg.matrix_rank(self.fixed) if self.fixed.shape[0] else 0
        for row, z in zip(C, fix.integers):
            full = np.zeros(len(self.rows))
            for i, a in enumerate(arcs):
                full[self.rows[a]] = row[i]
            stacked = np.vstack([self.fixed, full])
            if np.linalg.matrix_rank(stacked) == rank:
                continue  # already implied by the fixed combinations
            self.fixed, rank = stacked, rank + 1
            nz = np.flatnonzero(row)
            out.add(linear.row_factor([(keys[i], float(row[i])) for i in nz], float(z), self.sigma, at))
        return out


def _fixed_dd(builder, k, value, width):
    """Double-difference ambiguities (cycles) of epoch k's channels against its first
    tracked channel, from ``value(key)``; NaN for the reference and untracked channels."""
    out = np.full(width, np.nan)
    keys, chans = builder.arc_keys_at[k], builder.channels_at[k]
    ref = value(keys[0])
    for key, j in zip(keys[1:], chans[1:]):
        out[j] = value(key) - ref
    return out


def _ambiguity_table(builder, flags, value):
    """(n, channels) fixed double-difference ambiguities (:func:`_fixed_dd`), NaN rows where float."""
    width = builder.m.gnss.sv_id.shape[1]
    table = np.full((builder.n, width), np.nan)
    for k in np.flatnonzero(flags):
        table[k] = _fixed_dd(builder, k, value, width)
    return table


def joint_ambiguities(solver, value, keys):
    """Float SD ambiguities (``value(key)``) of the variables ``keys`` and their joint marginal
    covariance, in the order of ``keys``."""
    joint = solver.jointMarginalCovariance(gtsam.KeyVector(list(keys)))
    Q = np.array([[joint.at(a, b)[0, 0] for b in keys] for a in keys])
    return np.array([value(key) for key in keys]), Q


def resolve_ambiguities(graph, values, builder, options, fixer=None):
    """LAMBDA on all float ambiguities of a converged whole-mission cpgps solution.

    Returns ``(factors, fixed_per_epoch, fixer)``: a graph of the new fixing factors,
    a bool per epoch (every double difference of the epoch fixed) and the fixer.
    """
    b = builder
    fixer = fixer or AmbiguityFixer(options)
    arcs = sorted({a for t in b.arcs_at.values() for a in t})
    out = gtsam.NonlinearFactorGraph()
    if len(arcs) >= 2:
        isam = gtsam.ISAM2(_isam2_params(options))
        try:
            isam.update(graph, values)
            n_sd, Q = joint_ambiguities(isam, values.atDouble, [K.N(a) for a in arcs])
        except RuntimeError as err:
            raise FgsarError(_unconstrained_message(err)) from None
        out = fixer.resolve(arcs, n_sd, Q, values)
    flags = np.zeros(b.n, dtype=bool)
    cache = {}
    for k, t in b.arcs_at.items():
        if t not in cache:
            cache[t] = fixer.is_fixed(t)
        flags[k] = cache[t]
    return out, flags, fixer
