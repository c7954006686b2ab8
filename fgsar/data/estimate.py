"""Estimate: the one result type of every estimator, and its HDF5 file.

Aircraft states are given at the GNSS epochs (the estimator's output times).
Covariances of the aircraft states are resolved in the local NED frame of the
estimated position (position m^2, velocity m^2/s^2, attitude rad^2); target
estimates and covariances are in ECEF. For the online estimators the value at
an epoch is what was available at that moment; ``smoothed`` marks a
whole-mission (smoothed) solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgsar.data.mission import _load, _save

# Why a chi2/dof below its band on clean data, by estimator (``benchmarks/dev_chi2_by_kind.py``,
# tuning seeds 1000-1002, 1,200 s): GNSS rows 0.77-0.87 for ekf and ekf-white-bias (the graph's
# figure agrees with the EKF's on the same data); 0.012 / 0.31 / 0.014 (sgps / dgps / cpgps) for
# ekf-paper, whose correlated range errors have no states and enter each row as white noise of
# their whole variance times PAPER_WHITE_RANGE_ERROR_SCALE (200 / 20 / 1, tuned so that its NEES
# is in band), while an innovation holds only what the filter has not yet absorbed of them.
_BELOW_BAND_CAUSE = {
    "": "on clean data the white-equivalent GNSS code sigma does this by design",
    "ekf-paper": ("on clean data its white stand-in for the range errors it has no states for (their whole variance "
                  "or more in every row) does this by design"),
}


@dataclass
class Estimate:
    """Estimator output.

    Attributes
    ----------
    estimator : str  e.g. "ekf", "batch", "isam2"
    receiver : str
    smoothed : int  1 for a smoothed (whole-mission) solution, 0 for filtered/online
    time_s : (n,)
    position_e_m, velocity_e_mps : (n, 3)  IMU position and velocity (ECEF)
    C_eb : (n, 3, 3)  attitude
    position_cov_n_m2, velocity_cov_n_m2ps2, attitude_cov_n_rad2 : (n, 3, 3)
    target_id : (T,)
    target_position_e_m : (n, T, 3)
    target_cov_e_m2 : (n, T, 3, 3)
    innovations_standardized : (k,)  standardized innovations of all updates (EKF), else empty
    compute_time_s : float  total wall time
    epoch_compute_time_s : (n,)  wall time of each epoch's update
    state_count : int  number of estimated states (or variables' dimension for graphs)
    ambiguity_fixed : (n,) bool or None  cpgps with ambiguity resolution: whether every
        double-difference ambiguity of the epoch is held at a fixed integer; None when
        no resolution was asked (the float solution)
    ambiguity_dd_cycles : (n, channels) or None  at fixed epochs, the estimated double-difference
        ambiguity of each channel against the epoch's first tracked channel (cycles; an integer
        to the fixing factors' 1e-3 cycles); NaN for that channel, untracked ones and float epochs
    solver_iterations : int  linearizations of the whole graph (Gauss-Newton and Levenberg-Marquardt
        iterations, all relinearization rounds) that made a smoothed graph solution; 0 for the EKF
        and the online answers
    rejected_measurements : int  measurements the robust screening left out (the EKF's innovation
        gate: rows; the graph's gross-error screen: pseudoranges or code channels, baro and SAR
        samples, and the batch's IMU intervals)
    rejected_by_kind : str  the same by kind, for users: ``"gnss 3, sar 10, imu 1"`` ("" for none,
        and in files written before it), and the repairs that reject nothing: "clock jumps
        repaired N", "range-error jumps N" (a satellite's step let into its range error; its
        first epoch is held out, counted under gnss), "baro jumps N" (likewise the baro's, its
        first sample counted under baro), "imu samples repaired N" (spikes)
    chi2_per_dof, chi2_dof : float, int  the consistency figure that needs no truth: the EKF's
        mean squared standardized innovation over its ``chi2_dof`` accepted innovations; a graph
        solution's reduced chi-square, twice the graph error at the solution over its degrees of
        freedom (factor rows less variables); near 1 for a consistent model (its chi-square band:
        ``fgsar.data.estimate.chi2_band``); iSAM2's online answer carries its final graph's figure;
        NaN and 0 where none was computed (fixed-lag)
    """

    estimator: str
    receiver: str
    smoothed: int
    time_s: np.ndarray
    position_e_m: np.ndarray
    velocity_e_mps: np.ndarray
    C_eb: np.ndarray
    position_cov_n_m2: np.ndarray
    velocity_cov_n_m2ps2: np.ndarray
    attitude_cov_n_rad2: np.ndarray
    target_id: np.ndarray
    target_position_e_m: np.ndarray
    target_cov_e_m2: np.ndarray
    innovations_standardized: np.ndarray
    compute_time_s: float
    epoch_compute_time_s: np.ndarray
    state_count: int
    ambiguity_fixed: np.ndarray | None = None
    ambiguity_dd_cycles: np.ndarray | None = None
    solver_iterations: int = 0
    rejected_measurements: int = 0
    rejected_by_kind: str = ""
    chi2_per_dof: float = float("nan")
    chi2_dof: int = 0

    def consistency_line(self) -> str:
        """One line for users: the truth-free consistency figure, its band and the rejections."""
        if self.chi2_dof <= 0 or not np.isfinite(self.chi2_per_dof):
            fig = "no consistency figure"
        else:
            lo, hi = chi2_band(self.chi2_dof)
            if self.chi2_per_dof > hi:
                verdict = "ABOVE its band: the data disagree with the noise models; do not trust the sigmas"
            elif self.chi2_per_dof < lo:
                # On clean data the GNSS rows sit at 0.77-0.87 (1 Hz) by design: the code-loop
                # error's white-equivalent sigma (benchmarks/dev_chi2_by_kind.py); the NEES shows
                # whether the sigmas themselves are pessimistic, this figure cannot. The paper's
                # filter's GNSS rows sit at 0.01-0.3: its white stand-in for the range errors.
                cause = _BELOW_BAND_CAUSE.get(self.estimator, _BELOW_BAND_CAUSE[""])
                verdict = f"below its band: the innovations are smaller than the noise models say ({cause}; docs/design-notes.md)"
            else:
                verdict = "inside its band: data and noise models agree"
            fig = (f"chi2/dof {self.chi2_per_dof:.3f} over {self.chi2_dof} dof (95 % band {lo:.3f}-{hi:.3f}; "
                   f"{verdict})")
        kinds = f" ({self.rejected_by_kind})" if self.rejected_by_kind else ""
        return f"{fig}; {self.rejected_measurements} measurements rejected as gross errors{kinds}"


def kinds_line(counts) -> str:
    """``{kind: count}`` as ``"gnss 3, sar 10"`` (the kinds with a count, in their first order)."""
    return ", ".join(f"{k} {int(n)}" for k, n in counts.items() if n)


def chi2_band(dof, p=0.95):
    """Central ``p`` interval of a chi-square variable over its degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(0.5 * (1 - p), dof) / dof), float(chi2.ppf(0.5 * (1 + p), dof) / dof)


def write_estimate(path, est: Estimate):
    """Write an Estimate file (atomically)."""
    _save(path, "estimate", est)


def read_estimate(path) -> Estimate:
    """Read an Estimate file."""
    return _load(path, "estimate", Estimate)

