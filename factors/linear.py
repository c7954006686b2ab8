"""Exact linear factors for the process models, evaluated in C++.

A linear Gaussian model ``A x - b ~ N(0, Sigma)`` on vector-space variables is
a ``JacobianFactor`` wrapped in a ``LinearContainerFactor`` linearized at zero:
its error at any values is exactly the linear model's (no relinearization
error), and GTSAM evaluates it in C++.
"""

from __future__ import annotations

import gtsam
import numpy as np


def _zero_values(keys_dims):
    vals = gtsam.Values()
    for key, dim in keys_dims:
        if dim == 1:
            vals.insert(key, 0.0)
        elif dim == 3:
            vals.insert(key, np.zeros(3))
        else:
            vals.insert(key, np.zeros(dim))
    return vals


def insert_double(values, key, x):
    """Insert a scalar variable (the keyword form is 2.6x faster than the positional one,
    measured: pybind11 tries 45 other overloads of ``Values.insert`` first)."""
    values.insert(j=key, c=float(x))


def linear_factor(terms, b, sigmas, at=None):
    """``sum_i A_i x_i - b ~ N(0, diag(sigmas^2))`` as a nonlinear-graph factor.

    Parameters
    ----------
    terms : list of (key, A_i, dim_i)  with A_i of shape (m, dim_i)
    b : (m,)
    sigmas : (m,)
    at : gtsam.Values holding every key of ``terms`` (a scalar or vector
        variable), used as the container's linearization point (the model is
        linear, so any point gives the same factor; sharing the graph's initial
        values avoids building a Values per factor, which costs more than the
        factor). None: a point at zero made here.
    """
    # Whitened here, with a unit noise model: GTSAM's ``Diagonal.Sigmas`` turns any
    # sigma at or below about 1e-8 into a hard constraint (measured), and the clock
    # and baro variables in seconds have per-step sigmas of 1e-10 s; a constrained
    # model makes Cholesky elimination (and so ``Marginals``) fail.
    w = 1.0 / np.atleast_1d(np.asarray(sigmas, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    mats = [np.asarray(a, dtype=float).reshape(b.size, dim) for _, a, dim in terms]
    keys = [k for k, _, _ in terms]
    if at is None:
        at = _zero_values([(k, d) for k, _, d in terms])
    else:
        for key, a, (_, _, dim) in zip(keys, mats, terms):
            x0 = at.atDouble(key) if dim == 1 else at.atVector(key)
            b = b - a @ np.atleast_1d(x0)
    b = b * w
    mats = [a * w[:, None] for a in mats]
    if len(terms) > 3:
        raise ValueError("at most three variables per linear factor from Python")
    return gtsam.LinearContainerFactor(_jacobian(keys, mats, b), at)


def _jacobian(keys, mats, b):
    """A unit-noise ``JacobianFactor`` on one to three variables (Python's constructors)."""
    model = gtsam.noiseModel.Unit.Create(b.size)
    args = [x for pair in zip(keys, mats) for x in pair]
    return gtsam.JacobianFactor(*args, b, model)


_UNIT1 = gtsam.noiseModel.Unit.Create(1)


def isotropic(sigma, huber_k=None):
    """Isotropic 1-D noise of ``sigma``, made robust (Huber, threshold ``huber_k`` sigmas)
    when ``huber_k`` is given: quadratic inside ``k`` sigmas, linear beyond, so an outlier
    pulls with a bounded force instead of its full square."""
    base = gtsam.noiseModel.Isotropic.Sigma(1, sigma)
    if huber_k is None:
        return base
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(float(huber_k)), base)


def scalar_factor(terms, b, sigma, at):
    """``sum_i a_i x_i - b ~ N(0, sigma^2)`` on scalar variables, linearized at ``at``
    (the fast path of :func:`linear_factor` for the per-epoch chains: 4x fewer
    microseconds than the general one, measured)."""
    w = 1.0 / sigma
    r = b
    for key, a in terms:
        r -= a * at.atDouble(key)
    rhs = np.array([r * w])
    if len(terms) == 1:
        jf = gtsam.JacobianFactor(terms[0][0], np.array([[terms[0][1] * w]]), rhs, _UNIT1)
    elif len(terms) == 2:
        jf = gtsam.JacobianFactor(terms[0][0], np.array([[terms[0][1] * w]]), terms[1][0],
                                  np.array([[terms[1][1] * w]]), rhs, _UNIT1)
    else:
        return linear_factor([(k, [[a]], 1) for k, a in terms], [b], [sigma], at)
    return gtsam.LinearContainerFactor(jf, at)


def prior(key, mean, sigmas, at=None):
    """A Gaussian prior on a scalar or vector variable."""
    mean = np.atleast_1d(np.asarray(mean, dtype=float))
    if mean.size == 1 and at is not None:
        return scalar_factor([(key, 1.0)], float(mean[0]), float(np.atleast_1d(sigmas)[0]), at)
    return linear_factor([(key, np.eye(mean.size), mean.size)], mean, sigmas, at)


def gauss_markov(key_i, key_j, dt_s, tau_s, sigma, dim=1, at=None, scale=1.0, step_var=0.0):
    """First-order Gauss-Markov step ``x_j - scale phi x_i ~ N(0, sigma^2 (1 - phi^2))``, ``phi = exp(-dt/tau)``.

    ``scale`` (default 1) is the ratio ``sigma_j / sigma_i`` of a modulated process ``x = s(t) u``
    (``u`` a unit Gauss-Markov process, ``s`` a known, slowly changing sigma such as an
    atmospheric residual that grows with the baseline); ``sigma`` is then ``sigma_j``.
    ``step_var``: a variance added to the step (a jump of the process over the interval).
    """
    phi = np.exp(-dt_s / tau_s) * scale
    q = sigma * np.sqrt(1.0 - np.exp(-2.0 * dt_s / tau_s))
    if step_var:
        q = np.sqrt(q**2 + step_var)
    if dim == 1 and at is not None:
        return scalar_factor([(key_j, 1.0), (key_i, -float(phi))], 0.0, float(q), at)
    eye = np.eye(dim)
    return linear_factor([(key_j, eye, dim), (key_i, -phi * eye, dim)], np.zeros(dim), np.full(dim, q), at)


_AUX = gtsam.symbol("@", 0)  # eliminated inside :func:`four_key_factor`, never in a mission graph


def four_key_factor(terms, b, sigma, at):
    """``sum_i a_i x_i - b ~ N(0, sigma^2)`` on four scalar variables, linearized at ``at``.

    GTSAM's Python ``JacobianFactor`` takes at most three variables, so the row
    is made by eliminating an auxiliary variable ``u`` from ``u - a_3 x_3 - a_4
    x_4 ~ N(0, sigma^2 / 2)`` and ``a_1 x_1 + a_2 x_2 + u - b ~ N(0, sigma^2 /
    2)``: the marginal on the four variables is exactly the row (tested).
    """
    (k1, a1), (k2, a2), (k3, a3), (k4, a4) = terms
    x = [at.atDouble(k) for k in (k1, k2, k3, k4)]
    u0 = a3 * x[2] + a4 * x[3]  # the auxiliary's point: its own row has no offset
    r = b - (a1 * x[0] + a2 * x[1] + u0)
    s = sigma / np.sqrt(2.0)
    unit = gtsam.noiseModel.Unit.Create(1)
    gfg = gtsam.GaussianFactorGraph()
    gfg.add(gtsam.JacobianFactor(_AUX, np.array([[1.0 / s]]), k3, np.array([[-a3 / s]]), k4, np.array([[-a4 / s]]),
                                 np.zeros(1), unit))
    gfg.add(gtsam.JacobianFactor(k1, np.array([[a1 / s]]), k2, np.array([[a2 / s]]), _AUX, np.array([[1.0 / s]]),
                                 np.array([r / s]), unit))
    order = gtsam.Ordering()
    order.push_back(_AUX)
    _, rest = gfg.eliminatePartialSequential(order)
    return gtsam.LinearContainerFactor(rest.at(0), at)


def row_factor(terms, b, sigma, at):
    """``sum_i a_i x_i - b ~ N(0, sigma^2)`` on any number of scalar variables.

    Three or fewer: one ``JacobianFactor``. More: a chain of auxiliary variables
    ``u_1 = a_1 x_1 + a_2 x_2``, ``u_i = u_(i-1) + a_(i+1) x_(i+1)``, closed by
    ``u_last + ... - b``, each row with variance ``sigma^2 / rows``, and the auxiliaries
    eliminated: the marginal on the variables is exactly the row (tested), as in
    :func:`four_key_factor`. Used for fixed integer combinations of ambiguities.
    """
    terms = [(k, float(a)) for k, a in terms]
    if len(terms) <= 3:
        return linear_factor([(k, [[a]], 1) for k, a in terms], [b], [sigma], at)
    r = float(b) - sum(a * at.atDouble(k) for k, a in terms)
    first, middle, last = terms[:2], terms[2:-2], terms[-2:]
    rows = 2 + len(middle)
    w = np.sqrt(rows) / sigma
    unit = gtsam.noiseModel.Unit.Create(1)
    aux = [gtsam.symbol("@", i + 1) for i in range(1 + len(middle))]
    gfg = gtsam.GaussianFactorGraph()
    one = np.array([[w]])
    gfg.add(gtsam.JacobianFactor(aux[0], one, first[0][0], np.array([[-first[0][1] * w]]), first[1][0],
                                 np.array([[-first[1][1] * w]]), np.zeros(1), unit))
    for i, (k, a) in enumerate(middle):
        gfg.add(gtsam.JacobianFactor(aux[i + 1], one, aux[i], -one, k, np.array([[-a * w]]), np.zeros(1), unit))
    gfg.add(gtsam.JacobianFactor(aux[-1], one, last[0][0], np.array([[last[0][1] * w]]), last[1][0],
                                 np.array([[last[1][1] * w]]), np.array([r * w]), unit))
    order = gtsam.Ordering()
    for u in aux:
        order.push_back(u)
    _, rest = gfg.eliminatePartialSequential(order)
    if rest.size() != 1:  # pragma: no cover - one row of the original variables remains by construction
        raise RuntimeError("row_factor: elimination left more than one factor")
    return gtsam.LinearContainerFactor(rest.at(0), at)


def block_factor(terms, b, at):
    """``sum_i A_i dx_i - b ~ N(0, I)`` (whitened) on any number of variables of any kind,
    linearized at ``at`` (``dx_i`` the tangent-space delta of variable i at its value in ``at``).

    Three or fewer variables: one ``JacobianFactor``. More: as :func:`row_factor`, a chain of
    auxiliary vectors (one per row block) eliminated at once, so that the marginal on the
    variables is exactly the given rows (tested).
    """
    mats = [np.atleast_2d(np.asarray(a, dtype=float)) for _, a in terms]
    keys = [k for k, _ in terms]
    b = np.atleast_1d(np.asarray(b, dtype=float))
    m = b.size
    unit = gtsam.noiseModel.Unit.Create(m)
    if len(terms) <= 3:
        jf = _jacobian(keys, mats, b)
    else:
        n_mid = len(terms) - 4
        rows = 2 + n_mid
        w = np.sqrt(rows)
        eye = np.eye(m) * w
        aux = [gtsam.symbol("@", 1000 + i) for i in range(1 + n_mid)]
        gfg = gtsam.GaussianFactorGraph()
        gfg.add(gtsam.JacobianFactor(aux[0], eye, keys[0], -mats[0] * w, keys[1], -mats[1] * w, np.zeros(m), unit))
        for i in range(n_mid):
            gfg.add(gtsam.JacobianFactor(aux[i + 1], eye, aux[i], -eye, keys[2 + i], -mats[2 + i] * w, np.zeros(m), unit))
        gfg.add(gtsam.JacobianFactor(aux[-1], eye, keys[-2], mats[-2] * w, keys[-1], mats[-1] * w, b * w, unit))
        order = gtsam.Ordering()
        for u in aux:
            order.push_back(u)
        # QR keeps the rows a JacobianFactor (the default, Cholesky, makes a Hessian, which a
        # rank-deficient block - few samples, near-collinear bias columns - cannot turn back).
        _, rest = gfg.eliminatePartialSequential(order, gtsam.EliminateQR)
        if rest.size() != 1:  # pragma: no cover - one factor on the original variables remains by construction
            raise RuntimeError("block_factor: elimination left more than one factor")
        jf = rest.at(0)
    return gtsam.LinearContainerFactor(jf, at)


def clock(bias_i, drift_i, bias_j, drift_j, dt_s, bias_psd, drift_psd, at=None, bias_step_var=0.0):
    """Exact two-state clock step ``[b, d]_j = F [b, d]_i + w``, ``w ~ N(0, Q)``.

    ``Q = [[S_b dt + S_d dt^3/3, S_d dt^2/2], [S_d dt^2/2, S_d dt]]`` (bias and
    drift in consistent units). Factored as ``p(d_j | d_i) p(b_j | b_i, d_i, d_j)``:
    ``d_j - d_i ~ N(0, S_d dt)`` and ``b_j - b_i - dt (d_i + d_j) / 2 ~ N(0, S_b dt
    + S_d dt^3 / 12)`` (the conditional mean uses ``Q12 / Q22 = dt / 2``). The
    second row has four variables (:func:`four_key_factor`). Returns the two
    factors; together they are the exact Gaussian transition (tested against ``Q``).
    ``bias_step_var``: a variance added to the bias row (a step of the bias over the interval,
    such as a receiver's clock jump).
    """
    var_b = bias_psd * dt_s + drift_psd * dt_s**3 / 12.0 + bias_step_var
    if at is None:
        at = _zero_values([(k, 1) for k in (bias_i, drift_i, bias_j, drift_j)])
    f_bias = four_key_factor([(bias_j, 1.0), (bias_i, -1.0), (drift_i, -0.5 * dt_s), (drift_j, -0.5 * dt_s)], 0.0,
                             float(np.sqrt(var_b)), at)
    one = np.ones((1, 1))
    f_drift = linear_factor([(drift_j, one, 1), (drift_i, -one, 1)], [0.0], [np.sqrt(drift_psd * dt_s)], at)
    return f_bias, f_drift


def diagonal(sigmas):
    """A diagonal noise model that stays a soft model at any sigma.

    ``gtsam.noiseModel.Diagonal.Sigmas`` (smart, the default) turns a sigma at or
    below about 1e-8 into a hard constraint; IMU gyro-bias steps (5e-9 rad/s) are
    that small, and a constrained model is what made Cholesky fail.
    """
    return gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float), False)
