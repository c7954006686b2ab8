"""Errors of an Estimate against Truth, and Monte Carlo consistency statistics.

Errors are resolved in the local NED frame at the true position (the paper's
north / east / down, or latitude / longitude / altitude), target errors in the
NED frame at the true target. Statistics follow the paper (mean error over
runs ``M_e(t)``, ensemble sigma) plus RMS, the ratio of the ensemble RMS error
to the estimator's sigma, and NEES with two-sided chi-square bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import bootstrap, chi2

from fgsar.models import earth


@dataclass
class RunErrors:
    """One run's errors and the estimator's sigmas at the estimate's epochs.

    position_n_m, velocity_n_mps, attitude_n_rad : (n, 3) estimate minus truth, NED
    position_sigma_m, velocity_sigma_mps, attitude_sigma_rad : (n, 3)
    target_n_m : (n, T, 3); target_cov_n_m2 : (n, T, 3, 3)
    position_cov_n_m2 : (n, 3, 3)
    """

    time_s: np.ndarray
    position_n_m: np.ndarray
    velocity_n_mps: np.ndarray
    attitude_n_rad: np.ndarray
    position_sigma_m: np.ndarray
    velocity_sigma_mps: np.ndarray
    attitude_sigma_rad: np.ndarray
    position_cov_n_m2: np.ndarray
    target_n_m: np.ndarray
    target_cov_n_m2: np.ndarray


def _truth_index(truth, times):
    idx = np.searchsorted(truth.nav_time_s, times - 1e-9)
    idx = np.clip(idx, 0, truth.nav_time_s.size - 1)
    if np.any(np.abs(truth.nav_time_s[idx] - times) > 1e-6):
        raise ValueError("estimate epochs are not on the truth time grid")
    return idx


def run_errors(est, truth) -> RunErrors:
    """Errors of ``est`` against ``truth`` at the estimate's epochs."""
    idx = _truth_index(truth, est.time_s)
    r_true = truth.nav_position_e_m[idx]
    lla = earth.ecef_to_geodetic(r_true)
    c_ne = np.swapaxes(earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1]), -1, -2)
    dp = np.einsum("nij,nj->ni", c_ne, est.position_e_m - r_true)
    dv = np.einsum("nij,nj->ni", c_ne, est.velocity_e_mps - truth.nav_velocity_e_mps[idx])
    # Attitude error as the small rotation psi with C_nb_est = (I - [psi x]) C_nb_true.
    c_nb_est = c_ne @ est.C_eb
    c_nb_true = c_ne @ truth.nav_C_eb[idx]
    datt = -Rotation.from_matrix(c_nb_est @ np.swapaxes(c_nb_true, -1, -2)).as_rotvec()
    sig = lambda c: np.sqrt(np.diagonal(c, axis1=-2, axis2=-1))  # noqa: E731
    tgt_err, tgt_cov = [], []
    for j, tid in enumerate(est.target_id):
        k = int(np.flatnonzero(truth.target_id == tid)[0])
        rt = truth.target_position_e_m[k]
        lt = earth.ecef_to_geodetic(rt)
        c = earth.ned_to_ecef_matrix(lt[0], lt[1]).T
        tgt_err.append(np.einsum("ij,nj->ni", c, est.target_position_e_m[:, j] - rt))
        tgt_cov.append(np.einsum("ij,njk,lk->nil", c, est.target_cov_e_m2[:, j], c))
    n = est.time_s.size
    return RunErrors(
        time_s=est.time_s,
        position_n_m=dp,
        velocity_n_mps=dv,
        attitude_n_rad=datt,
        position_sigma_m=sig(est.position_cov_n_m2),
        velocity_sigma_mps=sig(est.velocity_cov_n_m2ps2),
        attitude_sigma_rad=sig(est.attitude_cov_n_rad2),
        position_cov_n_m2=est.position_cov_n_m2,
        target_n_m=np.stack(tgt_err, axis=1) if tgt_err else np.zeros((n, 0, 3)),
        target_cov_n_m2=np.stack(tgt_cov, axis=1) if tgt_cov else np.zeros((n, 0, 3, 3)),
    )


def rms(x, axis):
    return np.sqrt(np.mean(np.square(x), axis=axis))


def consistency_ratio(errors, sigmas):
    """Ensemble RMS error over the RMS estimator sigma, per axis.

    ``errors`` and ``sigmas`` are (runs, n, k); the RMS is over runs and epochs.
    A consistent estimator gives about 1.
    """
    return rms(errors, axis=(0, 1)) / rms(sigmas, axis=(0, 1))


def nees(errors, covs):
    """Normalized estimation error squared, (runs, n), for errors (runs, n, k), covs (runs, n, k, k)."""
    sol = np.linalg.solve(covs, errors[..., None])[..., 0]
    return np.sum(errors * sol, axis=-1)


def nees_band(runs, dim, confidence=0.95):
    """Two-sided bounds on the mean NEES over ``runs`` runs of a ``dim``-dimensional state."""
    a = (1.0 - confidence) / 2.0
    return chi2.ppf(a, runs * dim) / runs, chi2.ppf(1.0 - a, runs * dim) / runs


def mean_error_trace(errors):
    """The paper's ``M_e(t)`` and the ensemble sigma about it: (n, k) each."""
    return errors.mean(axis=0), errors.std(axis=0, ddof=1)


#: Resamples and seed of the paired bootstrap (a CHOICE: 4,000 BCa resamples put the
#: interval ends within about 0.2 % of their value; the fixed seed makes a report reproducible).
PAIRED_BOOTSTRAP_RESAMPLES = 4000
PAIRED_BOOTSTRAP_SEED = 0


def mean_interval(x, confidence=0.95):
    """A bootstrap (BCa) confidence interval of the mean of per-run values ``x`` (1-D), with the
    paired bootstrap's resamples and seed: (mean, low, high); NaNs for fewer than 3 runs.

    Beside :func:`nees_band` for a mean NEES: the band assumes each run's NEES is chi-square
    (variance ``2 dim``), this interval uses the runs' own spread, so where they spread wider
    (an estimator whose errors are not Gaussian with its covariance) it is the wider one.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError("mean_interval: x must be 1-D")
    if x.size < 3:
        return float("nan"), float("nan"), float("nan")
    res = bootstrap((x,), np.mean, vectorized=True, n_resamples=PAIRED_BOOTSTRAP_RESAMPLES,
                    confidence_level=confidence, method="BCa", rng=np.random.default_rng(PAIRED_BOOTSTRAP_SEED))
    return float(np.mean(x)), float(res.confidence_interval.low), float(res.confidence_interval.high)


def paired_rms_ratio(sq_a, sq_b, confidence=0.95):
    """RMS of A over RMS of B from per-run squared errors on the same runs, with a paired
    bootstrap (BCa) confidence interval: (ratio, low, high).

    ``sq_a[i]`` and ``sq_b[i]`` are run i's squared errors (e.g. squared 3-D target error) of the
    two estimators on the same data, so the interval accounts for what the runs share (for the
    target after a SAR look, mostly the SAR noise); a ratio whose interval holds 1 is a tie on
    these runs. Fewer than 3 runs or a zero RMS of B give NaNs.
    """
    a = np.asarray(sq_a, dtype=float)
    b = np.asarray(sq_b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError("paired_rms_ratio: sq_a and sq_b must be 1-D and of one length")
    if a.size < 3 or not np.mean(b) > 0.0:
        return float("nan"), float("nan"), float("nan")

    def stat(x, y, axis=-1):
        return np.sqrt(np.mean(x, axis=axis) / np.mean(y, axis=axis))

    ratio = float(stat(a, b))
    if np.array_equal(a, b):
        return ratio, ratio, ratio  # identical estimators: no spread to resample
    res = bootstrap((a, b), stat, paired=True, vectorized=True, n_resamples=PAIRED_BOOTSTRAP_RESAMPLES,
                    confidence_level=confidence, method="BCa", rng=np.random.default_rng(PAIRED_BOOTSTRAP_SEED))
    return ratio, float(res.confidence_interval.low), float(res.confidence_interval.high)
