"""The classic baseline: the error-state EKF, full order by default, and the reference study's
reduced-order filter (``paper_options``).

Closed-loop (feedback) error-state extended Kalman filter driven by the
Mission's IMU increments through :mod:`fgsar.models.strapdown`. Navigation error
states are kept in the local-level NED frame, as the paper does (psi-angle
attitude error, ``C_nb_ins = (I - [psi x]) C_nb``, position error ``r_ins -
r_true = C_en dp_n``); after every update they are fed back into the
strapdown solution and reset to zero. The other states are total states.

State vector (the paper's 18 / 18 / 20 states plus the options below):

==========  ====================================================================
INS (11)    dp_n (3), dv_n (3), psi_n (3); baro correlated error (Gauss-Markov);
            vertical-channel aiding state: the down specific-force error
            (Gauss-Markov with the accelerometer-bias sigma and tau; our
            reading of the paper's second barometric state, a CHOICE)
IMU bias    ``imu_bias_states``, on by default (off in ``white_bias_options`` and
            the paper's filter): gyro bias (3) and accel bias (3), Gauss-Markov with
            the spec's sigma and tau
GPS         sgps / dgps: clock bias and drift (2; for dgps the rover-minus-station
            clock); cpgps: one single-difference float ambiguity per channel (m),
            observed only through double differences against the
            highest satellite, so the receiver clocks drop out
range bias  optional (``range_bias_states``, on by default): one Gauss-Markov
            correlated error per channel, its sigma from the spec's error
            budget at the channel's elevation: the satellite clock, orbit and
            atmosphere for sgps; the rover-minus-station ionosphere for dgps
            and cpgps (delaying the code, advancing the carrier)
station     dgps, cpgps: the reference station's troposphere zenith residual
tropo       (Gauss-Markov), mapped to every channel
SAR         range bias, range-rate bias (2) and the position of each target (3 T),
            ECEF
==========  ====================================================================

Measurements, by the paper's difference technique, through
:mod:`fgsar.models.measurements`: baro (INS height minus baro altitude), GPS (INS range
plus clock minus pseudorange; for dgps the station-corrected pseudorange; for
cpgps double-difference carrier phase and, beyond the paper's carrier-only
filter (option ``dd_code``, on by default), double-difference pseudorange; the
float ambiguities start from code minus carrier), SAR
range and range rate. Updates use the Joseph form with a Cholesky-factored
innovation covariance; standardized (whitened) innovations are kept.
Innovation gating is available (off by default). The transition matrix and
process noise are discretised over each propagation interval: van Loan's method on
the coupled navigation block, closed form for the decoupled Gauss-Markov and constant states.

Filter tuning (process noise standing in for the truth states the filter
omits) is in :class:`EkfOptions`, each default with how it was chosen.

The filter runs a batch of Monte Carlo runs of one scenario and receiver at
once (same epochs and channels, different data): every matrix carries a
leading runs axis.

The package, by job: :mod:`.options` (tuning, the paper's reduced-order options), :mod:`.layout`
(the state vector), :mod:`.dynamics` (F, Q, van Loan), :mod:`.updates` (the Joseph update,
feedback, the terrain-height pseudo-measurement and SAR), :mod:`.gnss` (the GNSS rows), :mod:`.filter` (the loop and
:func:`run`). The noise it assumes is :mod:`fgsar.models.noise`'s, shared with the graph.
"""

from fgsar.estimators.ekf.filter import run
from fgsar.estimators.ekf.options import (
    PAPER_WHITE_RANGE_ERROR_SCALE,
    EkfOptions,
    paper_options,
    white_bias_options,
)

__all__ = ["PAPER_WHITE_RANGE_ERROR_SCALE", "EkfOptions", "paper_options", "run", "white_bias_options"]
