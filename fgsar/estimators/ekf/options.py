"""Structure and tuning of the EKF, and the paper's reduced-order filter's options."""

from __future__ import annotations

from dataclasses import dataclass

from fgsar.errors import FgsarError

#: ``EkfOptions.prediction_inflation="by-receiver"``: the widening's form per receiver. dgps
#: "added" (``benchmarks/probe_fault_inflation_differential.py``, seeds 7631-7640, 50 sub-floor
#: IMU bursts per flavour: the full EKF's pooled RMS 1.61 -> 1.47 m, target 8.23 -> 6.37 m, NEES
#: excess 4.62 -> 2.06; no widening on any clean mission); cpgps "added-coast" (the same probe
#: missed "added": a pitch burst's run 0.85 -> 125 m, a bifurcation with seven widenings at the
#: cap; then ``probe_fault_inflation_cpgps.py``, seeds 7646-7655, every flavour held: the full
#: EKF's pooled RMS 0.959 -> 0.893 m, target 4.97 -> 4.73 m, NEES excess 11.1 -> 1.04, no run
#: batched or alone past 1.25 x "scaled" + 0.1 m); sgps "scaled" (the earlier probe's misses and a
#: development look, RMS 7.76 -> 8.73 m).
PREDICTION_INFLATION_BY_RECEIVER = {"sgps": "scaled", "dgps": "added", "cpgps": "added-coast"}
#: ``prediction_inflation="by-receiver"``: a (filter, receiver) entry here is taken over the
#: receiver's form above. The full EKF on sgps "added-coast" since the pre-registered
#: ``benchmarks/probe_ekf_sgps_widening.py`` (2026-12-25, fresh seeds 7709-7716, 48 sub-floor IMU
#: faults, its IMU watch on): pooled RMS "scaled" / "added-coast" 8.50 / 8.48 m, target 14.62 / 14.62
#: m, mean position NEES 11.4 / 6.8, no run past 1.25 x "scaled" + 0.1 m, clean and targeting-study
#: answers equal to the bit. "scaled" keeps position's correlation coefficients with the range-error
#: states as it widens it, so the rows then pin a wrong position through them (a heading burst,
#: tuning seed 1002: the sigma fell below its clean value, the errors 5-16 m). ``ekf-white-bias``
#: (no watch) keeps "scaled" (a development look: pooled 7.97 -> 10.2 m with "added-coast");
#: ``ekf-paper``'s gate does not fire on these faults (equal to the bit either way).
PREDICTION_INFLATION_BY_FILTER = {("ekf", "sgps"): "added-coast"}


#: ``EkfOptions.imu_watch_span_s="by-receiver"``: the watch's span (s) per (filter, receiver),
#: None (off) where not listed. By the pre-registered ``benchmarks/probe_ekf_imu_replay.py``
#: (2026-12-25, fresh seeds 7685-7692, 48 sub-floor IMU faults per cell): on where its rule held
#: (the full EKF on sgps: pooled RMS 27.3 -> 5.2 m, NEES 249 -> 5.9; on dgps 1.68 -> 1.52 m;
#: ``ekf-paper`` on dgps 3.54 -> 1.62 m, NEES 38.5 -> 4.7), off then where it missed (``ekf-paper`` on
#: sgps: its target 52 -> 59 m; cpgps, both: pitch bursts located late, 0.64 -> 5.64 m) and for
#: ``ekf-white-bias`` (not probed). The graph's span, 20 s (``GraphOptions.imu_watch_span_s``).
#: ``ekf-paper`` on sgps and cpgps on since the pre-registered ``benchmarks/probe_ekf_imu_attitude.py``
#: (2026-12-25, seeds 7701-7708) with the repair freeing the attitude at its first replay
#: (``IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER``); the full EKF on cpgps stays off (that probe: 0.70 m
#: off, 1.26 m with the watch, NEES 3.0 / 8.2).
IMU_WATCH_SPAN_S_BY_RECEIVER = {("ekf", "sgps"): 20.0, ("ekf", "dgps"): 20.0, ("ekf-paper", "sgps"): 20.0,
                                ("ekf-paper", "dgps"): 20.0, ("ekf-paper", "cpgps"): 20.0}


#: ``EkfOptions.imu_watch_attitude_first="by-receiver"``: the (filter, receiver) cells whose repairs
#: free the attitude with the velocity at the first replay (the velocity alone elsewhere, the
#: attitude then on an escalation). By the pre-registered ``benchmarks/probe_ekf_imu_attitude.py``
#: (2026-12-25, fresh seeds 7701-7708, 48 sub-floor IMU faults per cell): ``ekf-paper`` on every
#: receiver (sgps pooled RMS 79.1 off / 24.8 velocity form / 9.3 m, target 59.4 / 58.0 / 18.4 m, NEES
#: 244 / 31 / 2.7; dgps 3.56 / 1.80 / 1.67 m; cpgps 2.50 / 2.03 / 1.96 m, NEES 18.0 / 8.0 / 7.5);
#: not the full EKF (its target on sgps 9.44 -> 10.15 m and dgps 7.37 -> 7.90 m against the
#: velocity form, past the rule's 1.05 times plus 0.05 m).
IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER = frozenset({("ekf-paper", "sgps"), ("ekf-paper", "dgps"), ("ekf-paper", "cpgps")})


#: ``EkfOptions.imu_watch_code_steps="by-receiver"``: the (filter, receiver) cells whose watch judges
#: a failing chain's displacements a code step or the IMU's before it repairs
#: (``dead_reckoning.IMU_WATCH_CODE_STEP_EPOCHS``). By the pre-registered
#: ``benchmarks/probe_ekf_imu_code_step.py`` (2026-12-25, fresh seeds 7725-7732, per cell):
#: ``ekf-paper`` on sgps (non-IMU corrupt records pooled RMS 8.18 -> 7.69 m, false repairs 4 -> 0, a
#: satellite's +30 m step 13.2 -> 9.8 m; IMU faults 8.96 -> 8.95 m) and cpgps (records 2.23 -> 2.06 m,
#: false repairs 24 -> 4; IMU faults 2.61 -> 2.63 m, NEES 13.9 -> 14.6, inside the rule's bounds). Not
#: the full EKF (no false repair there to withhold; a held repair of a pitch burst cost a target, sgps
#: pooled 8.44 -> 9.41 m, dgps 4.03 -> 4.86 m) nor ``ekf-paper`` on dgps (a 2 m/s step judged a code
#: step, 1.10 -> 4.16 m).
IMU_WATCH_CODE_STEPS_BY_RECEIVER = frozenset({("ekf-paper", "sgps"), ("ekf-paper", "cpgps")})


def _by_cell(options, receiver, field, table):
    """A watch switch of ``options`` (``field``) on a Mission of ``receiver``: True, False, or
    "by-receiver" (whether the cell is in ``table``); anything else refused with the option's name."""
    v = getattr(options, field)
    if v == "by-receiver":
        return (options.name, receiver) in table
    if isinstance(v, bool):
        return v
    raise FgsarError(f"ekf: {field} must be True, False or 'by-receiver', got {v!r}")


def imu_watch_attitude_first(options, receiver):
    """Whether the IMU watch's repairs free the attitude at the first replay, for ``options`` on a
    Mission of ``receiver``; a value that is not a bool or "by-receiver" is refused with the
    option's name."""
    return _by_cell(options, receiver, "imu_watch_attitude_first", IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER)


def imu_watch_code_steps(options, receiver):
    """Whether the IMU watch judges a failure a code step or the IMU's before it repairs, for
    ``options`` on a Mission of ``receiver``; refused as :func:`imu_watch_attitude_first`."""
    return _by_cell(options, receiver, "imu_watch_code_steps", IMU_WATCH_CODE_STEPS_BY_RECEIVER)


def imu_watch_span_s(options, receiver):
    """The IMU watch's span (s) for ``options`` on a Mission of ``receiver``, None for off; a
    value that is not a span is refused with the option's name."""
    v = options.imu_watch_span_s
    if v == "by-receiver":
        return IMU_WATCH_SPAN_S_BY_RECEIVER.get((options.name, receiver))
    if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0.0):
        return float(v) if v else None
    raise FgsarError(f"ekf: imu_watch_span_s must be a span in seconds, None or 'by-receiver', got {v!r}")


@dataclass(frozen=True)
class EkfOptions:
    """Structure and tuning of the EKF.

    Structure: the full-order EKF by default, with the IMU's gyro and accelerometer
    bias states (``imu_bias_states``; 32-34 states). For a static target its final
    estimate then holds the whole-mission smoother's information
    (``benchmarks/probe_ekf_bias_states.py``). The default since 2026-12-17 (before, the
    filter left the bias states out; that variant is ``white_bias_options``,
    ``--estimator ekf-white-bias``): at 1.00-1.08x the run time it was consistent in the
    suite's Monte Carlo checks (``tests/test_ekf.py``, seeds 1-24, all nine pass) and on
    the evaluation seeds 90001-90100 its target NEES after set 2 is inside the 95 % band
    for every receiver (sgps 2.78, dgps 2.61, cpgps 2.99; the variant's dgps 2.46 is not;
    ``benchmarks/results/probe-imu-maneuver-model.json``).

    Tuning without the bias states (``white_bias_options``): the filter treats their
    effect as white noise of PSD ``sigma_bias^2 * bias_noise_time_s`` on velocity and
    attitude. ``bias_noise_time_s`` = 40 s
    is a CHOICE: the error-growth horizon over which a bias acts before the
    GPS updates absorb it into the attitude and velocity estimates, chosen in
    2026-12 on tuning seeds 1000-1011 before the filter knew the scale-factor and
    misalignment errors. A pre-registered retune (2026-12-17,
    ``benchmarks/tune_ekf_bias_noise_time.py``: seeds 1000-1029 at 700 s, grid
    5 / 10 / 20 / 40 s) chose 5 s (worst velocity ratio e^2 / sigma^2 0.64-1.10
    against 0.47-0.73 at 40 s) and met its rule on seeds 90001-90100 (target NEES
    after set 2 in band for every receiver, dgps 2.46 -> 2.63; dgps final target
    13.7 against 15.4 ft), but the suite's Monte Carlo check
    (``tests/test_ekf.py::test_target_consistency_and_nees``, seeds 1-24) failed at
    5 s for sgps (vertical target ratio 1.42 > 1.4): not adopted. A second pre-registered
    retune on the target NEES at both collection rates (``benchmarks/tune_ekf_target_nees.py``:
    seeds 2000-2059, grid 5 / 10 / 15 / 20 / 40 s) chose 10 s and met its evaluation rule on
    seeds 90001-90100 (dgps final target 13.6 against 15.4 ft, but its NEES 2.46 unchanged),
    and failed the same suite check (sgps target NEES 4.15 > 4.06 on seeds 1-24): not adopted;
    40 s stays.
    ``maneuver_noise_time_s`` sets the white noise of what acts only in manoeuvres
    (:meth:`_Filter._maneuver_psd`): scale factor and misalignment times the
    specific force beyond level flight's and times the body rate; the bias horizon
    sets, without IMU-bias states, the move of a body-frame bias held as an apparent
    tilt when the aircraft turns. In level flight the z scale factor times g acts
    as a vertical-accel bias: the vertical-accel state's sigma includes it.
    The float ambiguities are random constants with a random-walk floor
    ``ambiguity_psd_m2ps`` = 1e-6 m^2/s (a CHOICE: a millimetre per
    quarter hour, for what the atmosphere budget of the range-bias states
    misses, such as the elevation change of the mapping functions).
    """

    imu_bias_states: bool = True
    range_bias_states: bool = True
    station_tropo_state: bool = True  # dgps, cpgps
    bias_noise_time_s: float = 40.0
    #: Horizon (s) over which the IMU scale-factor and misalignment errors act as a bias while the
    #: aircraft manoeuvres (``noise.maneuver_imu_psd``; the graph's ``maneuver_noise_time_s``, a
    #: CHOICE). Until 2026-12-17 it was ``bias_noise_time_s`` itself; split so that the bias
    #: stand-in can be tuned alone.
    maneuver_noise_time_s: float = 40.0
    ambiguity_psd_m2ps: float = 1e-6
    dd_code: bool = True  # cpgps: also use double-difference pseudoranges (the paper uses carrier only)
    #: Innovation gate (None: off): while an update's normalized innovation squared exceeds the
    #: chi-square quantile of a ``gate_sigma`` normal deviate, its most likely outlier row is
    #: excluded (``updates.Updates._update``). A CHOICE, the default since 2026-12-16 (robust by
    #: default, issue 21): 5 sigmas, a false alarm per 1.7 million clean updates. With the gate on,
    #: spikes in the IMU increments are also repaired before integration (``fgsar.models.imu_spikes``),
    #: receiver clock jumps given to the clock state (``GnssUpdates._clock_jump``), and steps of one
    #: satellite's range error or of the baro, confirmed over two epochs, to their states
    #: (``GnssUpdates._range_jump``, ``Updates._baro_jump``).
    gate_sigma: float | None = 5.0
    #: How the prediction is widened where a majority of a GNSS update's rows fail the gate (the
    #: prediction is what is off: an IMU fault; ``Updates._inflated``): "scaled", ``D P D`` on the
    #: navigation and clock states (every correlation coefficient kept); "added", ``P + (f - 1)
    #: P_ff``, the same states' block grown as process noise the model did not have (their
    #: covariances with the other states kept, so their correlations shrink); "added-coast",
    #: "added" but no widening where even the largest (sigmas times 1,000) leaves the update failing
    #: its gate, and that epoch's GNSS update skipped for the run; "by-receiver" (the
    #: default), ``PREDICTION_INFLATION_BY_FILTER``'s for the filter (``name``) and the Mission's
    #: receiver where it has an entry, else ``PREDICTION_INFLATION_BY_RECEIVER``'s. A CHOICE by four
    #: pre-registered probes: ``benchmarks/probe_ekf_fault_inflation.py`` (every receiver at once,
    #: 2026-12-24: "added" the better in most cells, missed in two),
    #: ``probe_fault_inflation_differential.py`` (per receiver, on the code with the slip
    #: majority rules, 2026-12-25: dgps held, cpgps missed: one pitch burst diverged),
    #: ``probe_fault_inflation_cpgps.py`` ("added-coast" for cpgps: held for every flavour), and
    #: ``probe_ekf_sgps_widening.py`` ("added-coast" for the full EKF on sgps, with its IMU watch).
    prediction_inflation: str = "by-receiver"
    #: cpgps cycle-slip detection, as the graph's (GraphOptions.slip_threshold_m): the change of a
    #: channel's single-difference phase against the INS-predicted range change, less the median
    #: over the channels; beyond this (m) the channel's ambiguity state restarts. None: off.
    slip_threshold_m: float | None = 0.1
    #: A slip test that flags half or more of three or more channels restarts none of them (the
    #: INS prediction it measures against is what is off: an IMU fault moves it on every line of
    #: sight at once; ``noise.slipped_channels``). On for the full-order EKFs, off for the paper's
    #: reduced filter (``paper_options``) and the graph (``noise.SLIP_MAJORITY_RESTARTS_NONE``): a
    #: CHOICE by the pre-registered ``benchmarks/probe_slip_majority.py`` (one switch for every
    #: estimator: missed, mixed for ekf-paper and iSAM2) and ``probe_slip_majority_ekf.py``. Alone,
    #: its cost: true slips on half or more of the channels at one epoch, with no gap in the
    #: record (a gap starts new arcs anyway), are not restarted (``slip_majority_deferred`` mends it).
    slip_majority_restarts_none: bool = True
    #: With ``slip_majority_restarts_none``: a first majority verdict leaves that epoch's carrier
    #: rows out and is judged at the next epoch, a step (true slips on many channels at once:
    #: restarted then) or a recurring prediction error (none restarts); see
    #: ``GnssUpdates._cycle_slips``. A CHOICE by the pre-registered ``benchmarks/probe_slip_step.py``
    #: (fresh seeds: 30 simultaneous slips 1.12 m pooled RMS against 1.53 m without it and 1.12 m
    #: with the per-channel verdict; 40 IMU bursts 1.27 m against 1.29 m and 22.5 m).
    slip_majority_deferred: bool = True
    #: The slip test's reference for the previous epoch's antenna (``GnssUpdates._cycle_slips``):
    #: "fed-back", moved by every correction fed back since (baro, SAR, GNSS), so that the test
    #: measures the mechanization's motion alone; "corrected", the previous epoch's corrected
    #: antenna (the baro and SAR updates since count as motion). "corrected" stays, a CHOICE by the
    #: pre-registered ``benchmarks/probe_slip_reference.py`` (2026-12-25): "fed-back" cut ekf-paper's
    #: false restarts on 20 clean missions 61 -> 24 (pooled RMS 2.138 -> 2.121 m) but gave the full
    #: EKF one more (5 against 4), which its rule did not allow.
    slip_reference: str = "corrected"
    #: With a value: the slip threshold is the larger of ``slip_threshold_m`` and this many sigmas
    #: of the statistic as the prediction's velocity covariance gives it (a one-cycle slip smaller
    #: than that goes undetected while the velocity is uncertain). None: the fixed threshold, a
    #: CHOICE by the same probe (gate 4: no false restart left, but the one-cycle slip at epoch 5
    #: hidden on 4 of 10 ekf-paper missions).
    slip_gate_sigma: float | None = None
    #: SAR bias states, per collection (the biases are held over a collection and drawn afresh for
    #: the next, ``fgsar.simulation.sensors.sar``): "full", the four random biases of the paper's truth model
    #: (range clock dr_CL, propagation speed dC, Doppler dr_D, frequency dF; exact); "lumped", the
    #: paper's filter: a range bias and a range-rate bias, started at each collection with the
    #: variance of dr_CL + r dC and dr_D + rdot (dC + dF) at its first sample.
    sar_bias: str = "full"
    #: Use the Mission's terrain height at each target (``/targets/terrain_height_m``, where the
    #: Mission gives one) as a pseudo-measurement of the target's height (a DTED-class map). On by
    #: default: the pre-registered design study's rule (``benchmarks/bench_targeting.py``,
    #: ``docs/sar.md``) made it the default.
    height_constraint: bool = True
    #: Without range-error states: the correlated range-error budget's variance, times this, added
    #: to the pseudorange (and double-difference) noise as white noise (None: not added). The
    #: paper's reduced-order filter tuning (``paper_options``).
    white_range_error_scale: float | None = None
    #: The IMU watch (``fgsar.estimators.ekf.imu_watch``, its repair by replay; with the gate): the
    #: span (s) of each dead-reckoning chain against the time-differenced pseudoranges (None or 0:
    #: off), as the graph's ``GraphOptions.imu_watch_span_s``; "by-receiver" (the default):
    #: ``IMU_WATCH_SPAN_S_BY_RECEIVER``'s for the filter (``name``) and the Mission's receiver.
    imu_watch_span_s: float | str | None = "by-receiver"
    #: The watch's repair: True frees the attitude (``imu_watch.IMU_WATCH_FREED_TILT_SIGMA_RAD``) with
    #: the velocity on the located intervals at the first replay, and a second failure within a span
    #: of a repair replays nothing (nothing more to free); False frees the velocity alone, the
    #: attitude too on such a second failure (the graph's escalation); "by-receiver" (the default):
    #: ``IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER``'s for the filter and the Mission's receiver.
    imu_watch_attitude_first: bool | str = "by-receiver"
    #: The watch's judgement of a failure (``dead_reckoning.IMU_WATCH_CODE_STEP_EPOCHS``): True fits the
    #: failing chain's displacements as a code step and as the IMU's velocity error and makes no
    #: repair where the step fits better (one satellite's pseudoranges stepped); False repairs
    #: every failure; "by-receiver" (the default): ``IMU_WATCH_CODE_STEPS_BY_RECEIVER``'s.
    imu_watch_code_steps: bool | str = "by-receiver"
    #: Name written to the Estimate.
    name: str = "ekf"


#: The paper's reduced-order filter (Young 1999): 11 INS states, 2 clock states (sgps, dgps) or one
#: float ambiguity per channel (cpgps, carrier only), 5 SAR states (range bias, range-rate bias,
#: target x/y/z): 18 / 18 / 20 with 4 channels and one target. The correlated range errors it has
#: no states for enter as white noise of their budget's variance times this factor, per receiver
#: (a tuning CHOICE, made on tuning seeds 7001-7006 of the U-2 mission cut at 700 s, disjoint
#: from every evaluation seed: grid 1 / 10 / 100, the value whose aircraft position NEES is
#: nearest 3; measured sgps 71.8 / 13.2 / 2.75, dgps 6.86 / 3.26 / 1.22, cpgps 4.42 / 2.44 / 1.46).
#: Retuned 2026-12-17 by a pre-registered protocol (``benchmarks/tune_ekf_target_nees.py``: tuning
#: seeds 2000-2059, the larger of |ln(NEES / 3)| of the aircraft position and the target after set
#: 2; evaluation seeds 90001-90100): dgps 10 -> 20 (aircraft position NEES 3.84 -> 2.79, target
#: 2.68 -> 2.49, RMS 3-D target after set 2 16.0 -> 16.2 ft), cpgps 10 -> 3 (aircraft 3.36 -> 3.77,
#: target 2.36 -> 2.86, RMS 15.0 -> 10.5 ft); sgps stayed 100 (200 was chosen on the tuning seeds
#: and did worse on the evaluation seeds by that rule: aircraft NEES 1.94).
#: Retuned 2026-12-20 by a pre-registered conservative rule (``benchmarks/tune_paper_conservative.py``:
#: the least scale on the tuning seeds 2000-2059 whose target and aircraft NEES are both at or below
#: their band's upper edge, so that the reduced-order filter is nowhere over-confident; evaluated on
#: fresh seeds 92001-92100): sgps 100 -> 200 (target NEES after set 2 4.09 -> 2.90, aircraft 2.77 ->
#: 2.12, conservative; RMS 3-D target after set 2 37.4 -> 39.0 ft, paired ratio 1.044, 1.031-1.058),
#: cpgps 3 -> 2 (target 2.62 -> 2.72, aircraft 3.31 -> 3.41; RMS 10.6 -> 10.1 ft, 0.945,
#: 0.915-0.973); dgps stays 20 (its target NEES on the fresh seeds 2.60, inside the band).
#: cpgps 2 -> 1 on 2026-12-22 by the same rule on a grid reaching below 2 (2 was its grid's least,
#: and on 300 fresh seeds its target NEES was 2.72, 2.48-2.98; ``benchmarks/tune_paper_cpgps_below_grid.py``,
#: tuning seeds 2000-2059, evaluation seeds 95001-95100): target NEES after set 2 2.53 -> 2.86,
#: aircraft 3.03 -> 3.21, RMS 3-D target after set 2 10.10 -> 10.10 ft (ratio 1.000, 0.968-1.036).
PAPER_WHITE_RANGE_ERROR_SCALE = {"sgps": 200.0, "dgps": 20.0, "cpgps": 1.0}


def white_bias_options(**overrides) -> EkfOptions:
    """Options of the EKF without the IMU's bias states (``--estimator ekf-white-bias``; 26-28
    states): their effect as white noise over ``bias_noise_time_s``. fgsar's default EKF until
    2026-12-17, kept so that the figures stored before then can be reproduced; for a static
    target its final estimate knows less than the smoother's (``benchmarks/probe_ekf_bias_states.py``)."""
    return EkfOptions(**(dict(imu_bias_states=False, name="ekf-white-bias") | overrides))


def paper_options(receiver, **overrides) -> EkfOptions:
    """Options of the paper's reduced-order filter (``--estimator ekf-paper``) for ``receiver``."""
    # The bias stand-in's horizon at the 40 s its white-noise scales were tuned with, whatever the
    # default EKF's.
    # The paper's 11 INS states carry no IMU-bias states.
    base = dict(imu_bias_states=False, range_bias_states=False, station_tropo_state=False, dd_code=False, sar_bias="lumped",
                white_range_error_scale=PAPER_WHITE_RANGE_ERROR_SCALE[receiver], bias_noise_time_s=40.0,
                slip_majority_restarts_none=False, name="ekf-paper")
    base.update(overrides)
    return EkfOptions(**base)
