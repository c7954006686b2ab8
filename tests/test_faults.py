"""Faults in flight data: GPS outages, pseudorange outliers, cycle slips, satellite set changes.

Each fault is a scenario option of the simulator; the estimators know nothing of it
(no truth is read), and each test compares against the same seed without the fault.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from analysis.metrics import run_errors
from fgsar.errors import FgsarError
from fgsar.estimators import ekf, graph
from fgsar.scenario import load_scenario
from fgsar.simulation.simulate import simulate

from .conftest import SCENARIOS
from .test_ambiguity import _correct

U2 = SCENARIOS / "u2_racetrack.toml"
MISSION_S = 600.0


def _outage_scenario():
    """The outage tests' U-2 mission: 600 s without the SAR collections (they play no part in an
    outage; a CHOICE for the suite's time: 700 s with them until 2026-12-16)."""
    scen = load_scenario(U2).truncated(MISSION_S)
    return dataclasses.replace(scen, sar=dataclasses.replace(scen.sar, looks=()))


def _with_gps(scen, **changes):
    errors = {k: v for k, v in changes.items() if hasattr(scen.gps.errors, k)}
    config = {k: v for k, v in changes.items() if k not in errors}
    gps = dataclasses.replace(scen.gps, errors=dataclasses.replace(scen.gps.errors, **errors), **config)
    return dataclasses.replace(scen, gps=gps)


def _rms_m(est, truth, window=None):
    r = run_errors(est, truth)
    keep = np.ones(r.time_s.size, bool) if window is None else (r.time_s >= window[0]) & (r.time_s < window[1])
    return float(np.sqrt(np.mean(np.sum(r.position_n_m[keep] ** 2, axis=1))))


# ------------------------------------------------------------------ outages
def test_outages_are_read_from_the_scenario_file(tmp_path):
    text = U2.read_text().replace("[gps.base]", "[[gps.outage]]\nstart_s = 200.0\nduration_s = 60.0\n\n[gps.base]")
    path = tmp_path / "outage.toml"
    path.write_text(text)
    scen = load_scenario(path)
    assert scen.gps.outages == ((200.0, 60.0),)
    mission, _, _ = simulate(scen.truncated(300.0), "sgps", 5)
    t = mission.gnss.time_s
    inside = (t >= 200.0) & (t < 260.0)
    assert np.all(mission.gnss.sv_id[inside] == 0) and np.all(mission.gnss.sv_id[~inside].max(axis=1) > 0)
    path.write_text(text.replace("duration_s = 60.0", "duration_s = -5.0"))
    with pytest.raises(FgsarError, match=r"outage\[0\]\.duration_s: expected a positive value"):
        load_scenario(path)


@pytest.fixture(scope="module")
def outage_runs():
    """sgps, seed 31, 600 s: no outage, a 60 s outage from 300 s, a 300 s outage from 150 s."""
    scen = _outage_scenario()
    out = {}
    for label, outages in (("none", ()), ("60", ((300.0, 60.0),)), ("300", ((150.0, 300.0),))):
        mission, truth, _ = simulate(_with_gps(scen, outages=outages), "sgps", 31)
        ests = {"ekf": ekf.run(mission)}
        ests["batch"] = graph.batch(mission, init=ests["ekf"])
        ests["isam2"] = graph.isam2(mission)[0]
        out[label] = (outages, truth, ests)
    return out


@pytest.mark.xdist_group("faults-outage")  # shares the module fixture outage_runs
@pytest.mark.parametrize("label", ["60", "300"])
def test_estimators_coast_through_an_outage_and_recover(outage_runs, label):
    """Seed 31. During the outage every estimator's position error stays inside 3 sigma
    (per axis, at least 99 % of the epochs), the online estimators' sigma grows over it, the
    smoother's sigma inside it exceeds its sigma before it; from 60 s after the outage on,
    the RMS position error is within 2x of the same seed's run without the outage."""
    (start, duration), = outage_runs[label][0]
    _, truth, ests = outage_runs[label]
    _, truth0, ests0 = outage_runs["none"]
    for name, est in ests.items():
        r = run_errors(est, truth)
        inside = (r.time_s >= start) & (r.time_s < start + duration)
        before = (r.time_s >= start - 60.0) & (r.time_s < start)
        z = np.abs(r.position_n_m[inside]) / r.position_sigma_m[inside]
        assert np.mean(z <= 3.0) >= 0.99, (name, z.max())
        sig = np.linalg.norm(r.position_sigma_m, axis=1)
        if name == "batch":
            assert sig[inside].max() > sig[before].max(), name
        else:
            assert sig[inside][-1] > 1.1 * sig[before][-1], (name, sig[inside][-1], sig[before][-1])
        after = (start + duration + 60.0, MISSION_S)
        assert _rms_m(est, truth, after) <= 2.0 * _rms_m(ests0[name], truth0, after), name


@pytest.mark.xdist_group("faults-outage")  # shares the module fixture outage_runs
def test_satellite_set_changes_keep_the_estimate_consistent(outage_runs):
    """Seed 31, no outage: within 10 s of each change of the tracked set (satellites setting and
    rising), every estimator's position error is inside 3 sigma per axis at 99 % of the epochs."""
    _, truth, ests = outage_runs["none"]
    mission_ids = simulate(_outage_scenario(), "sgps", 31)[0].gnss.sv_id
    changes = np.flatnonzero(np.any(mission_ids[1:] != mission_ids[:-1], axis=1)) + 1
    assert changes.size >= 1
    for name, est in ests.items():
        r = run_errors(est, truth)
        near = np.zeros(r.time_s.size, bool)
        for k in changes:
            near |= np.abs(r.time_s - r.time_s[k]) <= 10.0
        z = np.abs(r.position_n_m[near]) / r.position_sigma_m[near]
        assert np.mean(z <= 3.0) >= 0.99, (name, z.max())


# ------------------------------------------------------------------ outliers
GAUSSIAN_GRAPH = dataclasses.replace(graph.GraphOptions(), gate_sigma=None)  # the paper's: no screen


def test_robust_noise_and_gating_hold_the_outlier_free_error():
    """dgps, seed 31, 200 s (300 s until 2026-12-16, shortened for the suite's time), 5 % of the
    rover pseudoranges with an extra N(0, 30 m) error (over 30 outliers). With default options (the EKF's 5-sigma gate, the graph's 5-sigma screen) every
    estimator stays within 2x of its outlier-free RMS position error (measured: EKF 1.62 / 1.54 m,
    batch 0.94 / 0.90, iSAM2 1.76 / 1.54); the Gaussian batch of the paper (no screen) is hurt more
    than the default one (3.81 m, so the outliers matter here)."""
    scen = load_scenario(U2).truncated(200.0)
    clean, truth0, _ = simulate(scen, "dgps", 31)
    dirty, truth1, _ = simulate(_with_gps(scen, pseudorange_outlier_probability=0.05), "dgps", 31)
    assert np.count_nonzero(truth1.gnss_outlier_m) > 30
    ests = {}
    for label, m in (("dirty", dirty), ("clean", clean)):
        e = ekf.run(m)  # the EKF once per mission: the answer and the batch's initial estimate
        ests[label] = {"ekf": e, "batch": graph.batch(m, init=e), "isam2": graph.isam2(m)[0]}
    for name in ("ekf", "batch", "isam2"):
        assert _rms_m(ests["dirty"][name], truth1) <= 2.0 * _rms_m(ests["clean"][name], truth0), name
    gaussian = graph.batch(dirty, GAUSSIAN_GRAPH, init=ests["dirty"]["ekf"])
    assert _rms_m(gaussian, truth1) > _rms_m(ests["dirty"]["batch"], truth1)


GROSS = ["pseudorange +1e6 m", "satellite position sign-flipped", "baro +5,000 m"]


@pytest.fixture(scope="module")
def gross_runs():
    """sgps, seed 41, 200 s: the clean run and one corrupt record at epoch 100 per case, every
    estimator with default options."""
    scen = load_scenario(U2).truncated(200.0)
    mission, truth, _ = simulate(scen, "sgps", 41)

    def run(m):
        e = ekf.run(m)
        return {"ekf": e, "batch": graph.batch(m, init=e), "isam2": graph.isam2(m)[0]}

    from benchmarks.probe_gross_errors import corrupt  # the probe's cases, one record each

    return truth, run(mission), {kind: run(corrupt(mission, kind, 100)) for kind in GROSS}


@pytest.mark.xdist_group("faults-gross")  # shares the module fixture gross_runs
@pytest.mark.parametrize("kind", GROSS)
def test_one_gross_error_leaves_the_default_estimate_as_clean_and_is_flagged(gross_runs, kind):
    """Issue 21's acceptance: with default options one corrupt record leaves every estimator's
    RMS position error within 2x of the clean run's (seed 41; without the gate the same records
    gave kilometres to thousands of kilometres, measured 2026-12-16), and the Estimate counts
    the rejection (the clean run rejects nothing)."""
    truth, clean, dirty = gross_runs
    for name, est in dirty[kind].items():
        assert clean[name].rejected_measurements == 0, name
        assert _rms_m(est, truth) <= 2.0 * _rms_m(clean[name], truth), (name, kind)
        assert est.rejected_measurements >= 1, (name, kind)


@pytest.mark.xdist_group("faults-gross")
def test_the_ekf_and_the_smoother_report_the_same_chi_square(gross_runs):
    """The truth-free consistency figure: the EKF's sum of squared standardized innovations equals
    the smoother's minimum cost (the prediction-error decomposition of a linear Gaussian model;
    here within 2 %, the models' nonlinearity) over the same degrees of freedom."""
    _, clean, _ = gross_runs
    e, b = clean["ekf"], clean["batch"]
    assert e.chi2_dof == b.chi2_dof > 0
    assert abs(e.chi2_per_dof - b.chi2_per_dof) <= 0.02 * e.chi2_per_dof
    assert clean["isam2"].chi2_dof == b.chi2_dof


def _sar_gross_scenario():
    """The SAR screen tests' mission: the U-2's first 200 s with one collection on leg 1, 110-170 s
    at 10 Hz (abeam of the target at about 150 s; a CHOICE for the suite's time: the default
    scenario's first collection starts at 375 s)."""
    scen = load_scenario(U2)
    look = dataclasses.replace(scen.sar.looks[0], time_s=110.0, count=601, interval_s=0.1)
    return dataclasses.replace(scen, sar=dataclasses.replace(scen.sar, looks=(look,))).truncated(200.0)


def _target_error_m(est, truth):
    return float(np.linalg.norm(run_errors(est, truth).target_n_m[-1]))


def _screened_estimates(m):
    """The EKF, the batch and iSAM2 online of ``m`` (the fixed-lag smoother screens in the same
    builder step as iSAM2; left out for the suite's time)."""
    e = ekf.run(m)
    return {"ekf": e, "batch": graph.batch(m, init=e), "isam2": graph.isam2(m, smoothed=False)[0]}


def _check_one_gross_sar_sample_rejected(mission, truth):
    """Clean: nothing rejected; each SAR case of ``probe_gross_errors`` on the sample at 140 s:
    every estimator rejects exactly it, and its final target error stays within 1.2x of the clean
    run's plus 0.3 m (the one sample's own information). Returns the dirty missions' estimates."""
    from benchmarks.probe_gross_errors import SAR_CASES, corrupt

    clean = _screened_estimates(mission)
    for name, est in clean.items():
        assert est.rejected_measurements == 0, name
    out = {}
    for kind in SAR_CASES:
        dirty_mission = corrupt(mission, kind, 140)
        out[kind] = dirty_mission, _screened_estimates(dirty_mission)
        for name, est in out[kind][1].items():
            assert est.rejected_measurements == 1 and est.rejected_by_kind == "sar 1", (name, kind, est.rejected_by_kind)
            limit = 1.2 * _target_error_m(clean[name], truth) + 0.3
            assert _target_error_m(est, truth) <= limit, (name, kind, _target_error_m(est, truth), limit)
    return out


def test_one_gross_sar_sample_is_screened_by_the_ekf_and_the_graph():
    """dgps, seed 43, the mission of ``_sar_gross_scenario`` (601 SAR samples): one sample with its
    range +1 km, or its range rate +50 m/s. With default options the EKF, the batch and iSAM2 online
    each reject it (``_check_one_gross_sar_sample_rejected``). The sample matters: the graph without
    the screen (the paper's Gaussian model) fits it with chi2/dof above 100 (clean 0.89) and a target
    farther off than the screened batch's (measured: 4.95 and 11.2 m against 4.69 m on this
    straight-leg collection; on a 700 s default mission before the screen, the default batch's
    target was 35 m and 106 m off, against 2.6 m clean)."""
    mission, truth, _ = simulate(_sar_gross_scenario(), "dgps", 43)
    assert mission.sar.time_s.size == 601
    for kind, (dirty_mission, dirty) in _check_one_gross_sar_sample_rejected(mission, truth).items():
        gaussian = graph.batch(dirty_mission, GAUSSIAN_GRAPH, init=dirty["ekf"])
        assert gaussian.rejected_measurements == 0 and gaussian.chi2_per_dof > 100.0, (kind, gaussian.chi2_per_dof)
        assert _target_error_m(gaussian, truth) > _target_error_m(dirty["batch"], truth), kind


def test_one_gross_sar_sample_in_a_2_hz_collection_is_screened_against_the_prediction():
    """dgps, seed 43, the mission of ``_sar_gross_scenario`` thinned to 2 Hz (121 samples: blocks of
    two between keyframes, too few for the block test's median): one sample with its range +1 km, or
    its range rate +50 m/s. The test against the prediction (``SarRows._sar_predicted_sigma``) makes
    the batch and iSAM2 online reject it, as the EKF's gate does
    (``_check_one_gross_sar_sample_rejected``). Without that test the graph took such a sample
    (sgps, 600 s, 2 Hz: iSAM2's aircraft 3,081 m RMS, benchmarks.probe_gross_errors)."""
    mission, truth, _ = simulate(_sar_gross_scenario().sar_thinned(5), "dgps", 43)
    assert mission.sar.time_s.size == 121
    _check_one_gross_sar_sample_rejected(mission, truth)


def _recorded_watches(monkeypatch):
    """The online estimators' module and a list that gets every ``ImuWatch`` made from now on
    (the builder module's class wrapped for the test)."""
    import importlib

    online = importlib.import_module("fgsar.estimators.graph.online")
    builder = importlib.import_module("fgsar.estimators.graph.builder")
    watches = []

    class Recorded(builder.ImuWatch):
        def __init__(self, *args):
            super().__init__(*args)
            watches.append(self)

    monkeypatch.setattr(builder, "ImuWatch", Recorded)
    return online, watches


def _with_accel_burst(mission, t_s, per_increment_mps, count):
    """``mission`` with ``count`` accelerometer-x increments from ``t_s`` on raised by
    ``per_increment_mps`` each (a copy; the rest shared)."""
    faulty = dataclasses.replace(mission, imu=dataclasses.replace(mission.imu, dv_b_mps=mission.imu.dv_b_mps.copy()))
    i = int(np.searchsorted(mission.imu.time_s, t_s))
    faulty.imu.dv_b_mps[i : i + count, 0] += per_increment_mps
    return faulty


def test_one_faulty_imu_increment_does_not_cascade():
    """sgps, seed 43, the mission of ``_sar_gross_scenario``, a 5 m/s accelerometer step from 140 s
    (in the collection) two ways. Ten increments +0.5 m/s (5 g for 100 ms): since 2026-12-24 the
    spike repair finds such a burst by its edges (``imu_spikes._bursts``) and every estimator
    integrates the repaired stream: EKF and batch within 1 cm of clean in aircraft RMS and target
    (measured at most 1.4 mm). Twenty increments +0.25 m/s (2.5 g for 200 ms, under the repair's 4 g floor)
    reach the screens behind it. Before (43e47cc) the EKF's gate excluded the pseudoranges that
    would have corrected the pulled prediction, epoch after epoch (a +5 m/s increment: aircraft
    88.6 m RMS, 489 rows rejected), and the batch, started from it, was 44.6 m RMS with its target
    27.6 m off (clean 2.5 m and 5.2 m). Now the EKF's GNSS updates exclude only a minority of rows
    and otherwise widen the prediction's covariance: aircraft within 2x of clean (a no-cascade
    bound set after the measurement: 5.07 against 3.03 m, 1.67x, its target 13.8 against 5.2 m, its
    baro test confirming two false jumps under the pulled prediction; the burst of ten gave 3.82 m
    before its repair); and the batch leaves the interval out (its factor and its SAR samples) and
    solves again: aircraft and target within 1.2x of clean plus 0.3 / 0.5 m (measured 2.43 / 5.04 m
    against 2.47 / 5.20 m)."""
    mission, truth, _ = simulate(_sar_gross_scenario(), "sgps", 43)

    def rms(est):
        return float(np.sqrt(np.mean(np.sum(run_errors(est, truth).position_n_m ** 2, axis=1))))

    out = {}
    for name, m in (("clean", mission), ("edged", _with_accel_burst(mission, 140.0, 0.5, 10)),
                    ("faulty", _with_accel_burst(mission, 140.0, 0.25, 20))):
        e = ekf.run(m)
        out[name] = (e, graph.batch(m, init=e))
    for est in out["clean"]:
        assert est.rejected_measurements == 0
    for clean, est in zip(out["clean"], out["edged"]):
        assert est.rejected_by_kind == "imu samples repaired 10", est.rejected_by_kind
        assert abs(rms(est) - rms(clean)) <= 0.01, (rms(est), rms(clean))
        assert abs(_target_error_m(est, truth) - _target_error_m(clean, truth)) <= 0.01
    (e0, b0), (e1, b1) = out["clean"], out["faulty"]
    assert rms(e1) <= 2.0 * rms(e0), (rms(e1), rms(e0))
    assert b1.rejected_measurements >= 1 and b1.rejected_by_kind.startswith("imu 1"), b1.rejected_by_kind
    assert rms(b1) <= 1.2 * rms(b0) + 0.3, (rms(b1), rms(b0))
    assert _target_error_m(b1, truth) <= 1.2 * _target_error_m(b0, truth) + 0.5, (
        _target_error_m(b1, truth), _target_error_m(b0, truth))


def test_an_imu_burst_is_found_online_and_its_intervals_repaired(monkeypatch):
    """sgps, seed 43, the mission and the burst under the spike repair's floors of the test above
    (twenty accelerometer increments +0.25 m/s from 140 s, in the SAR collection; until the
    repair found bursts by their edges, ten of +0.5 m/s), for the online estimators: iSAM2 (online and smoothed)
    and the fixed-lag smoother, on one builder (``isam2_and_fixed_lag``). The IMU watch
    (``imu_watch``: dead reckoning from the online estimate against time-differenced
    pseudoranges) finds the burst within seconds and the builder makes the flagged intervals'
    factors again with the accelerometers' noise scaled, which the trackers swap into their
    solvers, and leaves out those intervals' SAR samples (placed through the faulty increments):
    aircraft within 1.2x of clean plus 0.3 m, target within 1.1x plus 0.3 m (measured 2026-12-24
    with the twenty: online 3.27 against 3.04 m, target 5.17 against 5.20 m; smoothed 2.45
    against 2.47 m; the ten gave 3.30 / 5.10 / 2.45 m). Without the watch the online estimators
    took the burst into the trajectory (22.3 m RMS, target 87 m), which the last assertion checks
    is still so, so the screen is what holds it."""
    online, watches = _recorded_watches(monkeypatch)
    mission, truth, _ = simulate(_sar_gross_scenario(), "sgps", 43)
    faulty = _with_accel_burst(mission, 140.0, 0.25, 20)
    k_burst = int(np.searchsorted(mission.gnss.time_s, 140.0))  # the keyframe at the burst's start

    def rms(est):
        return float(np.sqrt(np.mean(np.sum(run_errors(est, truth).position_n_m ** 2, axis=1))))

    clean = online.isam2_and_fixed_lag(mission, graph.GraphOptions())
    bad = online.isam2_and_fixed_lag(faulty, graph.GraphOptions())
    for name, c, f in zip(("isam2", "isam2 smoothed", "fixed-lag"), clean, bad):
        assert c.rejected_by_kind == "", (name, c.rejected_by_kind)
        assert f.rejected_by_kind.startswith("imu ") and ", sar " in f.rejected_by_kind, (name, f.rejected_by_kind)
        assert rms(f) <= 1.2 * rms(c) + 0.3, (name, rms(f), rms(c))
        assert _target_error_m(f, truth) <= 1.1 * _target_error_m(c, truth) + 0.3, (
            name, _target_error_m(f, truth), _target_error_m(c, truth))
    # one failure, found within 5 s, its intervals (k: keyframes k-1 to k) around the burst's
    # (its samples from the keyframe at 140 s on: interval k_burst + 1, or k_burst for the first)
    assert len(watches) == 2 and watches[0].repairs == [] and len(watches[1].repairs) == 1, [w.repairs for w in watches]
    found, flagged, _ = watches[1].repairs[0]
    assert k_burst < found <= k_burst + 5, (found, k_burst)
    assert set(flagged) & {k_burst, k_burst + 1} and all(k_burst - 1 <= f <= k_burst + 3 for f in flagged), (flagged, k_burst)
    off = online.isam2_and_fixed_lag(faulty, graph.GraphOptions(imu_watch_span_s=None), smoothed=False)
    assert rms(off[0]) > 3.0 * rms(clean[0]), (rms(off[0]), rms(clean[0]))


def test_a_gyro_burst_under_the_floors_is_escalated_to_the_gyros(monkeypatch):
    """sgps, seed 43, the mission of ``_sar_gross_scenario``: ten gyro-x increments +0.008 rad from
    100 s (0.8 rad/s for 100 ms, under the spike repair's 1 rad/s floor: a 4.6 deg roll step). The
    IMU watch finds it (at 105 s, intervals 101-103) and repairs it with the accelerometers' noise
    scaled, which does not free the rotation; it fails again within a span, and the escalation
    makes the same intervals again with the gyros' noise scaled too. iSAM2 online (the pair):
    aircraft RMS at most 0.1 of its RMS without the escalation and target within 2x of clean plus
    1 m (measured 2026-12-24: 8.36 m against 262 m, clean 3.04 m, the 13 s before the escalation
    dominating a 200 s mission's RMS; target 7.3 against 783 m, clean 5.2 m). Without the
    escalation the watch failed on at every re-anchor (five repairs), which the last assertions
    check is still so, so the escalation is what holds it (``probe_imu_watch_gyro``: 1.0-4.5 m
    against 22-3,370 m on 600 s missions)."""
    import importlib

    watch = importlib.import_module("fgsar.estimators.graph.imu_watch")
    online, watches = _recorded_watches(monkeypatch)
    mission, truth, _ = simulate(_sar_gross_scenario(), "sgps", 43)
    faulty = dataclasses.replace(mission, imu=dataclasses.replace(mission.imu, dtheta_b_rad=mission.imu.dtheta_b_rad.copy()))
    i = int(np.searchsorted(mission.imu.time_s, 100.0))
    faulty.imu.dtheta_b_rad[i : i + 10, 0] += 0.008

    def rms(est):
        return float(np.sqrt(np.mean(np.sum(run_errors(est, truth).position_n_m ** 2, axis=1))))

    clean = online.isam2_and_fixed_lag(mission, graph.GraphOptions(), smoothed=False)[0]
    on = online.isam2_and_fixed_lag(faulty, graph.GraphOptions(), smoothed=False)[0]
    w_on = watches[-1]
    # a fixed-lag smoother with a 10 s window: the escalated intervals (101-103 s, at 113 s) have
    # left it, their information is its marginal's and there is nothing to swap (this raised
    # "no factor ... in the window" before)
    lagged = graph.fixed_lag(faulty, graph.GraphOptions(lag_s=10.0, lag_marginalize_every_s=0.0))
    assert lagged.rejected_by_kind.startswith("imu ") and np.all(np.isfinite(lagged.position_e_m))
    monkeypatch.setattr(watch, "IMU_WATCH_ESCALATE", False)
    off = online.isam2_and_fixed_lag(faulty, graph.GraphOptions(), smoothed=False)[0]
    w_off = watches[-1]
    k100 = int(np.searchsorted(mission.gnss.time_s, 100.0))
    assert len(w_on.repairs) == 2 and w_on.escalated == [w_on.repairs[1][0]], (w_on.repairs, w_on.escalated)
    assert w_on.repairs[0][1] == w_on.repairs[1][1] and k100 + 1 in w_on.repairs[0][1], w_on.repairs  # 100-101 s
    assert rms(on) <= 0.1 * rms(off), (rms(on), rms(off))
    assert _target_error_m(on, truth) <= 2.0 * _target_error_m(clean, truth) + 1.0, (
        _target_error_m(on, truth), _target_error_m(clean, truth))
    assert w_off.escalated == [] and len(w_off.repairs) >= 3 and rms(off) > 10.0 * rms(clean), (w_off.repairs, rms(off))


def test_imu_spikes_are_repaired_and_manoeuvres_are_not():
    """``imu_spikes.repaired`` on a 100 Hz stream with LN-93-class noise (seed 5): a 9 g step
    (0 to 9 g in one sample: the median follows a step, and no jump back makes it a burst), a
    50 g/s ramp and the noise are left as they are; single spikes (at the first and last samples too, where the window is truncated), two
    adjacent ones and a gyro spike are repaired to within 10 noise sigmas; bursts of 5 and 30
    equal samples, which move the median with them, are found by their edges and repaired as
    well; a burst under the floors (2 g for 20 samples) is left to the estimators' screens (the
    documented limit); ``start`` tests only from there."""
    from fgsar.models import imu_spikes

    mission, _, _ = simulate(load_scenario(U2).truncated(10.0), "sgps", 5)
    spec = mission.spec
    rng = np.random.default_rng(5)
    n, dt = 2000, 0.01
    t = np.arange(n + 1) * dt
    f = np.zeros((n, 3))
    f[:, 2] = -9.80665
    f[500:, 0] = 9.0 * 9.80665  # the step
    f[1000:1200, 1] = np.minimum(np.arange(200), 20) * 50.0 * 9.80665 * dt  # 50 g/s for 0.2 s, then held
    sigma_f = spec.accel_vrw_mps_per_rts / np.sqrt(dt)
    dv = (f + sigma_f * rng.standard_normal((n, 3))) * dt
    dth = (0.05 + spec.gyro_arw_rad_per_rts / np.sqrt(dt) * rng.standard_normal((n, 3))) * dt
    a, b, mask = imu_spikes.repaired(t, dth, dv, spec)
    assert not mask.any() and a is dth and b is dv
    bad_dv, bad_dth = dv.copy(), dth.copy()
    for i in (0, 300, 301, 700, n - 1):
        bad_dv[i, 0] += 1.0  # +100 m/s^2 for 10 ms
    bad_dv[1500:1505, 2] += 1.0  # a burst of five
    bad_dth[1600:1630, 0] -= 0.05  # a gyro burst of thirty, -5 rad/s
    bad_dv[1800:1820, 1] += 2.0 * 9.80665 * dt  # 2 g for 0.2 s: under the 4 g floor
    bad_dth[800, 1] += 0.02  # +2 rad/s for 10 ms
    a, b, mask = imu_spikes.repaired(t, bad_dth, bad_dv, spec)
    bursts = list(range(1500, 1505)) + list(range(1600, 1630))
    assert np.flatnonzero(mask).tolist() == sorted([0, 300, 301, 700, 800, n - 1] + bursts)
    ok = np.ones(n, bool)
    ok[1800:1820] = False
    np.testing.assert_allclose(b[ok], dv[ok], rtol=0, atol=10 * sigma_f * dt)
    np.testing.assert_allclose(a, dth, rtol=0, atol=1e-5)
    assert np.all(b[1800:1820] == bad_dv[1800:1820])
    assert bad_dv[0, 0] != dv[0, 0] and a is not bad_dth
    _, _, mask = imu_spikes.repaired(t, bad_dth, bad_dv, spec, start=701)
    assert np.flatnonzero(mask).tolist() == [800] + bursts + [n - 1]


def test_one_imu_spike_is_repaired_by_every_estimator():
    """sgps, seed 43, the mission of ``_sar_gross_scenario``: one accelerometer increment +1 m/s
    (100 m/s^2 over its 10 ms) at 140 s, in the collection, and one gyro increment +0.02 rad
    (2 rad/s) at 160 s, and a gyro burst (ten increments +0.015 rad, 1.5 rad/s for 100 ms, an
    8.6 deg attitude step) at 175.2 s. Before the spike repair (b0498f0) no estimator's screen saw
    the +1 m/s (U-2, 700 s: targets 118-159 m off); before the burst repair (3f77d43) such a gyro
    burst put iSAM2 online 98-329 m off and the cpgps EKF 49-55 m (``probe_imu_bursts``, U-2 600
    s). Now the EKF, the batch, iSAM2 online and the fixed-lag smoother each repair all three and
    stay at their clean answers: aircraft RMS and target within 1 cm of clean (measured: within 0.1 mm)."""
    mission, truth, _ = simulate(_sar_gross_scenario(), "sgps", 43)
    imu = mission.imu
    spiked = dataclasses.replace(mission, imu=dataclasses.replace(imu, dv_b_mps=imu.dv_b_mps.copy(),
                                                                  dtheta_b_rad=imu.dtheta_b_rad.copy()))
    spiked.imu.dv_b_mps[int(np.searchsorted(imu.time_s, 140.0)) + 37, 0] += 1.0
    spiked.imu.dtheta_b_rad[int(np.searchsorted(imu.time_s, 160.0)) + 61, 2] += 0.02
    i = int(np.searchsorted(imu.time_s, 175.0)) + 20
    spiked.imu.dtheta_b_rad[i : i + 10, 0] += 0.015  # a gyro burst, 1.5 rad/s for 100 ms

    def rms(est):
        return float(np.sqrt(np.mean(np.sum(run_errors(est, truth).position_n_m ** 2, axis=1))))

    out = {}
    for m in (mission, spiked):
        e = ekf.run(m)
        out[m is spiked] = {"ekf": e, "batch": graph.batch(m, init=e), "isam2": graph.isam2(m, smoothed=False)[0],
                            "fixed-lag": graph.fixed_lag(m)}
    for name, est in out[True].items():
        clean = out[False][name]
        assert clean.rejected_by_kind == "" and est.rejected_by_kind == "imu samples repaired 12", (
            name, clean.rejected_by_kind, est.rejected_by_kind)
        assert abs(rms(est) - rms(clean)) <= 0.01, (name, rms(est), rms(clean))
        assert abs(_target_error_m(est, truth) - _target_error_m(clean, truth)) <= 0.01, name


def test_the_imu_screen_ends_when_its_verdict_repeats(monkeypatch):
    """The batch solves at most ``MAX_IMU_FAULTS + 1`` times whatever the screen says: a screen that
    names the same interval every time (it once did, on a mission with a 1 ms receiver clock jump:
    an interval left out for its accelerometers still failed in its rotation rows, and the batch
    solved on for ever) stops there. And the screen does not name an interval already left out:
    with a gate every interval fails, it names the worst clean interval, and with that one marked
    left out, another (sgps, seed 43, 60 s)."""
    import importlib

    import gtsam

    batch_mod = importlib.import_module("fgsar.estimators.graph.batch")
    mission, _, _ = simulate(load_scenario(U2).truncated(60.0), "sgps", 43)
    mg = graph.build(mission, ekf.run(mission))
    opt = graph.GraphOptions()
    values, _, _ = batch_mod._relinearizing_gauss_newton(mg, opt, gtsam.Ordering.ColamdNonlinearFactorGraph(mg.graph))
    assert batch_mod._imu_fault(mg, values, opt) is None  # the clean mission at the default gate
    with monkeypatch.context() as mp:  # a gate every interval fails: the screen names the worst
        mp.setattr(batch_mod, "gate_thresholds", lambda gate_sigma, rows: np.full(rows + 1, 1e-300))
        worst = batch_mod._imu_fault(mg, values, opt)[0]
        mg.builder.imu_fault_scale[worst] = (1.0, batch_mod.IMU_FAULT_SCALE)
        assert batch_mod._imu_fault(mg, values, opt)[0] != worst

    calls = []

    def same_interval(mg, values, options):
        calls.append(1)
        if len(calls) > 2 * batch_mod.MAX_IMU_FAULTS:
            raise AssertionError("the batch did not stop")
        return 10, (1.0, batch_mod.IMU_FAULT_SCALE)

    monkeypatch.setattr(batch_mod, "_imu_fault", same_interval)
    est = graph.batch(mission, graph.GraphOptions(imu_fault_candidates=1))
    assert len(calls) <= batch_mod.MAX_IMU_FAULTS + 1 and est.rejected_by_kind.startswith("imu 1"), (len(calls), est.rejected_by_kind)
    # with the default five candidates the interval left out is the best of the five largest, a
    # new one each time (those left out are not candidates again): the batch still stops
    calls.clear()
    est = graph.batch(mission)
    assert len(calls) <= batch_mod.MAX_IMU_FAULTS + 1, len(calls)
    assert est.rejected_by_kind.startswith(f"imu {batch_mod.MAX_IMU_FAULTS}"), est.rejected_by_kind


def _against_clean(fault):
    """sgps, seed 43, the mission of ``_sar_gross_scenario``, clean and with ``fault(mission)``
    applied (in place, to a copy): the EKF, the batch and iSAM2 online on both; returns {name:
    (faulty RMS, clean RMS, the faulty run's ``rejected_by_kind``)} (m, 3-D position). The clean
    runs must reject nothing."""
    mission, truth, _ = simulate(_sar_gross_scenario(), "sgps", 43)
    faulty = copy.deepcopy(mission)
    fault(faulty)

    def rms(est):
        return float(np.sqrt(np.mean(np.sum(run_errors(est, truth).position_n_m ** 2, axis=1))))

    out = {}
    for m in (mission, faulty):
        e = ekf.run(m)
        ests = {"ekf": e, "batch": graph.batch(m, init=e), "isam2": graph.isam2(m, smoothed=False)[0]}
        if m is mission:
            assert all(est.rejected_by_kind == "" for est in ests.values())
            clean = {name: rms(est) for name, est in ests.items()}
    for name, est in ests.items():
        out[name] = (rms(est), clean[name], est.rejected_by_kind)
    return out


def test_a_receiver_clock_jump_is_repaired_by_every_estimator():
    """sgps, seed 43, the mission of ``_sar_gross_scenario``: the receiver clock jumps by 1 ms
    (every pseudorange +299,792.458 m from 100 s on; receivers step their clocks by whole
    milliseconds). The EKF, the batch and iSAM2 online each find the one jump and let the clock
    take it: aircraft within 1.1x of the clean run's RMS plus 0.2 m. Before, the EKF's gate
    excluded the epochs' rows and the graph's clock factor held the clock (sgps, 700 s: EKF 213 m
    RMS, batch 775 m, iSAM2 659 m; benchmarks/dev_fault_cascade.py)."""

    def jump(m):
        g = m.gnss
        g.rover.pseudorange_m[(g.time_s >= 100.0)[:, None] & (g.sv_id > 0)] += 299_792.458

    for name, (faulty, clean, kinds) in _against_clean(jump).items():
        assert kinds == "clock jumps repaired 1", (name, kinds)
        assert faulty <= 1.1 * clean + 0.2, (name, faulty, clean)


def test_a_range_error_step_on_one_satellite_is_let_through_by_every_estimator():
    """sgps, seed 43, the mission of ``_sar_gross_scenario``: one satellite's pseudoranges +10 m
    from 100 s on (a satellite clock jump, a tracking fault), under the code screen's and the
    EKF gate's reach. The EKF, the batch and iSAM2 online each hold the first stepped measurement
    out and, the step confirmed at the next epoch, let that satellite's range error take it
    ("gnss 1, range-error jumps 1"): aircraft within 1.2x of the clean RMS plus 0.3 m (measured
    2.84 / 2.17 / 2.85 m against 3.03 / 2.47 / 3.04 m). Without the graph's test
    (``RANGE_JUMP_MARGIN`` 1e9) nothing is rejected and the range-error chain holds the step:
    batch 4.45 m RMS, iSAM2 6.24 m (+30 m on a 600 s mission: 17 / 19 m). A one-epoch outlier is
    not a step: ``test_robust_noise_and_gating_hold_the_outlier_free_error`` (a jump let through
    at once cut the range-error chain on every outlier there: batch 2.6 m against 0.9 m)."""

    def step(m):
        g = m.gnss
        g.rover.pseudorange_m[(g.sv_id == g.sv_id[100, 0]) & (g.time_s[:, None] >= 100.0)] += 10.0

    for name, (faulty, clean, kinds) in _against_clean(step).items():
        assert kinds == "gnss 1, range-error jumps 1", (name, kinds)
        assert faulty <= 1.2 * clean + 0.3, (name, faulty, clean)


def _code_step_case(receiver):
    """The code-step tests' case: ``_sar_gross_scenario``'s mission (seed 43), the same with the
    first satellite in view at 100 s +8 m from then on, and an RMS of an Estimate against the truth."""
    mission, truth, _ = simulate(_sar_gross_scenario(), receiver, 43)
    faulty = copy.deepcopy(mission)
    g = faulty.gnss
    g.rover.pseudorange_m[(g.sv_id == g.sv_id[100, 0]) & (g.time_s[:, None] >= 100.0)] += 8.0
    return mission, faulty, lambda est: _rms_m(est, truth)


def test_a_code_step_under_the_jump_tests_reach_is_found_by_its_level():
    """dgps, seed 43, the mission of ``_sar_gross_scenario``: one satellite's pseudoranges +8 m from
    100 s on, under the one-epoch jump test's 8.3 m (5 sqrt(2) white code sigmas) and the code
    screen's. With neither level test the batch takes the step into the trajectory (measured
    7.65 m RMS against 0.60 m clean). The batch's code level screen (``code_level_screen``, dgps's
    default) finds it at the solution, ten epochs against ten, and gives it to the satellite's
    range error ("code steps by level 1"; measured 1.09 m); the level test while the graph is
    built (``range_level_test``, off by default) finds it from five epochs against five (measured
    1.12 m). Each within 1.25 times clean plus 0.5 m; on the clean mission the screen finds
    nothing."""
    from fgsar.estimators.graph.options import GraphOptions

    mission, faulty, rms = _code_step_case("dgps")
    clean = graph.batch(mission)
    assert clean.rejected_by_kind == ""
    without = graph.batch(faulty, GraphOptions(range_level_test=False, code_level_screen=False))
    assert rms(without) > 5.0 * rms(clean)
    for opt, kind in ((GraphOptions(), "code steps by level 1"),
                      (GraphOptions(range_level_test=True, code_level_screen=False), "range-error jumps by level 1")):
        found = graph.batch(faulty, opt)
        assert kind in found.rejected_by_kind, (kind, found.rejected_by_kind)
        assert rms(found) <= 1.25 * rms(clean) + 0.5, (kind, rms(found))


def test_a_cpgps_code_step_is_found_by_the_screen_and_its_code_left_out():
    """cpgps, the same mission and step (+8 m, one satellite, from 100 s): the double differences'
    code has no jump test, and the batch takes the step (measured 3.70 m RMS against 0.24 m clean).
    Without the code level screen (``code_level_screen=False``) it stays; with it (cpgps's default
    since ``probe_code_levels_cpgps``) the step is found at the solution and the satellite's code
    rows are left out from its onset, the carrier kept ("code steps by level 1"; measured 0.28 m):
    within 1.25 times the clean figure plus 0.2 m."""
    from fgsar.estimators.graph.options import GraphOptions

    mission, faulty, rms = _code_step_case("cpgps")
    clean = graph.batch(mission)
    assert clean.rejected_by_kind == ""
    assert rms(graph.batch(faulty, GraphOptions(code_level_screen=False))) > 5.0 * rms(clean)
    found = graph.batch(faulty)
    assert "code steps by level 1" in found.rejected_by_kind
    assert rms(found) <= 1.25 * rms(clean) + 0.2


def test_the_level_scan_finds_a_step_at_its_onset_and_nothing_in_white_noise():
    """``code_levels.level_scan`` (10 values against 10): 200 series of 300 unit-variance white
    values (seed 7) have no statistic past 5 (measured largest 4.07); a step of 3 (6.7 of the
    difference's sigmas) from value 150 on is found at 150 (within one value) with its size within
    1.0, 2.2 of its sigmas (measured 8.0 sigmas, at 150, 3.58); a segment start at 150 leaves
    no window across it (the step unseen, statistic under 5); values missing are skipped up to a
    window's count, and more end the segment."""
    from fgsar.estimators.graph.code_levels import level_scan

    rng = np.random.default_rng(7)
    var, no_cut = np.ones(300), np.zeros(300, bool)
    largest = max(level_scan(rng.standard_normal(300), var, no_cut, 10)[0] for _ in range(200))
    assert largest < 5.0
    x = rng.standard_normal(300)
    x[150:] += 3.0
    stat, onset, size = level_scan(x, var, no_cut, 10)
    assert stat > 5.0 and abs(onset - 150) <= 1 and abs(size - 3.0) <= 1.0
    cut = no_cut.copy()
    cut[150] = True
    assert level_scan(x, var, cut, 10)[0] < 5.0
    x[40:50] = np.nan  # up to a window's values missing are skipped inside a segment
    assert abs(level_scan(x, var, no_cut, 10)[1] - 150) <= 1
    held = x.copy()
    held[149:151] = np.nan  # the step's first epochs held out: found at the first value after them
    assert level_scan(held, var, no_cut, 10)[1] == 151
    gap = x.copy()
    gap[144:156] = np.nan  # more than a window's missing end the segment: no window across the step
    assert level_scan(gap, var, no_cut, 10)[0] < 5.0


def test_a_baro_step_is_let_into_the_baro_error_by_every_estimator():
    """sgps, seed 43, the mission of ``_sar_gross_scenario``: the baro +5 m from 100 s on (a
    data-bus or setting error), under the baro screen's reach (5 x its 10 m budget). The EKF, the
    batch and iSAM2 online each hold the first stepped sample out and, the step confirmed at the
    next epoch, let the baro error take it ("baro 1, baro jumps 1"): aircraft within 1.1x of the
    clean RMS plus 0.1 m (measured 3.07 / 2.51 / 3.08 m against 3.03 / 2.47 / 3.04 m). Without
    the graph's test (``BARO_JUMP_MARGIN`` 1e9) the baro's Gauss-Markov chain holds the step:
    batch 3.17 m RMS, iSAM2 4.04 m (+20 m, sgps, 600 s: EKF 6.4, batch 6.7, iSAM2 8.3 m)."""

    def step(m):
        m.baro.altitude_m[m.baro.time_s >= 100.0] += 5.0

    for name, (faulty, clean, kinds) in _against_clean(step).items():
        assert kinds == "baro 1, baro jumps 1", (name, kinds)
        assert faulty <= 1.1 * clean + 0.1, (name, faulty, clean)


# ------------------------------------------------------------------ cycle slips
def test_cycle_slips_are_detected_and_the_fix_does_not_lock_onto_a_wrong_integer():
    """u2_racetrack_rtk, seed 32, 300 s, rover slips at 0.003 per second per satellite (one
    slip of one cycle here): the builder detects every true slip at its epoch and channel and
    restarts the ambiguity there; with fixing, at least 99 % of the fixed epochs have every
    integer right (the truth includes the slip). With detection off, the slip matters: fewer
    epochs are fixed right (measured: with the earlier atmosphere model the fix locked onto a
    wrong integer; with the baseline-scaled one the ratio test declines every fix)."""
    scen = _with_gps(load_scenario(SCENARIOS / "u2_racetrack_rtk.toml").truncated(300.0), cycle_slip_rate_per_s=0.003)
    mission, truth, _ = simulate(scen, "cpgps", 32)
    assert truth.gnss_cycle_slips.shape[0] >= 1
    init = ekf.run(mission)
    builder = graph.build(mission, init).builder
    detected = {(k, j) for k, j, _ in builder.slips}
    for k, sv, _jump in truth.gnss_cycle_slips:
        j = int(np.flatnonzero(mission.gnss.sv_id[k] == sv)[0])
        assert (int(k), j) in detected
    fix = dataclasses.replace(graph.GraphOptions(), fix_ambiguities=True)
    est = graph.batch(mission, fix, init=init)
    n_fixed, n_right = _correct(est, mission, truth)
    assert n_fixed > 0 and n_right >= 0.99 * n_fixed
    blind = graph.batch(mission, dataclasses.replace(fix, slip_threshold_m=None), init=init)
    _, n_right_blind = _correct(blind, mission, truth)
    assert n_right_blind < n_right


def test_an_imu_burst_is_not_taken_for_slips_on_every_channel():
    """A gyro burst under the spike repair's floors (ten increments +0.008 rad: a 4.6 deg roll
    step at 300 s) moves the INS-predicted antenna on every line of sight, so the slip test
    flagged most channels at every epoch and their ambiguities restarted: the carrier phase that
    would correct the fault was thrown away (cpgps EKF, seed 43: 35.3 m RMS against 0.58 m clean).
    The full-order EKF takes a recurring majority verdict for the prediction's error and restarts
    none (``EkfOptions.slip_majority_restarts_none``, ``benchmarks/probe_slip_majority_ekf.py``;
    deferred one epoch, ``probe_slip_step.py``): measured 0.606 m with cpgps's widening
    "added-coast" (0.593 with "scaled", ``probe_fault_inflation_cpgps.py``); bounded at
    1.5x clean plus 0.2 m, and the option off is checked to fail (over 10x clean)."""
    clean, truth, _ = simulate(_outage_scenario(), "cpgps", 43)
    burst = copy.deepcopy(clean)
    i = int(np.searchsorted(burst.imu.time_s, burst.gnss.time_s[300]))
    burst.imu.dtheta_b_rad[i : i + 10, 0] += 0.008
    base = _rms_m(ekf.run(clean), truth)
    assert _rms_m(ekf.run(burst), truth) <= 1.5 * base + 0.2
    assert _rms_m(ekf.run(burst, ekf.EkfOptions(slip_majority_restarts_none=False)), truth) > 10 * base


def test_true_slips_on_every_channel_at_once_are_restarted_one_epoch_later():
    """Slips on all four channels at 300 s (1, -2, 3 and 5 cycles, no gap in the record) are a
    majority verdict, like an IMU burst's; a slip is a step, so the next epoch's test is clean and
    the EKF restarts the four channels there (``EkfOptions.slip_majority_deferred``; that epoch's
    carrier rows left out). Seed 43, cpgps, 600 s: measured 0.588 m RMS (clean 0.578, the
    per-channel verdict 0.590), where restarting none left 1.47 m; bounded at 1.1x clean plus
    0.05 m, and restarting none is checked to stay above it."""
    from fgsar.estimators.ekf.filter import _Filter

    clean, truth, _ = simulate(_outage_scenario(), "cpgps", 43)
    slipped = copy.deepcopy(clean)
    for j, cycles in enumerate((1, -2, 3, 5)):
        slipped.gnss.rover.carrier_phase_m[300:, j] += cycles * slipped.spec.wavelength_m
    bound = 1.1 * _rms_m(ekf.run(clean), truth) + 0.05
    filt = _Filter([slipped], ekf.EkfOptions())
    assert _rms_m(filt.run()[0], truth) <= bound
    assert {(k, j) for k, j, _ in filt.slips if 295 <= k <= 305} == {(301, j) for j in range(4)}
    assert _rms_m(ekf.run(slipped, ekf.EkfOptions(slip_majority_deferred=False)), truth) > bound


def test_the_ekf_detects_cycle_slips_and_restarts_the_ambiguity():
    """The paper's cpgps receiver, seed 33, 300 s, slips at 0.002 per second per satellite (two
    here, of -2 and +10 cycles): the EKF's detector finds both at their epoch and channel, and its
    RMS position error stays within 1.2x of the slip-free run; with detection off it is more than
    1.5x (so the slips matter)."""
    scen = load_scenario(U2).truncated(300.0)
    clean, truth0, _ = simulate(scen, "cpgps", 33)
    slipped, truth1, _ = simulate(_with_gps(scen, cycle_slip_rate_per_s=0.002), "cpgps", 33)
    assert truth1.gnss_cycle_slips.shape[0] == 2
    from fgsar.estimators.ekf.filter import _Filter

    filt = _Filter([slipped], ekf.EkfOptions())
    est = filt.run()[0]
    found = {(k, j) for k, j, _ in filt.slips}
    for k, sv, _jump in truth1.gnss_cycle_slips:
        assert (int(k), int(np.flatnonzero(slipped.gnss.sv_id[k] == sv)[0])) in found
    base = _rms_m(ekf.run(clean), truth0)
    assert _rms_m(est, truth1) <= 1.2 * base
    assert _rms_m(ekf.run(slipped, ekf.EkfOptions(slip_threshold_m=None)), truth1) > 1.5 * base


def test_the_batch_can_leave_out_the_interval_that_explains_a_smeared_imu_fault():
    """A pitch burst under the spike floors (ten gyro-y increments +0.008 rad at 300 s; dgps, the
    gross-error mission: U-2 600 s, SAR thinned by 5, seed 43): the batch's solution spreads the
    fault, so the interval with the largest residual is not the faulty one, and leaving that one
    out (``imu_fault_candidates=1``, the default until 2026-12-25) let the next solve pass 4.8 m
    RMS off with position NEES 238. Leaving out in turn each of the five largest and keeping the
    one that explains most (5, every receiver's default since;
    ``benchmarks/probe_imu_candidates_by_receiver.py``): measured 0.93 m (clean 0.98 m). Bounds:
    with the default within 1.25 times clean plus 0.2 m; with 1 past 3 times clean."""
    from benchmarks.probe_imu_watch_gyro import _fault

    scen = load_scenario(U2).sar_thinned(5).truncated(600.0)
    clean, truth, _ = simulate(scen, "dgps", 43)
    burst = _fault(clean, "gyro", 1)
    base = _rms_m(graph.batch(clean), truth)
    assert _rms_m(graph.batch(burst), truth) <= 1.25 * base + 0.2
    assert _rms_m(graph.batch(burst, graph.GraphOptions(imu_fault_candidates=1)), truth) > 3.0 * base


def test_the_batch_finds_a_fault_it_spread_under_the_gate_by_its_likelihood_ratio():
    """A 2 m/s accelerometer step under the spike floors (ten x-increments +0.2 m/s at 300 s;
    sgps, the gross-error mission cut at 450 s, seed 43): the batch's solution spreads it, no
    interval's chi-square reaches the gate, and without the second screen the batch is 22.3 m RMS
    off (clean 1.70 m, measured). The second screen (``imu_fault_likelihood_ratio``, on by default
    since ``benchmarks/probe_imu_likelihood_ratio.py``): leaving the faulty interval out lowers the
    total error by far more than its rows explain: measured 1.77 m. Bounds: the default within 1.25
    times clean plus 0.2 m; off, past 5 times clean."""
    from benchmarks.probe_ekf_fault_inflation import _burst

    scen = load_scenario(U2).sar_thinned(5).truncated(450.0)
    clean, truth, _ = simulate(scen, "sgps", 43)
    burst = _burst(clean, 0.2)
    base = _rms_m(graph.batch(clean), truth)
    assert _rms_m(graph.batch(burst), truth) <= 1.25 * base + 0.2
    assert _rms_m(graph.batch(burst, graph.GraphOptions(imu_fault_likelihood_ratio=False)), truth) > 5.0 * base


def test_the_batch_takes_its_imu_screen_settings_by_receiver_or_as_given():
    """``imu_fault_candidates``, ``imu_fault_likelihood_ratio``, ``range_level_test`` and
    ``code_level_screen`` "by-receiver" (their defaults) read the per-receiver maps; a whole
    number >= 1 / a bool is taken as given; anything else is refused with the option's name."""
    import importlib

    from fgsar.estimators.graph.options import IMU_FAULT_CANDIDATES_BY_RECEIVER

    resolve = importlib.import_module("fgsar.estimators.graph.batch").imu_fault_candidates
    for rx, n in IMU_FAULT_CANDIDATES_BY_RECEIVER.items():
        assert resolve(graph.GraphOptions(), rx) == n
    assert resolve(graph.GraphOptions(imu_fault_candidates=5), "cpgps") == 5
    for bad in (0, 2.5, "five", True):
        with pytest.raises(FgsarError, match="imu_fault_candidates must be"):
            resolve(graph.GraphOptions(imu_fault_candidates=bad), "sgps")
    from fgsar.estimators.graph.options import IMU_LIKELIHOOD_RATIO_BY_RECEIVER

    second = importlib.import_module("fgsar.estimators.graph.batch").imu_fault_likelihood_ratio
    for rx, on in IMU_LIKELIHOOD_RATIO_BY_RECEIVER.items():
        assert second(graph.GraphOptions(), rx) is on
    assert second(graph.GraphOptions(imu_fault_likelihood_ratio=True), "sgps") is True
    for bad in (1, "yes", None):
        with pytest.raises(FgsarError, match="imu_fault_likelihood_ratio must be"):
            second(graph.GraphOptions(imu_fault_likelihood_ratio=bad), "sgps")
    # the graph's code level test, likewise
    from fgsar.estimators.graph.options import RANGE_LEVEL_TEST_BY_RECEIVER, range_level_test

    for rx, on in RANGE_LEVEL_TEST_BY_RECEIVER.items():
        assert range_level_test(graph.GraphOptions(), rx) is on
    assert range_level_test(graph.GraphOptions(range_level_test=True), "cpgps") is True
    with pytest.raises(FgsarError, match="range_level_test must be"):
        range_level_test(graph.GraphOptions(range_level_test="on"), "dgps")
    # the batch's code level screen: by receiver, as given; not without the gate, nor for cpgps
    # off the double-difference rows' path (where its code rows cannot be left out)
    from fgsar.estimators.graph.options import CODE_LEVEL_SCREEN_BY_RECEIVER, code_level_screen

    for rx, on in CODE_LEVEL_SCREEN_BY_RECEIVER.items():
        assert code_level_screen(graph.GraphOptions(), rx) is on
    assert code_level_screen(graph.GraphOptions(code_level_screen=True), "sgps") is True
    assert code_level_screen(graph.GraphOptions(code_level_screen=True), "cpgps") is True
    assert code_level_screen(graph.GraphOptions(code_level_screen=True, huber_k=1.5), "cpgps") is False
    assert code_level_screen(graph.GraphOptions(code_level_screen=True, dd_rows=False), "cpgps") is False
    assert code_level_screen(graph.GraphOptions(code_level_screen=True, gate_sigma=None), "dgps") is False
    with pytest.raises(FgsarError, match="code_level_screen must be"):
        code_level_screen(graph.GraphOptions(code_level_screen="on"), "dgps")
