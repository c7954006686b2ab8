"""The EKFs' IMU watch (``fgsar.estimators.ekf.imu_watch``) and its repair by replay
(``fgsar.estimators.ekf.replay``): found faults under the gate, clean missions untouched, runs of a
batch independent. Missions: the gross-error mission (U-2, SAR thinned by 5) cut at 450 s, test
seed 41; faults from 300 s as ``benchmarks/probe_ekf_imu_replay.py``'s."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.metrics import run_errors
from fgsar.estimators import default_options, ekf
from fgsar.models.dead_reckoning import displacement_test
from fgsar.scenario import load_scenario
from fgsar.simulation.simulate import simulate

from .conftest import SCENARIOS

SEED = 41
SPAN_S = 20.0


def _rms_m(est, truth):
    return float(np.sqrt(np.mean(np.sum(run_errors(est, truth).position_n_m ** 2, axis=1))))


def _repairs(est):
    parts = [p for p in est.rejected_by_kind.split(", ") if p.startswith("imu watch repairs ")]
    return int(parts[0].rsplit(" ", 1)[1]) if parts else 0


def _options(flavour, rx, span=SPAN_S, **kw):
    return dataclasses.replace(default_options(flavour, rx), imu_watch_span_s=span, **kw)


@pytest.fixture(scope="module")
def sgps():
    scen = load_scenario(SCENARIOS / "u2_racetrack.toml").sar_thinned(5).truncated(450.0)
    clean, truth, _ = simulate(scen, "sgps", SEED)
    return clean, truth


def test_a_channel_of_weight_zero_is_a_channel_left_out():
    """The vectorized test (the EKF's runs) with a channel's weight 0 gives what it gives without
    the channel, and each run of a stack what it gives alone."""
    rng = np.random.default_rng(7)
    los = rng.normal(size=(3, 6, 3))
    los /= np.linalg.norm(los, axis=-1, keepdims=True)
    z = rng.normal(scale=3.0, size=(3, 6))
    w = rng.uniform(0.05, 0.2, size=(3, 6))
    dr = np.array([0.5, 2.0, 9.0])
    w0 = w.copy()
    w0[1, 2] = 0.0
    d, tr, chi2, ok = displacement_test(z, los, w0, dr)
    keep = [0, 1, 3, 4, 5]
    d1, tr1, chi1, ok1 = displacement_test(z[1, keep], los[1, keep], w[1, keep], dr[1])
    np.testing.assert_allclose([*d[1], tr[1], chi2[1]], [*d1, tr1, chi1], rtol=1e-10)
    for r in (0, 2):
        dr_, tr_, ch_, _ = displacement_test(z[r], los[r], w[r], dr[r])
        np.testing.assert_allclose([*d[r], tr[r], chi2[r]], [*dr_, tr_, ch_], rtol=1e-10)
    assert ok.all() and ok1
    _, _, _, none = displacement_test(z, los, np.zeros_like(w), dr)
    assert not none.any()


@pytest.mark.parametrize("flavour", ["ekf", "ekf-paper"])
def test_the_watch_leaves_a_clean_mission_as_it_was(sgps, flavour):
    """No repair on the clean mission, and the answer equal to the bit to the filter without it
    (the probe's rule A, here on a test seed)."""
    clean, _ = sgps
    off = ekf.run(clean, _options(flavour, "sgps", None))
    on = ekf.run(clean, _options(flavour, "sgps"))
    assert _repairs(on) == 0
    assert np.array_equal(off.position_e_m, on.position_e_m)
    assert np.array_equal(off.position_cov_n_m2, on.position_cov_n_m2)
    assert np.array_equal(off.target_position_e_m, on.target_position_e_m)


@pytest.mark.parametrize("flavour, fault, off_over_clean", [
    ("ekf", "accel +0.1 m/s x10", 5.0),  # a 1 m/s step: measured 18.8 m off, 2.5 on, 2.4 clean
    ("ekf-paper", "accel +0.25 m/s x20", 5.0),  # a 5 m/s burst: measured 69.3 m off, 6.6 on, 6.6 clean
])
def test_the_watch_finds_an_imu_fault_under_the_gate_and_replays_it(sgps, flavour, fault, off_over_clean):
    """An accelerometer fault under the spike floors at 300 s: without the watch the filter takes
    it in (past ``off_over_clean`` times its clean RMS); with it, found and replayed, the RMS within
    1.25 times clean plus 0.5 m, with one repair or more."""
    from benchmarks.probe_ekf_fault_inflation import _burst
    from benchmarks.probe_imu_watch_gyro import _fault

    clean, truth = sgps
    bad = _burst(clean, 0.1) if fault == "accel +0.1 m/s x10" else _fault(clean, "accel", 0)
    base = _rms_m(ekf.run(clean, _options(flavour, "sgps")), truth)
    assert _rms_m(ekf.run(bad, _options(flavour, "sgps", None)), truth) > off_over_clean * base
    on = ekf.run(bad, _options(flavour, "sgps"))
    assert _repairs(on) >= 1
    assert _rms_m(on, truth) <= 1.25 * base + 0.5


def test_a_gyro_burst_is_repaired_by_freeing_the_attitude_at_the_first_replay(sgps):
    """``ekf-paper`` on sgps, a heading burst under the spike floors (ten gyro-z increments of 8 mrad
    at 300 s, 4.6 deg): it makes no displacement until the aircraft turns, so the watch finds it
    late and locates a velocity step after it. Freeing the velocity there leaves the heading error
    (measured 23.2 m RMS after five repairs, against 6.60 m clean and 157 m without the watch);
    freeing the attitude with it at the first replay lets the measurements since set the heading
    again: within 1.25 times clean plus 0.5 m (measured 6.79 m, one repair)."""
    from benchmarks.probe_imu_watch_gyro import _fault

    clean, truth = sgps
    bad = _fault(clean, "gyro", 2)
    base = _rms_m(ekf.run(clean, _options("ekf-paper", "sgps")), truth)
    velocity = ekf.run(bad, _options("ekf-paper", "sgps", imu_watch_attitude_first=False))
    assert _repairs(velocity) >= 1 and _rms_m(velocity, truth) > 2.0 * base
    attitude = ekf.run(bad, _options("ekf-paper", "sgps", imu_watch_attitude_first=True))
    assert _repairs(attitude) >= 1
    assert _rms_m(attitude, truth) <= 1.25 * base + 0.5


def test_the_full_ekf_widens_an_sgps_heading_burst_as_added_process_noise(sgps):
    """The full EKF on sgps, its watch on, a heading burst (ten gyro-z increments of 8 mrad at 300
    s): the default widening (``PREDICTION_INFLATION_BY_FILTER``, "added-coast" since the
    pre-registered ``benchmarks/probe_ekf_sgps_widening.py``) is "added-coast"'s to the bit, and
    keeps its sigmas where "scaled" pins a wrong position through the range-error states'
    correlations: measured mean position NEES from 310 s 2.85 against 16.7 (clean 0.75), RMS 3.48
    against 3.69 m. Bounds: NEES under half of "scaled"'s, RMS at most 1.05 times."""
    from benchmarks.probe_ekf_fault_inflation import _figures
    from benchmarks.probe_imu_watch_gyro import _fault

    clean, truth = sgps
    bad = _fault(clean, "gyro", 2)
    default = ekf.run(bad, default_options("ekf", "sgps"))
    coast, scaled = (ekf.run(bad, _options("ekf", "sgps", prediction_inflation=f)) for f in ("added-coast", "scaled"))
    np.testing.assert_array_equal(default.position_e_m, coast.position_e_m)
    d, s = _figures(default, truth), _figures(scaled, truth)
    assert d["nees_window"] < 0.5 * s["nees_window"]
    assert d["pos_sq_m2"] ** 0.5 <= 1.05 * s["pos_sq_m2"] ** 0.5


def test_the_watch_tests_a_row_the_screen_left_out_only_within_its_guard(sgps, monkeypatch):
    """A pseudorange +1e6 m at 300 s, which the code screen leaves out: tested by the watch without
    a guard (``IMU_WATCH_SCREENED_MAX_M`` infinite) it makes a false IMU repair (measured: one);
    within the guard (1,000 m of the chain's rows' median change) it is not tested, and the answer
    is the taken-rows form's (the guard 0) to the bit."""
    from benchmarks.probe_gross_errors import corrupt
    from fgsar.estimators.ekf import imu_watch

    clean, _ = sgps
    bad = corrupt(clean, "pseudorange +1e6 m")
    got = {}
    for guard in (0.0, 1000.0, np.inf):
        monkeypatch.setattr(imu_watch, "IMU_WATCH_SCREENED_MAX_M", guard)
        got[guard] = ekf.run(bad, _options("ekf", "sgps"))
    assert _repairs(got[np.inf]) >= 1
    assert _repairs(got[1000.0]) == 0
    np.testing.assert_array_equal(got[1000.0].position_e_m, got[0.0].position_e_m)


def test_a_code_step_and_a_velocity_error_are_told_apart_by_their_displacements():
    """``jump_or_ramp`` on a chain's displacements (1 Hz, 20 epochs, 1 m per axis of noise, seed 7,
    a constant of the anchor's noise in all): a jump of 20 m at epoch 10 fits better as the jump,
    with its onset there; a 1 m/s velocity error from the start of interval 10 fits better as the
    ramp; each by more than a chi-square of 20 (measured 434 and 64.5)."""
    from fgsar.models.dead_reckoning import jump_or_ramp

    rng = np.random.default_rng(7)
    ks = np.arange(1, 21)
    ts = ks.astype(float)
    tr = np.full(ks.size, 3.0)  # 1 m^2 per axis
    base = np.array([3.0, -2.0, 1.0]) + rng.normal(size=(ks.size, 3))
    step = base + np.where((ks >= 10)[:, None], [12.0, -16.0, 0.0], 0.0)
    ramp = base + np.clip(ts - 9.0, 0.0, None)[:, None] * np.array([0.6, 0.8, 0.0])
    (fj, rj, nj), (_, rv, _) = jump_or_ramp(ks, ts, step, tr, 1, lambda f: float(f - 1))
    assert fj == 10 and nj == 11 and rj + 20.0 < rv
    (_, rj, _), (_, rv, _) = jump_or_ramp(ks, ts, ramp, tr, 1, lambda f: float(f - 1))
    assert rv + 20.0 < rj
    assert jump_or_ramp(ks[:2], ts[:2], step[:2], tr[:2], 1, lambda f: float(f - 1)) is None


def test_a_satellites_code_step_is_judged_no_imu_fault_and_an_imu_fault_still_is(sgps):
    """``ekf-paper`` on sgps, one satellite's pseudoranges +30 m from 300 s on (four channels, so
    the chain's test cannot tell that row at an epoch): without the judgement the watch repairs
    (measured one repair); with it (``imu_watch_code_steps``) the failure is judged a code step, no
    repair, the answer the filter's without the watch to the bit. An accelerometer fault (a 5 m/s
    burst at 300 s) is still judged the IMU's and repaired, within 1.25 times clean plus 0.5 m."""
    from benchmarks.probe_gross_errors import corrupt
    from benchmarks.probe_imu_watch_gyro import _fault

    clean, truth = sgps
    bad = corrupt(clean, "one satellite +30 m from the epoch on")
    now = ekf.run(bad, _options("ekf-paper", "sgps", imu_watch_code_steps=False))
    judged = ekf.run(bad, _options("ekf-paper", "sgps", imu_watch_code_steps=True))
    off = ekf.run(bad, _options("ekf-paper", "sgps", None))
    assert _repairs(now) >= 1
    assert _repairs(judged) == 0 and "imu watch code steps" in judged.rejected_by_kind
    np.testing.assert_array_equal(judged.position_e_m, off.position_e_m)
    imu = ekf.run(_fault(clean, "accel", 0), _options("ekf-paper", "sgps", imu_watch_code_steps=True))
    base = _rms_m(ekf.run(clean, _options("ekf-paper", "sgps")), truth)
    assert _repairs(imu) >= 1 and _rms_m(imu, truth) <= 1.25 * base + 0.5


@pytest.mark.parametrize("rx", ["sgps", "cpgps"])
def test_a_replay_changes_its_own_run_of_a_batch_only(sgps, rx):
    """A clean and a faulty mission in one batch: each run's answer as it is alone (to 1e-6 m:
    the batch's linear algebra rounds differently), the repair in the faulty run only. cpgps: the
    replay's slip-test state is the faulty run's."""
    from benchmarks.probe_imu_watch_gyro import _fault

    if rx == "sgps":
        clean, truth = sgps
    else:
        scen = load_scenario(SCENARIOS / "u2_racetrack.toml").sar_thinned(5).truncated(450.0)
        clean, truth, _ = simulate(scen, rx, SEED)
    bad = _fault(clean, "accel", 0)
    opt = _options("ekf", rx)
    both = ekf.run([clean, bad], opt)
    alone = [ekf.run(m, opt) for m in (clean, bad)]
    for b, a in zip(both, alone):
        assert np.abs(b.position_e_m - a.position_e_m).max() < 1e-6
        assert np.abs(b.target_position_e_m - a.target_position_e_m).max() < 1e-6
    assert _repairs(both[0]) == 0 and _repairs(both[1]) >= 1
    assert _rms_m(both[1], truth) <= 1.25 * _rms_m(both[0], truth) + 0.5


def test_the_watch_is_on_by_default_where_its_probe_held():
    """``imu_watch_span_s="by-receiver"`` (the default) reads ``IMU_WATCH_SPAN_S_BY_RECEIVER`` by the
    filter's name and the receiver (off where not listed); a span or None is taken as given;
    anything else is refused with the option's name. ``imu_watch_attitude_first`` likewise, by
    ``IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER``."""
    from fgsar.errors import FgsarError
    from fgsar.estimators.ekf.options import (
        IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER,
        IMU_WATCH_SPAN_S_BY_RECEIVER,
        imu_watch_attitude_first,
        imu_watch_span_s,
    )

    assert IMU_WATCH_SPAN_S_BY_RECEIVER  # the probe turned it on somewhere
    for flavour in ("ekf", "ekf-paper", "ekf-white-bias"):
        for rx in ("sgps", "dgps", "cpgps"):
            assert imu_watch_span_s(default_options(flavour, rx), rx) == IMU_WATCH_SPAN_S_BY_RECEIVER.get((flavour, rx))
    assert imu_watch_span_s(_options("ekf", "cpgps", 12.5), "cpgps") == 12.5
    assert imu_watch_span_s(_options("ekf", "sgps", None), "sgps") is None
    for bad in (-1.0, "20", True):
        with pytest.raises(FgsarError, match="imu_watch_span_s must be"):
            imu_watch_span_s(_options("ekf", "sgps", bad), "sgps")
    # the repair's form: by the same cells' table, a bool as given, anything else refused
    for flavour in ("ekf", "ekf-paper", "ekf-white-bias"):
        for rx in ("sgps", "dgps", "cpgps"):
            assert imu_watch_attitude_first(default_options(flavour, rx), rx) == ((flavour, rx) in IMU_WATCH_ATTITUDE_FIRST_BY_RECEIVER)
    assert imu_watch_attitude_first(_options("ekf", "cpgps", imu_watch_attitude_first=True), "cpgps") is True
    assert imu_watch_attitude_first(_options("ekf-paper", "dgps", imu_watch_attitude_first=False), "dgps") is False
    for bad in (1, "yes", None):
        with pytest.raises(FgsarError, match="imu_watch_attitude_first must be"):
            imu_watch_attitude_first(_options("ekf", "sgps", imu_watch_attitude_first=bad), "sgps")
    # the judgement of a failure: by its cells' table, a bool as given, anything else refused
    from fgsar.estimators.ekf.options import IMU_WATCH_CODE_STEPS_BY_RECEIVER, imu_watch_code_steps

    for flavour in ("ekf", "ekf-paper", "ekf-white-bias"):
        for rx in ("sgps", "dgps", "cpgps"):
            assert imu_watch_code_steps(default_options(flavour, rx), rx) == ((flavour, rx) in IMU_WATCH_CODE_STEPS_BY_RECEIVER)
    assert imu_watch_code_steps(_options("ekf", "dgps", imu_watch_code_steps=True), "dgps") is True
    with pytest.raises(FgsarError, match="imu_watch_code_steps must be"):
        imu_watch_code_steps(_options("ekf", "sgps", imu_watch_code_steps="on"), "sgps")
