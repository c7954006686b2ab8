"""Statistical checks of the error processes.

Each test states its seed, its sample size and its tolerance; tolerances are
about four standard errors of the estimated statistic, so a correct
generator fails about once in 10^4 runs and a wrong variance or correlation
time (by 10 % or more) fails essentially always.
"""

import numpy as np
import pytest

from fgsar.models import processes

SEED = 20261213


def test_gauss_markov_variance_and_autocorrelation_uniform_steps():
    rng = np.random.default_rng(SEED)
    sigma, tau, dt, runs = 2.0, 30.0, 1.0, 4000
    t = np.arange(0.0, 91.0, dt)
    x = processes.gauss_markov(rng, t, [sigma], tau, runs)[:, :, 0]
    assert x.shape == (runs, t.size)
    # Stationary variance at every time (start included): relative standard
    # error of a variance from 4000 samples is sqrt(2/4000) = 2.2 %.
    var = x.var(axis=0)
    assert np.all(np.abs(var[[0, 30, 90]] / sigma**2 - 1.0) < 0.09)
    # Autocorrelation at lag tau: exp(-1) = 0.368; standard error ~ (1-rho^2)/sqrt(N) = 0.014.
    rho = np.mean(x[:, 30] * x[:, 60]) / sigma**2
    assert abs(rho - np.exp(-1.0)) < 0.06
    rho2 = np.mean(x[:, 0] * x[:, 60]) / sigma**2
    assert abs(rho2 - np.exp(-2.0)) < 0.06


def test_gauss_markov_exact_for_uneven_steps():
    rng = np.random.default_rng(SEED + 1)
    sigma, tau, runs = 0.5, 10.0, 4000
    t = np.array([0.0, 0.3, 5.0, 10.0, 10.1, 40.0])
    x = processes.gauss_markov(rng, t, [sigma], tau, runs)[:, :, 0]
    assert np.all(np.abs(x.var(axis=0) / sigma**2 - 1.0) < 0.09)
    rho = np.mean(x[:, 0] * x[:, 3]) / sigma**2
    assert abs(rho - np.exp(-1.0)) < 0.06


def test_random_walk_variance_grows_linearly():
    rng = np.random.default_rng(SEED + 2)
    q, runs = 0.25, 4000
    t = np.linspace(0.0, 100.0, 11)
    x = processes.random_walk(rng, t, [q], runs)[:, :, 0]
    var = x.var(axis=0)
    assert var[0] == 0.0
    np.testing.assert_allclose(var[1:] / (q * t[1:]), 1.0, atol=0.09)


def test_two_state_clock_covariance():
    rng = np.random.default_rng(SEED + 3)
    sb, sd, runs, dt = 0.009, 0.0355, 8000, 1.0
    t = np.arange(0.0, 101.0, dt)
    x = processes.clock_two_state(rng, t, sb, sd, runs, 0.0, 0.0)
    T = t[-1]
    b, d = x[:, -1, 0], x[:, -1, 1]
    # Theory for zero initial state: var(b) = Sb T + Sd T^3/3, var(d) = Sd T, cov = Sd T^2/2.
    assert abs(b.var() / (sb * T + sd * T**3 / 3) - 1.0) < 0.07
    assert abs(d.var() / (sd * T) - 1.0) < 0.07
    corr = np.mean(b * d) / np.sqrt(b.var() * d.var())
    expected = (sd * T**2 / 2) / np.sqrt((sb * T + sd * T**3 / 3) * sd * T)
    assert abs(corr - expected) < 0.03


def test_random_constant_and_bad_input():
    rng = np.random.default_rng(SEED + 4)
    x = processes.random_constant(rng, [1.0, 3.0], 5000, 4)
    assert np.all(x[:, 0] == x[:, 3])
    np.testing.assert_allclose(x[:, 0].std(axis=0), [1.0, 3.0], rtol=0.06)
    with pytest.raises(ValueError):
        processes.gauss_markov(rng, [0.0, 0.0, 1.0], [1.0], 1.0, 2)
    with pytest.raises(ValueError):
        processes.gauss_markov(rng, [0.0, 1.0], [1.0], 0.0, 2)


def test_generators_are_reproducible():
    a = processes.gauss_markov(np.random.default_rng(7), np.arange(10.0), [1.0, 2.0], 5.0, 3)
    b = processes.gauss_markov(np.random.default_rng(7), np.arange(10.0), [1.0, 2.0], 5.0, 3)
    np.testing.assert_array_equal(a, b)
