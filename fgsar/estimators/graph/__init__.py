"""Factor-graph estimators: whole-mission batch smoothing, iSAM2 and fixed-lag.

One graph model for all three (see :mod:`factors` for the variables and how
each factor is evaluated), built epoch by epoch by :class:`GraphBuilder`, so
the batch smoother and the online estimators hold the same factors:

- keyframes at the GNSS epochs, joined by ``ImuFactor``s preintegrated from
  the Mission's IMU increments, with the IMU bias constant over segments
  (60 s by default) linked by random-walk factors;
- baro factors and the baro error's Gauss-Markov chain;
- pseudoranges (sgps: raw; dgps: station-corrected) with the receiver clock
  (exact bias-drift transition) and one correlated range error per channel (a
  unit Gauss-Markov process scaled by the channel's error budget, which changes
  with elevation and baseline; restarted when the channel's satellite
  changes), and for dgps
  the station troposphere; cpgps: double-difference carrier phase with one
  float ambiguity per tracking arc (cycles; one variable per 60 s span of
  the arc, each equated with the next) and double-difference pseudorange;
- SAR collections: the samples between two keyframes as one pre-linearized linear factor
  (``factors/sar.py``) on the keyframe before them, the target and the collection's bias vector
  (one per collection); optionally the terrain height at each target;
- priors equal to the EKF's initial covariance (the Mission's alignment and
  sensor spec), so both start from the same information.

Where the estimators differ is only in which guess of the aircraft state the
builder uses to linearize its bookkeeping (Earth-rate and Coriolis
compensation of the IMU increments, gravity, Sagnac terms, elevations):

- ``batch`` takes the EKF solution at the keyframes as initial values (a
  CHOICE: a free-inertial INS drifts by hundreds of metres vertically over
  1,200 s; the EKF is the causal INS with its errors corrected, and the
  smoother's optimum does not depend on where Levenberg-Marquardt starts);
- ``isam2`` and ``fixed_lag`` predict each new keyframe from their own
  estimate of the previous one (nothing from the future, nothing from the
  EKF).

Solutions and covariances come from QR (square-root) eliminations (the batch
smoother's Gauss-Newton, iSAM2 set to QR, the sweep of :func:`marginals`): the
inertial chain is so stiff (relative positions known to 1e-5 m over a second, absolute ones to
metres) that the Cholesky factorization of the information matrix, which
``gtsam.Marginals`` uses, reports an indeterminate system on missions of a few
hundred seconds (measured): GTSAM refuses a frontal block whose equilibrated
condition number is above about 6.7e7, whatever the variables' units, and the
root clique's is 2e11 at 1,200 s (``benchmarks/dev_cholesky.py``).

The models are the EKF's (``fgsar.models.measurements``, tested against the
factors), including its cpgps atmosphere (per-channel single-difference
ionosphere, station troposphere) through tie variables; the one structural
difference is the IMU bias, a random walk held constant over 60 s segments.
:class:`OnlineEstimator` is the same iSAM2 estimator fed live.

The package, by job: :mod:`.options` (the options), :mod:`.builder` (the graph, epoch by epoch,
with :mod:`.imu_rows`, :mod:`.gnss_rows` and :mod:`.sar_rows` for its factors), :mod:`.solve`
(Gauss-Newton / Levenberg-Marquardt, iSAM2 settings), :mod:`.covariance` (the square-root
marginal sweep and the Estimate), :mod:`.fixing` (LAMBDA feedback), :mod:`.batch`,
:mod:`.online` (iSAM2, fixed-lag) and :mod:`.live` (:class:`OnlineEstimator`).
"""

from fgsar.constants import C_MPS
from fgsar.estimators.graph.batch import batch
from fgsar.estimators.graph.builder import GraphBuilder, MissionGraph, build
from fgsar.estimators.graph.covariance import marginals
from fgsar.estimators.graph.fixing import AmbiguityFixer, resolve_ambiguities
from fgsar.estimators.graph.live import OnlineEstimator
from fgsar.estimators.graph.nav import Nav
from fgsar.estimators.graph.online import fixed_lag, isam2, isam2_and_fixed_lag
from fgsar.estimators.graph.options import FIXED_LAG_HOLD_TAUS, ZERO_SIGMA, GraphOptions
from fgsar.estimators.graph.solve import NO_INFORMATION_SIGMA_M, check_determined

__all__ = [
    "AmbiguityFixer", "C_MPS", "FIXED_LAG_HOLD_TAUS", "GraphBuilder", "GraphOptions", "MissionGraph",
    "NO_INFORMATION_SIGMA_M", "Nav", "OnlineEstimator", "ZERO_SIGMA", "batch", "build", "check_determined",
    "fixed_lag", "isam2", "isam2_and_fixed_lag", "marginals", "resolve_ambiguities",
]
