import numpy as np

from fgsar.models import earth, processes
from fgsar.models.measurements import (
    double_difference_matrix,
    pseudorange,
    sar_range,
    sar_range_rate,
)
from fgsar.models.noise import code_sigma_m, white_equivalent_sigma

JACOBIAN_TOL = 1e-6  # relative to the Jacobian's scale; central differences, step below
STEP_M = 1e-3


def _num_jac(f, x, step):
    x = np.asarray(x, float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = step
        cols.append((f(x + d) - f(x - d)) / (2 * step))
    return np.array(cols)


def test_pseudorange_jacobian():
    r = earth.geodetic_to_ecef([0.6, -2.0, 2e4])
    sv = r + np.array([1.2e7, -8e6, 1.5e7])
    h, d = pseudorange(r, sv, 12.5)
    assert h == np.linalg.norm(sv - r) + 12.5
    np.testing.assert_allclose(d, _num_jac(lambda x: pseudorange(x, sv, 12.5)[0], r, STEP_M), atol=JACOBIAN_TOL)


def test_sar_jacobians():
    ra = earth.geodetic_to_ecef([0.61, -2.05, 2e4])
    rt = earth.geodetic_to_ecef([0.615, -2.06, 800.0])
    va = np.array([120.0, -80.0, 95.0])
    h, dra, drt = sar_range(ra, rt, 0.3)
    np.testing.assert_allclose(dra, _num_jac(lambda x: sar_range(x, rt, 0.3)[0], ra, STEP_M), atol=JACOBIAN_TOL)
    np.testing.assert_allclose(drt, _num_jac(lambda x: sar_range(ra, x, 0.3)[0], rt, STEP_M), atol=JACOBIAN_TOL)
    h, d_ra, d_va, d_rt = sar_range_rate(ra, va, rt, 0.01)
    f = lambda x: sar_range_rate(x, va, rt, 0.01)[0]  # noqa: E731
    np.testing.assert_allclose(d_ra, _num_jac(f, ra, 1.0), atol=1e-9)
    np.testing.assert_allclose(d_va, _num_jac(lambda x: sar_range_rate(ra, x, rt, 0.01)[0], va, 1e-3), atol=1e-9)
    np.testing.assert_allclose(d_rt, _num_jac(lambda x: sar_range_rate(ra, va, x, 0.01)[0], rt, 1.0), atol=1e-9)
    # Range rate of a receding target is positive.
    assert sar_range_rate(ra, (ra - rt) / np.linalg.norm(ra - rt), rt, 0.0)[0] > 0.99


def test_double_difference_matrix():
    sd = np.array([3.0, 5.0, 11.0, 7.0])
    np.testing.assert_allclose(double_difference_matrix(4, 2) @ sd, [-8.0, -6.0, -4.0])


def test_white_equivalent_sigma_matches_the_variance_of_averages():
    """The white-equivalent sigma of the code loop's Gauss-Markov noise (1 m, 0.5 s, 1 Hz) predicts
    the variance of averages of its samples. Seed 7; 24 channels x 20,000 epochs, means over 50
    epochs (9,600 means, about 1.4 % standard error of their variance); tolerance 6 %. Taking the
    noise as white would be 31 % off."""
    t = np.arange(20000.0)
    x = processes.gauss_markov(np.random.default_rng(7), t, np.full(24, 1.0), 0.5, 1)[0]
    means = x.reshape(400, 50, 24).mean(axis=1)
    measured = np.sqrt(means.var() * 50)
    predicted = white_equivalent_sigma(1.0, 0.5, 1.0)
    assert abs(predicted - np.sqrt((1 + np.exp(-2.0)) / (1 - np.exp(-2.0)))) < 1e-12
    assert abs(measured / predicted - 1.0) < 0.06, (measured, predicted)
    assert white_equivalent_sigma(1.0, 0.0, 1.0) == 1.0  # white stays white


def test_code_sigma_combines_rover_and_station():
    class Spec:
        pseudorange_sigma_m, pseudorange_noise_correlation_s, gps_rate_hz, base_pseudorange_sigma_m = 1.0, 0.0, 1.0, 0.3
    assert code_sigma_m(Spec, False) == 1.0
    assert abs(code_sigma_m(Spec, True) - np.hypot(1.0, 0.3)) < 1e-12
