"""Options of the graph estimators: the graph's structure and its solvers' settings."""

from __future__ import annotations

from dataclasses import dataclass

from fgsar.errors import FgsarError

ZERO_SIGMA = 1e-6  # prior sigma (m) of the per-epoch variables K.Z(k) that fill unused factor slots
#: Sigma (cycles) of the factor that equates an ambiguity arc's variable of one span with the next
#: span's (``GraphOptions.ambiguity_span_s``; a CHOICE: 1e-4 cycles, 19 um, 150 times below
#: the 3 mm carrier noise; a 6-hour arc's 360 links let its first and last variables differ by
#: 1.9e-3 cycles, 0.36 mm, one sigma). It was 1e-6 (0.2 um) until 2026-12-24, so tight that GTSAM's
#: Cholesky refused the cpgps graph at a link (information 1e12 beside the double differences' 4e3
#: a cycle squared; at 1e-5 it still refused at 3,700 s); the answers moved by less than 5.3e-6 m
#: with it (``benchmarks/probe_batch_cholesky_carrier.py``).
AMBIGUITY_LINK_SIGMA_CYCLES = 1e-4
#: Fixed-lag: how long (in range-error correlation times) a satellite out of view keeps its range
#: error in the window (a CHOICE: after 3 the correlation is e^-3 = 5 %; with the scenario's 1,800 s
#: every return within a 3,700 s mission links back, as in the EKF and the batch smoother).
FIXED_LAG_HOLD_TAUS = 3.0
#: ``GraphOptions.imu_fault_candidates="by-receiver"``: how many candidate intervals the batch's
#: IMU screen tries, per receiver. Five for every receiver, a CHOICE by the pre-registered
#: ``benchmarks/probe_imu_candidates_by_receiver.py`` (2026-12-25, fresh seeds 7661-7666, its rule
#: held for each receiver; pooled over 30 faulty runs, 1 / 5: sgps 12.71 / 12.15 m, NEES 16.7 /
#: 15.3; dgps 2.35 / 1.03 m, NEES 51.2 / 3.79; cpgps 0.684 / 0.604 m, NEES 2.51 / 2.55; the screen
#: fired on none of the targeting study's 300 clean missions, so no stored figure moves).
IMU_FAULT_CANDIDATES_BY_RECEIVER = {"sgps": 5, "dgps": 5, "cpgps": 5}
#: ``GraphOptions.imu_fault_likelihood_ratio="by-receiver"``: the batch's second IMU screen, per
#: receiver. On for every receiver, a CHOICE by the pre-registered
#: ``benchmarks/probe_imu_likelihood_ratio.py`` (2026-12-25, fresh seeds 7667-7676, its rule held
#: for each receiver; pooled over 60 faulty runs, off / on: sgps 11.54 / 5.34 m, target 48.8 /
#: 8.7 m, NEES 13.9 / 3.4; dgps 2.02 / 0.72 m, target 14.7 / 5.7 m, NEES 26.9 / 2.3; cpgps equal,
#: no run changed; on the targeting study's 300 clean missions the largest interval chi-square
#: was 0.36, under the trigger, so no stored figure moves).
IMU_LIKELIHOOD_RATIO_BY_RECEIVER = {"sgps": True, "dgps": True, "cpgps": True}
#: ``GraphOptions.range_level_test="by-receiver"``: the code level test per receiver
#: (``gnss_rows.GnssRows._range_levels``). By the pre-registered ``benchmarks/probe_range_levels.py``
#: (2026-12-25, fresh seeds 7737-7744, a satellite's +2 / +5 / +10 m step) its rule held for dgps
#: (the batch's pooled RMS 3.20 -> 2.44 m, NEES 41.3 -> 22.0; +10 m 4.24 -> 2.94 m, NEES 73 -> 31,
#: found in 4 of 8 runs; iSAM2 and fixed-lag 3.39 -> 2.85 m; no jump on its clean missions, largest
#: statistic 4.27 against 5), but it is **off for dgps too**: the suite's sub-floor pitch burst
#: (``test_the_batch_can_leave_out_the_interval_that_explains_a_smeared_imu_fault``, dgps seed 43,
#: a fault the protocol's records did not hold) made it find a false jump, the batch 0.93 -> 4.24 m
#: (an IMU fault's position error projects on each line of sight differently, and the level test
#: takes that for one satellite's step). Off for sgps (false jumps on clean missions: 3 on
#: ``fighter_targeting``, 2 on 25 of the targeting study's, largest statistic 5.56); cpgps: its
#: double-difference code has no jump test, so none.
RANGE_LEVEL_TEST_BY_RECEIVER = {"sgps": False, "dgps": False, "cpgps": False}
#: ``GraphOptions.code_level_screen="by-receiver"``: the batch's code level screen per receiver
#: (``code_levels``). On for dgps, a CHOICE by the pre-registered ``benchmarks/probe_code_levels.py``
#: (2026-12-25, fresh seeds 7745-7752, its rule held): over 32 stepped runs (+2 / +5 / +10 / -5 m)
#: the batch's pooled RMS 3.03 -> 1.64 m, mean NEES 35.2 -> 10.6; every +5 / -5 m step found; the
#: 22 corrupt records, 24 sub-floor IMU faults, 8 clean missions and 100 targeting missions
#: untouched (equal; largest clean statistic 4.36 against 5). Off for sgps (a development look:
#: a false step on a clean mission, and a found +5 m step made a run worse, 2.88 -> 5.31 m);
#: cpgps on (its double differences have no range-error chain to free: the stepped satellite's
#: code rows are left out from the onset, the carrier kept, on the double-difference rows' path
#: only): ``benchmarks/probe_code_levels_held.py`` (seeds 7753-7760) missed its per-run bound on one
#: seed whose clean answer (1.40 m) the screen had returned the stepped runs to; judged again with
#: the clean answer in that bound, ``benchmarks/probe_code_levels_cpgps.py`` (fresh seeds 7761-7768)
#: held: 40 stepped runs 1.22 -> 0.53 m pooled, NEES 24.6 -> 4.1; no corrupt, IMU-fault, clean or
#: targeting run touched.
CODE_LEVEL_SCREEN_BY_RECEIVER = {"sgps": False, "dgps": True, "cpgps": True}


@dataclass(frozen=True)
class GraphOptions:
    """Structure of the graph and settings of its solvers."""

    range_bias_states: bool = True
    dd_code: bool = True
    #: IMU bias held constant over segments of this length, linked by random-walk
    #: factors (a CHOICE: a bias per keyframe adds 6 variables per epoch for a
    #: quantity that drifts over an hour. Measured, cpgps, 20 runs of 650 s, seeds 1-20:
    #: 300 s segments left the smoother over-confident (the accelerometer bias drifts by
    #: about 10 ug within 300 s, half a metre of position over 100 s), 60 s cut the
    #: position NEES and error by 10-15 %, 20 s changed nothing more.)
    bias_segment_s: float = 60.0
    #: Horizon (s) over which the IMU scale-factor and misalignment errors act as a bias while the
    #: aircraft manoeuvres: white noise of PSD error^2 x horizon added to the preintegration
    #: (``noise.maneuver_imu_psd``; a CHOICE, the EKF's ``maneuver_noise_time_s``).
    maneuver_noise_time_s: float = 40.0
    #: Preintegration: 1, every IMU sample compensated and handed to GTSAM (the default); k > 1,
    #: two equivalent samples per block of k, compensated per block (``factors.imu.raw_blocks``:
    #: the block's rotation, velocity and position increments exact to 1e-8, the compensation to
    #: first order, the noise discretised on the coarser steps). An option, not the default: the
    #: pre-registered comparison (``benchmarks/probe_coarse_preintegration.py``, 2026-12-17) found
    #: the batch 24 % (sgps) and 9 % (cpgps) faster with 10, iSAM2 8-10 % slower in total (3
    #: repetitions on a VM swinging by 60 %), and its rule reverted the default.
    imu_block_samples: int = 1
    max_iterations: int = 30
    #: Fixed-lag window (s) (a CHOICE: covers a SAR look's neighbourhood and the
    #: 0.5 s pseudorange correlation many times over).
    lag_s: float = 60.0
    #: Fixed-lag: the smoother marginalizes the variables older than the lag in blocks of this
    #: many seconds, so its window holds between ``lag_s`` and ``lag_s`` plus this (0: every
    #: epoch, a window of exactly ``lag_s``). GTSAM's IncrementalFixedLagSmoother re-orders every
    #: variable of the window at each update that marginalizes anything (it constrains the
    #: marginalized ones first), so marginalizing every epoch re-eliminates the whole window every
    #: epoch; a block costs that once per block. A CHOICE of 10 s, measured on the U-2 sgps
    #: mission of 600 s, seed 1: total 40.3 s -> 8.6 s, median epoch 67 -> 9 ms, positions
    #: within 5e-9 m of the every-epoch window's (marginalization keeps the information).
    #: Longer blocks are faster and slower to answer at their marginalizing epochs: 60 s blocks
    #: (pre-registered ``probe_lag_block_length`` and its confirmation ``_fresh``, 1,200 s) took
    #: 0.67-0.92 of the smoother's time on every receiver, but raised its p99 epoch to 39 ms on
    #: dgps (23 ms with 10 s), past the rule's 30 ms, so 10 s stays; 60 s is an option.
    lag_marginalize_every_s: float = 10.0
    #: iSAM2 relinearization thresholds on the tangent-space delta, by variable type (a CHOICE,
    #: measured on the U-2 mission: the models are nonlinear in attitude, almost linear in
    #: position and velocity (pseudorange curvature 1/(2 x 20,000 km), the IMU factor through
    #: the attitude only) and exactly linear in the clock, baro, range-error, ambiguity and SAR
    #: bias variables; GTSAM's single 0.1 relinearized hundreds of variables every tenth epoch,
    #: p99 update 270 ms, against 16-23 ms with these).
    relin_rotation_rad: float = 0.002
    relin_translation_m: float = 10.0
    relin_velocity_threshold_mps: float = 1.0
    relin_target_m: float = 10.0
    #: iSAM2 wildfire threshold for updating old variables' deltas (a CHOICE: effectively off.
    #: The online answer reads the newest keyframe and bias, which sit in the re-eliminated
    #: top of the tree and are exact; the target is re-eliminated into the root at its
    #: refreshes (``target_every``), and the smoothed answer uses a full back-substitution.
    #: With GTSAM's 0.001 the update of old deltas grew with the mission:
    #: 21 ms an epoch at 555 epochs against 6.5 ms.)
    wildfire: float = 1e6
    #: Online estimators: epochs between refreshes of the target estimate and covariance
    #: (a CHOICE: iSAM2 re-eliminates the targets into the root of the tree at a refresh, at a
    #: cost that grows with the epochs since the last one, not with the mission; always
    #: refreshed at each SAR look, the epoch after it, and the last epoch. Keeping the target
    #: at the root at every epoch made every update 20 times slower, measured; a marginal deep
    #: in the tree instead, as until 2026-12-16, cost 0.6 s at 1,200 epochs and grew.)
    target_every: int = 100
    #: Outer relinearization: the IMU factors' gravity and Earth-rate/Coriolis compensation are
    #: evaluated at a guess of the trajectory; when the solution is farther than these from
    #: the guess, the IMU factors are moved to the solution (their gravity and Earth rate,
    #: ``imu_rows.ImuRows._fold``; compensated again sample by sample where the attitude turned
    #: beyond ``imu_rows.FOLD_MAX_ROTATION_RAD``) and the solve repeated (a CHOICE:
    #: 0.25 m moves gravity by 8e-7 m/s^2 and 0.02 m/s the Coriolis term by 3e-6 m/s^2, against
    #: an accelerometer bias sigma of 2.5e-4 m/s^2; measured, the batch and iSAM2 smoothed
    #: solutions then agree to well under a centimetre).
    relin_position_m: float = 0.25
    relin_velocity_mps: float = 0.02
    max_outer: int = 4
    #: The batch smoother's Gauss-Newton iteration (and iSAM2's smoothed solve's, since
    #: ``benchmarks/probe_smoothed_step.py``) has converged after a step that turns no
    #: attitude by more than this and moves no pose by more than ``converge_translation_m``
    #: (``solve._small_step``; a CHOICE: the models are nonlinear in the attitude only, and the
    #: step after one of 1e-5 rad is of order 1e-10 rad; the translation bound is the outer
    #: relinearization's ``relin_position_m``), as well as after one that lowers the error by
    #: less than 1e-8 relative (0: only the latter). Pre-registered: ``benchmarks/probe_batch_step.py``.
    converge_rotation_rad: float = 1e-5
    converge_translation_m: float = 0.25
    #: cpgps double-difference rows (``dd_rows``) are built again at the solution when an antenna
    #: moved farther than this from where they were linearized (a CHOICE: at 2 cm and a milliradian
    #: the tangent's rotation-translation coupling is below 1e-5 m of double difference).
    relin_dd_position_m: float = 0.02
    isam2_max_outer: int = 4
    #: Marginal covariances of the aircraft at every epoch (batch, and the final
    #: smoothed iSAM2 solution). Off: NaN covariances, faster.
    covariances: bool = True
    #: cpgps: resolve the integer ambiguities (LAMBDA, ratio test and success rate, partial
    #: fixing) on the float solution and feed the fixed integers back. False: the paper's
    #: float solution.
    fix_ambiguities: bool = False
    #: Sigma (cycles) of the factors that hold a fixed integer combination (a CHOICE: 1e-3
    #: cycles, 0.2 mm, a tenth of the carrier noise: effectively a constraint, yet not so
    #: tight that the QR solvers see a rank-deficient system).
    fixed_ambiguity_sigma_cycles: float = 1e-3
    #: cpgps: an arc's ambiguity is one variable per span of this length (s), each equated with the
    #: next by a factor of ``AMBIGUITY_LINK_SIGMA_CYCLES`` (0 or None: one variable for the whole
    #: arc). Why: iSAM2 and the fixed-lag smoother pay, at every update, for each factor of a
    #: re-eliminated variable (GTSAM gathers them all as candidates) and, before each
    #: relinearization check and each estimate read, for each clique whose separator holds one
    #: (the wildfire pass); a tracked arc's variable is re-eliminated at every epoch and was tied to
    #: every epoch of its arc (up to 1,200 factors at 1,200 s), so both grew with the mission. A
    #: CHOICE of 60 s, the IMU bias segment's.
    ambiguity_span_s: float | None = 60.0
    #: cpgps with the atmosphere variables (``range_bias_states``) and without ``huber_k``: an
    #: epoch's double differences are one linear factor on the pose, the ambiguities, the
    #: ionosphere and the station troposphere (``GnssRows._dd_rows``), instead of GTSAM's
    #: double-difference factors on per-channel carrier and code bias variables tied to those
    #: (False; the same model, 8 variables an epoch instead of about 16).
    dd_rows: bool = True
    #: iSAM2 online: epochs between resolution attempts while some tracked double
    #: difference is still float (a CHOICE: 10 s; each attempt costs a joint marginal of
    #: the tracked arcs' ambiguities).
    fix_every: int = 10
    #: Robust noise of the code measurements (pseudoranges, double-difference code) and the baro:
    #: Huber with this threshold in sigmas (e.g. 3: bounds what a moderate outlier can pull), or
    #: None, the Gaussian model of the paper and the default. Not on by default (measured
    #: 2026-12-16, iSAM2 online, sgps 600 s, tuning seeds 1001-1004, RMS position error without /
    #: with k = 3: 2.83 / 2.97, 6.31 / 8.52, 3.41 / 4.22, 5.15 / 5.02 m; k = 5 alike): GTSAM
    #: weighs a robust factor at its linearization point, where a new epoch's clock variable
    #: starts at zero, so clean pseudoranges are down-weighted until relinearized. Gross errors
    #: are the screen's (``gate_sigma``), on by default.
    huber_k: float | None = None
    #: Gross-error screen before the factors are made (None: off): a pseudorange whose residual
    #: against the predicted trajectory, less the epoch's median (the clock), exceeds this many
    #: sigmas of measurement, range error and prediction (``fgsar.models.noise.gross_channels``),
    #: or a baro sample likewise against the predicted height, or a SAR sample whose range or range
    #: rate residual, less its collection block's median, exceeds this many measurement sigmas
    #: (blocks of three samples or more), or exceeds this many times a bound on its predicted sigma
    #: (any block; ``SarRows._sar_screen``), is left out and counted in the Estimate's
    #: ``rejected_measurements``. The prediction's sigmas: the initial estimate's position (and, for
    #: SAR, velocity) sigmas (batch) or the previous epoch's (online). A CHOICE: 5 sigmas, the EKF's gate.
    #: With it on, as in the EKF, spikes in the IMU increments are repaired before the factors are
    #: made (``fgsar.models.imu_spikes``; counted as "imu samples repaired" in ``rejected_by_kind``),
    #: and clock jumps, range-error jumps and baro jumps are let through their processes' steps.
    gate_sigma: float | None = 5.0
    #: The online estimators' IMU-interval screen (``fgsar.estimators.graph.imu_watch``; with the
    #: gate): the span (s) of each dead-reckoning chain against the time-differenced pseudoranges
    #: (None or 0: off). A CHOICE: 20 s, so a fault is watched for 10 s at least, while the
    #: anchor's velocity sigma (about 0.05 m/s) adds 1 m over the span.
    imu_watch_span_s: float | None = 20.0
    #: The batch's IMU screen (``batch._imu_fault``; with the gate): when it fires, the intervals
    #: with this many largest chi-squares are each left out in turn (built and solved again) and
    #: the one whose solution has the least total error is kept; 1: the largest alone; "by-receiver"
    #: (the default): ``IMU_FAULT_CANDIDATES_BY_RECEIVER``'s count for the Mission's receiver. A
    #: smeared fault's largest residual can lie off the faulty interval (design notes). The
    #: pre-registered ``benchmarks/probe_batch_imu_candidates.py`` (2026-12-25, every receiver at
    #: once) kept 1: with 5, dgps faulty runs 2.27 -> 0.58 m pooled, NEES 51.9 -> 1.65, sgps 12.7 ->
    #: 12.2 m, cpgps 0.54 -> 0.41 m, but cpgps's mean NEES 2.32 -> 3.48 past the rule's 1.05 times;
    #: judged again per receiver on fresh seeds (``probe_imu_candidates_by_receiver``) it held for
    #: each, and 5 is every receiver's default since. A faulty run takes about 3 times as long
    #: (median 4.4-5.6 s -> 11.6-15.9 s); a clean one, where the screen does not fire, the same.
    imu_fault_candidates: int | str = "by-receiver"
    #: The code level test (``gnss_rows.GnssRows._range_levels``; with the gate): a step of one
    #: satellite's pseudoranges under the range-error jump test's reach (a few metres on dgps), found
    #: by its level over ``gnss_rows.RANGE_LEVEL_WINDOW`` epochs against as many before, and given
    #: to that satellite's range error as a jump at the epoch it is found. True, False, or
    #: "by-receiver" (the default): ``RANGE_LEVEL_TEST_BY_RECEIVER``'s for the Mission's receiver.
    range_level_test: bool | str = "by-receiver"
    #: The batch's code level screen (``code_levels``; with the gate): after its IMU screens, a
    #: step of one satellite's pseudoranges found by its level at the solution, over
    #: ``code_levels.CODE_LEVEL_WINDOW`` epochs against as many before, scanned over the mission,
    #: and given to the satellite's range error at its onset (cpgps: its code rows left out from
    #: there), built and solved again. True, False, or "by-receiver" (the default):
    #: ``CODE_LEVEL_SCREEN_BY_RECEIVER``'s for the receiver (on for dgps and cpgps).
    code_level_screen: bool | str = "by-receiver"
    #: The batch's second IMU screen (``batch._likelihood_ratio_fault``; with the gate): where no
    #: interval passes the first's gate but one's chi-square is beyond
    #: ``batch.IMU_LIKELIHOOD_RATIO_TRIGGER_CHI2``, the five largest are each left out and solved
    #: again, and the best is kept when the fall of the total error is beyond the gate for 9 rows
    #: (a fault the solution spread along the trajectory). True / False, or "by-receiver" (the
    #: default): ``IMU_LIKELIHOOD_RATIO_BY_RECEIVER``'s for the Mission's receiver.
    imu_fault_likelihood_ratio: bool | str = "by-receiver"
    #: cpgps cycle-slip detection threshold (m) on the time-differenced single-difference
    #: carrier phase against the predicted range change; None: off (a CHOICE: about half the L1
    #: wavelength; on slip-free U-2 runs the statistic stays below 0.06 m, measured, and a slip
    #: moves it by at least a wavelength, 0.19 m).
    slip_threshold_m: float | None = 0.1
    #: Use the Mission's terrain height at each target (where it gives one) as a factor on the
    #: target's height (the EKF's ``height_constraint``; on by default, see ``docs/sar.md``).
    height_constraint: bool = True
    #: SAR factors are built again at the solution when the target moved farther than this from
    #: the point they were linearized at (a CHOICE: 1 m moves a 30 km range's gradient by 3e-5).
    relin_sar_target_m: float = 1.0


def code_level_screen(options, receiver):
    """Whether the batch's code level screen runs (``GraphOptions.code_level_screen``; "by-receiver":
    ``CODE_LEVEL_SCREEN_BY_RECEIVER``'s for ``receiver``); with the gate, and for cpgps on the
    double-difference rows' path with code (``dd_rows``, ``dd_code``, atmosphere variables, no
    Huber), where a step's code rows can be left out; anything else refused."""
    v = options.code_level_screen
    if v == "by-receiver":
        v = CODE_LEVEL_SCREEN_BY_RECEIVER[receiver]
    if isinstance(v, bool):
        rows = options.dd_rows and options.dd_code and options.range_bias_states and options.huber_k is None
        return v and options.gate_sigma is not None and (receiver != "cpgps" or bool(rows))
    raise FgsarError(f"graph: code_level_screen must be True, False or 'by-receiver', got {v!r}")


def range_level_test(options, receiver):
    """Whether the code level test runs (``GraphOptions.range_level_test``; "by-receiver":
    ``RANGE_LEVEL_TEST_BY_RECEIVER``'s for ``receiver``); anything else refused with the option's name."""
    v = options.range_level_test
    if v == "by-receiver":
        return RANGE_LEVEL_TEST_BY_RECEIVER[receiver]
    if isinstance(v, bool):
        return v
    raise FgsarError(f"graph: range_level_test must be True, False or 'by-receiver', got {v!r}")
