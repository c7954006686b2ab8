"""Integer ambiguity resolution: LAMBDA (decorrelation and search), ratio test.

Teunissen's Least-squares AMBiguity Decorrelation Adjustment, in the
modified form of Chang, Yang & Zhou (2005, "MLAMBDA", J. Geodesy 79): the
float ambiguities ``a`` (cycles) with covariance ``Q`` are

1. factored as ``Q = L' diag(d) L`` (``L`` unit lower triangular),
2. decorrelated by an integer unimodular ``Z`` (integer Gauss transforms and
   permutations until ``|L_ij| <= 1/2`` and the conditional variances are
   ordered), so that ``z = Z' a`` has a nearly diagonal covariance,
3. searched for the integer vectors with the two smallest distances
   ``(z - z_hat)' Q_z^-1 (z - z_hat)`` by depth-first enumeration with a
   shrinking ellipsoid,

and mapped back, ``a_fixed = Z'^-1 z_fixed``. Acceptance is the usual ratio test
(second-best distance over best) together with the bootstrapped success rate
(Teunissen 1998), a lower bound of the probability that the
integers are right.

Pure numpy; no GTSAM here. The graph estimators call :func:`resolve` with the
float ambiguities and their marginal covariance.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import erf, sqrt

import numpy as np

#: Ratio-test threshold (a CHOICE: 3 is the customary fixed threshold, e.g. RTKLIB's default).
RATIO_THRESHOLD = 3.0
#: Bootstrapped success rate required as well (a CHOICE: one wrong fix in a thousand).
MIN_SUCCESS_RATE = 0.999


def ldl(Q):
    """``Q = L' diag(d) L`` with ``L`` unit lower triangular (factored from the last row up)."""
    A = np.array(Q, dtype=float, copy=True)
    n = A.shape[0]
    L = np.zeros((n, n))
    d = np.zeros(n)
    for i in range(n - 1, -1, -1):
        d[i] = A[i, i]
        if not d[i] > 0.0:
            raise np.linalg.LinAlgError("ambiguity covariance is not positive definite")
        L[i, : i + 1] = A[i, : i + 1] / np.sqrt(d[i])
        for j in range(i):
            A[j, : j + 1] -= L[i, : j + 1] * L[i, j]
        L[i, : i + 1] /= L[i, i]
    return L, d


def _gauss(L, Z, i, j):
    mu = np.round(L[i, j])
    if mu != 0.0:
        L[i:, j] -= mu * L[i:, i]
        Z[:, j] -= mu * Z[:, i]


def _permute(L, d, j, delta, Z):
    eta = d[j] / delta
    lam = d[j + 1] * L[j + 1, j] / delta
    d[j] = eta * d[j + 1]
    d[j + 1] = delta
    a0 = L[j, :j].copy()
    a1 = L[j + 1, :j].copy()
    L[j, :j] = -L[j + 1, j] * a0 + a1
    L[j + 1, :j] = eta * a0 + lam * a1
    L[j + 1, j] = lam
    L[j + 2 :, [j, j + 1]] = L[j + 2 :, [j + 1, j]]
    Z[:, [j, j + 1]] = Z[:, [j + 1, j]]


def reduction(L, d):
    """Decorrelate in place; returns the unimodular integer matrix ``Z`` (float-typed)."""
    n = d.size
    Z = np.eye(n)
    j = k = n - 2
    while j >= 0:
        if j <= k:
            for i in range(j + 1, n):
                _gauss(L, Z, i, j)
        delta = d[j] + L[j + 1, j] ** 2 * d[j + 1]
        if delta + 1e-9 * d[j + 1] < d[j + 1]:
            _permute(L, d, j, delta, Z)
            k = j
            j = n - 2
        else:
            j -= 1
    return Z


def search(L, d, zs, m=2):
    """The ``m`` integer vectors closest to ``zs`` in the metric ``(L' diag(d) L)^-1``.

    Returns ``(candidates (n, m), distances (m,))``, best first.
    """
    n = d.size
    S = np.zeros((n, n))
    dist = np.zeros(n)
    zb = np.zeros(n)
    z = np.zeros(n)
    step = np.zeros(n)
    cands = np.zeros((n, m))
    s = np.full(m, np.inf)
    found = 0
    imax = 0
    maxdist = np.inf
    k = n - 1
    zb[k] = zs[k]
    z[k] = np.round(zb[k])
    y = zb[k] - z[k]
    step[k] = 1.0 if y > 0 else -1.0
    for _ in range(10_000_000):
        newdist = dist[k] + y * y / d[k]
        if newdist < maxdist:
            if k != 0:
                k -= 1
                dist[k] = newdist
                S[k, : k + 1] = S[k + 1, : k + 1] + (z[k + 1] - zb[k + 1]) * L[k + 1, : k + 1]
                zb[k] = zs[k] + S[k, k]
                z[k] = np.round(zb[k])
                y = zb[k] - z[k]
                step[k] = 1.0 if y > 0 else -1.0
            else:
                if found < m:
                    if found == 0 or newdist > s[imax]:
                        imax = found
                    cands[:, found] = z
                    s[found] = newdist
                    found += 1
                else:
                    if newdist < s[imax]:
                        cands[:, imax] = z
                        s[imax] = newdist
                        imax = int(np.argmax(s))
                    maxdist = s[imax]
                z[0] += step[0]
                y = zb[0] - z[0]
                step[0] = -step[0] - np.sign(step[0])
        else:
            if k == n - 1:
                break
            k += 1
            z[k] += step[k]
            y = zb[k] - z[k]
            step[k] = -step[k] - np.sign(step[k])
    else:  # pragma: no cover - a covariance this ill-posed is refused before the search
        raise RuntimeError("LAMBDA search did not terminate")
    order = np.argsort(s)
    return cands[:, order], s[order]


def success_rate(d):
    """Bootstrapped success rate from the decorrelated conditional variances ``d``."""
    return float(np.prod([erf(1.0 / (2.0 * sqrt(2.0 * di))) for di in d]))


@dataclass(frozen=True)
class Fix:
    """Result of an ambiguity resolution.

    ``combinations @ a = integers`` holds for the fixed part: the identity and the
    best integer vector for a full fix, a few decorrelated integer combinations of
    the ambiguities for a partial one, no rows when nothing passed the tests.
    """

    combinations: np.ndarray  # (k, n) integer rows
    integers: np.ndarray  # (k,)
    ratio: float  # second-best over best squared distance of the accepted (or last tried) set
    success_rate: float

    @property
    def fixed(self) -> bool:
        return self.integers.size > 0

    @property
    def full(self) -> bool:
        return self.integers.size == self.combinations.shape[1] and self.fixed


def lambda_search(a_float, Q, m=2):
    """Integer least squares by LAMBDA: ``(candidates (n, m), distances (m,), Z, d)``."""
    a = np.asarray(a_float, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if a.ndim != 1 or Q.shape != (a.size, a.size) or a.size == 0:
        raise ValueError(f"ambiguities: expected a vector and its square covariance, got {a.shape} and {Q.shape}")
    if not np.all(np.isfinite(a)) or not np.all(np.isfinite(Q)):
        raise ValueError("ambiguities: float values or covariance not finite")
    Q = 0.5 * (Q + Q.T)
    L, d = ldl(Q)
    Z = reduction(L, d)
    shift = np.round(a)  # search around zero for accuracy with large ambiguities
    zs = Z.T @ (a - shift)
    cands, dist = search(L, d, zs, m)
    back = np.linalg.solve(Z.T, cands)
    return np.round(back) + shift[:, None], dist, Z, d


def _accept(dist, d, ratio_threshold, min_success_rate):
    ratio = float(dist[1] / max(dist[0], 1e-12))
    p = success_rate(d)
    return ratio >= ratio_threshold and p >= min_success_rate, ratio, p


def resolve(a_float, Q, ratio_threshold=RATIO_THRESHOLD, min_success_rate=MIN_SUCCESS_RATE, partial=True) -> Fix:
    """Resolve float ambiguities ``a_float`` (cycles) with covariance ``Q`` (cycles^2).

    The full set first; when it fails the ratio test or the success rate and
    ``partial`` is set, the decorrelated combination with the largest conditional
    variance is dropped and the rest tried again, down to one (partial ambiguity
    resolution, Teunissen et al. 1999).
    """
    a = np.asarray(a_float, dtype=float)
    Q = np.asarray(Q, dtype=float)
    n = a.size
    T = np.eye(n)
    ratio = p = 0.0
    while T.shape[0] >= 1:
        cands, dist, Z, d = lambda_search(T @ a, T @ Q @ T.T, 2)
        ok, ratio, p = _accept(dist, d, ratio_threshold, min_success_rate)
        if ok:
            return Fix(np.round(T).astype(np.int64), cands[:, 0].astype(np.int64), ratio, p)
        if not partial:
            break
        T = np.round(Z.T @ T)[1:]  # rows: decorrelated combinations; row 0 has the largest variance
    return Fix(np.zeros((0, n), dtype=np.int64), np.zeros(0, dtype=np.int64), ratio, p)
