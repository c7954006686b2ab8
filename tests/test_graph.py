"""Graph estimators against the EKF on the same missions (issue 6), small run count.

The shared results: a 200 s U-2 mission with the two SAR sets moved to 60 s and 170 s (the
reference scenario's collections need a 650 s mission, too long for CI; 300 s with the sets at
120 s and 280 s until 2026-12-17, shortened for the suite's time); the other tests use a 300 s
mission with the sets at 120 s and 280 s, cut shorter. The full figures are in the benchmarks.
"""

import dataclasses

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from analysis.metrics import nees, nees_band, run_errors
from fgsar.errors import FgsarError
from fgsar.estimators import ekf, graph
from fgsar.estimators.graph.solve import _isam2_params
from fgsar.simulation.simulate import simulate

DURATION_S = 300.0
LOOKS_S = (120.0, 280.0)
RESULTS_DURATION_S = 200.0  # the shared results' mission
RESULTS_LOOKS_S = (60.0, 170.0)
LOOK_ENDS_S = tuple(t + 10.0 for t in RESULTS_LOOKS_S)  # the collections' last samples (10 s at 2 Hz)
SEEDS = (31, 32)  # 2 runs per receiver (statistical checks state their slack below)
ISAM2_ONLINE_SLACK = 1.15  # iSAM2 online target error at a look <= 1.15 x the EKF's (2-run RMS)
# Batch target error after the second set <= 1.05 x the EKF's: with cpgps the aircraft is known
# to 0.2 m and the target error (6 m) is the SAR noise's, the same data in both estimators, so
# the smoother's gain is within the 2-run noise (measured 6.25 vs 6.30 m for seeds 31-32, 200 s).
BATCH_TARGET_SLACK = 1.05
SMOOTHED_MATCH_M = 0.01
SMOOTHED_MATCH_RAD = 1e-6


def _with_collections(u2_scenario, duration_s, looks_s):
    s = u2_scenario.truncated(duration_s)
    tid = u2_scenario.sar.looks[0].target_id
    # Collections of 10 s at 2 Hz (the scenario's 60 s at 10 Hz would run past the mission).
    looks = tuple(dataclasses.replace(u2_scenario.sar.looks[0], time_s=t, target_id=tid, count=21, interval_s=0.5)
                  for t in looks_s)
    return dataclasses.replace(s, sar=dataclasses.replace(s.sar, looks=looks))


@pytest.fixture(scope="module")
def scenario(u2_scenario):
    return _with_collections(u2_scenario, DURATION_S, LOOKS_S)


@pytest.fixture(scope="module")
def results(u2_scenario):
    scenario = _with_collections(u2_scenario, RESULTS_DURATION_S, RESULTS_LOOKS_S)
    out = {}
    for receiver in ("sgps", "dgps", "cpgps"):
        for seed in SEEDS:
            m, t, rep = simulate(scenario, receiver, seed)
            assert not rep.skipped_looks
            e = ekf.run(m)
            b = graph.batch(m, init=e)
            on, sm = graph.isam2(m)
            out[receiver, seed] = (m, t, e, b, on, sm)
    return out


def _rms_pos(ests, truths):
    return np.sqrt(np.mean([np.mean(run_errors(e, t).position_n_m ** 2) for e, t in zip(ests, truths)]))


def _target_rms(ests, truths, time_s):
    errs = []
    for e, t in zip(ests, truths):
        k = int(np.searchsorted(e.time_s, time_s))
        errs.append(run_errors(e, t).target_n_m[k, 0])
    return float(np.sqrt(np.mean(np.sum(np.square(errs), axis=-1))))


@pytest.mark.xdist_group("graph-results")  # shares the module fixture results
@pytest.mark.parametrize("receiver", ["sgps", "dgps", "cpgps"])
def test_isam2_smoothed_equals_batch(results, receiver):
    for seed in SEEDS:
        _, _, _, b, on, sm = results[receiver, seed]
        assert np.max(np.linalg.norm(sm.position_e_m - b.position_e_m, axis=1)) < SMOOTHED_MATCH_M
        rel = Rotation.from_matrix(np.swapaxes(sm.C_eb, 1, 2) @ b.C_eb).magnitude()
        assert np.max(rel) < SMOOTHED_MATCH_RAD
        assert np.max(np.abs(sm.target_position_e_m[-1] - b.target_position_e_m[-1])) < SMOOTHED_MATCH_M
        for est in (b, on, sm):
            assert np.all(np.isfinite(est.position_cov_n_m2)) and np.all(np.isfinite(est.target_cov_e_m2))
        assert on.smoothed == 0 and sm.smoothed == 1 and on.epoch_compute_time_s.shape == on.time_s.shape


@pytest.mark.xdist_group("graph-results")  # shares the module fixture results
@pytest.mark.statistical
@pytest.mark.parametrize("receiver", ["sgps", "dgps", "cpgps"])
def test_batch_beats_the_ekf_and_isam2_online_keeps_up(results, receiver):
    rows = [results[receiver, s] for s in SEEDS]
    truths = [r[1] for r in rows]
    ekfs, batches, onlines = [r[2] for r in rows], [r[3] for r in rows], [r[4] for r in rows]
    assert _rms_pos(batches, truths) < _rms_pos(ekfs, truths)
    assert _target_rms(batches, truths, LOOK_ENDS_S[1]) <= BATCH_TARGET_SLACK * _target_rms(ekfs, truths, LOOK_ENDS_S[1])
    for t_look in LOOK_ENDS_S:
        assert _target_rms(onlines, truths, t_look) <= ISAM2_ONLINE_SLACK * _target_rms(ekfs, truths, t_look)


@pytest.mark.xdist_group("graph-results")  # shares the module fixture results
@pytest.mark.statistical
def test_batch_nees_in_band(results):
    """Mean NEES (3 dof) of the batch aircraft position at 10 epochs and of the target, 6 runs pooled."""
    pe, pc, te, tc = [], [], [], []
    for _m, t, _, b, _, _ in results.values():
        r = run_errors(b, t)
        idx = np.linspace(0, r.time_s.size - 1, 10).astype(int)
        pe.append(r.position_n_m[idx])
        pc.append(r.position_cov_n_m2[idx])
        te.append(r.target_n_m[-1, :1])
        tc.append(r.target_cov_n_m2[-1, :1])
    runs = len(pe)
    lo, hi = nees_band(runs, 3)
    pos = nees(np.stack(pe), np.stack(pc)).mean(axis=0)  # per epoch over runs
    assert np.mean((pos >= lo) & (pos <= hi)) >= 0.8, pos  # at least 8 of the 10 epochs inside the band
    tgt = float(nees(np.stack(te), np.stack(tc)).mean())
    assert lo <= tgt <= hi


def test_fixed_lag_runs_and_agrees_with_isam2_online(scenario):
    m, t, _ = simulate(scenario.truncated(120.0), "dgps", 41)
    fl = graph.fixed_lag(m, graph.GraphOptions(lag_s=20.0))
    on, _ = graph.isam2(m)
    assert fl.estimator == "fixed-lag" and np.all(np.isfinite(fl.position_cov_n_m2))
    e_fl = np.sqrt(np.mean(run_errors(fl, t).position_n_m ** 2))
    e_on = np.sqrt(np.mean(run_errors(on, t).position_n_m ** 2))
    assert e_fl < 1.5 * e_on + 0.05


def test_fixed_lag_keeps_a_satellites_range_error_while_it_is_out_of_view(scenario):
    """A satellite out of view for longer than the lag comes back with its range error (the
    window holds its last variable, as the EKF holds its state): the same data give the fixed-lag
    smoother iSAM2's online answer (sgps, 120 s, seed 43, channel 0 empty for 40 s against a 20 s
    lag; 1 cm). Dropping the variable with the window restarted the error and put the two 1.8 m
    apart on this mission (checked); on the U-2 mission after the satellite changes at 325-351 s, 0.65 m."""
    m, _, _ = simulate(scenario.truncated(120.0), "sgps", 43)
    gap = slice(30, 70)  # epochs (1 s apart)
    m.gnss.sv_id[gap, 0] = 0
    for arr in (m.gnss.rover.pseudorange_m, m.gnss.rover.carrier_phase_m, m.gnss.rover.sv_position_e_m):
        arr[gap, 0] = np.nan
    fl = graph.fixed_lag(m, graph.GraphOptions(lag_s=20.0))
    on, _ = graph.isam2(m)
    assert np.max(np.linalg.norm(fl.position_e_m - on.position_e_m, axis=1)) < 0.01
    assert np.max(np.abs(fl.target_position_e_m[-1] - on.target_position_e_m[-1])) < 0.01


def test_isam2_and_fixed_lag_on_one_builder_give_their_own_answers(scenario):
    """The study's pair (``graph.isam2_and_fixed_lag``): on one builder, iSAM2's online and
    smoothed answers are ``isam2``'s to the bit and the fixed-lag smoother's ``fixed_lag``'s to
    1e-5 m (its factors made at iSAM2's online answer instead of its own: 4e-7 m at 1,200 s,
    measured); where the builders would differ (a link horizon shorter than the mission) the two
    run apart, with exactly their own answers."""
    from fgsar.estimators.graph.online import shares_builder

    m, _, _ = simulate(scenario.truncated(120.0), "cpgps", 44)
    opt = graph.GraphOptions(lag_s=20.0)
    assert shares_builder(m, opt) and not shares_builder(m, dataclasses.replace(opt, fix_ambiguities=True))
    on, sm = graph.isam2(m, opt)
    fl = graph.fixed_lag(m, opt)
    on2, sm2, fl2 = graph.isam2_and_fixed_lag(m, opt)
    for a, b in ((on, on2), (sm, sm2)):
        for key in ("position_e_m", "velocity_e_mps", "position_cov_n_m2", "target_position_e_m", "target_cov_e_m2"):
            np.testing.assert_array_equal(getattr(b, key), getattr(a, key))
    np.testing.assert_allclose(fl2.position_e_m, fl.position_e_m, rtol=0, atol=1e-5)
    np.testing.assert_allclose(fl2.target_position_e_m, fl.target_position_e_m, rtol=0, atol=1e-5)
    np.testing.assert_allclose(fl2.position_cov_n_m2, fl.position_cov_n_m2, rtol=1e-5, atol=1e-9)
    assert fl2.compute_time_s > 0 and fl2.epoch_compute_time_s.shape == fl.epoch_compute_time_s.shape
    short = dataclasses.replace(m, spec=dataclasses.replace(m.spec, pseudorange_correlation_time_s=10.0))
    assert not shares_builder(short, opt)  # a 30 s horizon against 120 s
    on3, sm3, fl3 = graph.isam2_and_fixed_lag(short, opt, smoothed=False)
    assert sm3 is None
    np.testing.assert_array_equal(fl3.position_e_m, graph.fixed_lag(short, opt).position_e_m)
    np.testing.assert_array_equal(on3.position_e_m, graph.isam2(short, opt, smoothed=False)[0].position_e_m)


def test_a_satellite_keeps_its_range_error_when_it_changes_channel(scenario):
    """As the EKF's: the range-error variables chain per satellite, so the same data with two
    satellites in each other's channel from epoch 30 on give the same batch solution."""
    from tests.conftest import swap_channels

    m, _, _ = simulate(scenario.truncated(60.0), "dgps", 12)
    init = ekf.run(m)
    a, b = graph.batch(m, init=init), graph.batch(swap_channels(m, 30, 0, 1), init=init)
    np.testing.assert_allclose(b.position_e_m, a.position_e_m, rtol=0, atol=1e-5)


def test_a_target_without_information_is_named(scenario):
    """A target with no SAR look and a prior of no information: an error naming it."""
    m, _, _ = simulate(scenario.truncated(60.0), "sgps", 42)
    m.targets.covariance_e_m2[:] = np.eye(3) * 1e40
    with pytest.raises(FgsarError, match=r"variable t\d+: a target needs a SAR look"):
        graph.batch(m)


def test_estimate_command_with_the_graph_estimators(scenario, tmp_path, capsys):
    from fgsar.cli import main
    from fgsar.data.estimate import read_estimate
    from fgsar.data.mission import write_mission

    m, _, _ = simulate(scenario.truncated(40.0), "dgps", 43)
    mfile = tmp_path / "m.h5"
    write_mission(mfile, m)
    for est in ("batch", "isam2", "fixed-lag"):
        out = tmp_path / f"{est}.h5"
        extra = ["--smoothed-out", str(tmp_path / "sm.h5")] if est == "isam2" else []
        assert main(["estimate", str(mfile), "--estimator", est, "--lag", "10", "--out", str(out), *extra]) == 0
        e = read_estimate(out)
        assert e.estimator == est and e.time_s.size == m.gnss.time_s.size
        # Whole-graph solver iterations: counted for the batch smoother, none for online answers.
        assert (e.solver_iterations >= 1) if est == "batch" else (e.solver_iterations == 0)
    assert read_estimate(tmp_path / "sm.h5").smoothed == 1
    assert main(["estimate", str(mfile), "--estimator", "batch", "--smoothed-out", "x.h5", "--out", "y.h5"]) == 2
    assert "only isam2" in capsys.readouterr().err


def test_online_estimator_fed_sample_by_sample_equals_isam2(scenario):
    """The live API, fed in arrival order, gives isam2's online answer at every epoch; with one
    spike in the IMU (+1 m/s in one increment mid-interval), a burst the spike repair finds by its
    edges (ten increments +0.5 m/s from 80 s, inside one interval) and one under its floors (twenty
    increments +0.25 m/s from 90 s, which the IMU watch finds and repairs), both repair them
    alike."""
    m, _, _ = simulate(scenario.truncated(130.0), "cpgps", 44)
    m.imu.dv_b_mps[int(np.searchsorted(m.imu.time_s, 60.0)) + 50, 1] += 1.0
    i = int(np.searchsorted(m.imu.time_s, 80.0)) + 30
    m.imu.dv_b_mps[i : i + 10, 0] += 0.5
    i = int(np.searchsorted(m.imu.time_s, 90.0))
    m.imu.dv_b_mps[i : i + 20, 0] += 0.25
    on, _ = graph.isam2(m)
    assert on.rejected_by_kind == "imu 3, imu samples repaired 11", on.rejected_by_kind  # measured, seed 44
    g = m.gnss
    live = graph.OnlineEstimator(m.receiver, m.spec, m.alignment, m.targets, g.sv_id.shape[1], g.base_position_e_m)
    t_imu = m.imu.time_s
    prev = -np.inf
    for k, t in enumerate(g.time_s):
        sel = (t_imu[1:] > prev) & (t_imu[1:] <= t + 1e-9)
        if sel.any():
            live.add_imu(t_imu[1:][sel], m.imu.dtheta_b_rad[sel], m.imu.dv_b_mps[sel])
        for j in np.flatnonzero((m.baro.time_s > prev) & (m.baro.time_s <= t + 1e-9)):
            live.add_baro(m.baro.time_s[j], m.baro.altitude_m[j])
        for j in np.flatnonzero((m.sar.time_s > prev) & (m.sar.time_s <= t + 1e-9)):
            live.add_sar(m.sar.time_s[j], m.sar.target_id[j], m.sar.range_m[j], m.sar.range_rate_mps[j])
        est = live.add_gnss(t, g.sv_id[k], g.rover.pseudorange_m[k], g.rover.carrier_phase_m[k],
                            g.rover.sv_position_e_m[k], g.base.pseudorange_m[k], g.base.carrier_phase_m[k],
                            g.base.sv_position_e_m[k])
        np.testing.assert_allclose(est["position_e_m"], on.position_e_m[k], rtol=0, atol=1e-6)
        np.testing.assert_allclose(est["position_cov_n_m2"], on.position_cov_n_m2[k], rtol=1e-6, atol=1e-12)
        if k - 1 in (int(np.searchsorted(g.time_s, ts)) for ts in m.sar.time_s):
            np.testing.assert_allclose(est["target_position_e_m"], on.target_position_e_m[k], rtol=0, atol=1e-6)
        prev = t
    assert live.current() is est and live.builder.imu_repaired == 11
    flagged = sorted(live.builder.imu_fault_scale)
    assert len(flagged) == 3 and flagged[0] >= int(np.searchsorted(g.time_s, 90.0)), flagged
    with pytest.raises(FgsarError, match="does not follow"):
        live.add_gnss(g.time_s[-1], g.sv_id[-1], g.rover.pseudorange_m[-1], g.rover.carrier_phase_m[-1],
                      g.rover.sv_position_e_m[-1], g.base.pseudorange_m[-1], g.base.carrier_phase_m[-1],
                      g.base.sv_position_e_m[-1])


@pytest.mark.parametrize("receiver", ["sgps", "cpgps"])
def test_marginal_sweep_equals_isam2_marginals(scenario, receiver):
    """The one-sweep square-root marginals (:func:`graph.marginals`) of every pose, velocity and
    the target equal iSAM2's ``marginalCovariance`` on the same factors (seed 31, 120 s;
    tolerance 1e-6 of the product of the sigmas, measured 1e-9)."""
    import gtsam

    from factors import keys as K

    m, _, _ = simulate(scenario.truncated(120.0), receiver, 31)
    mg = graph.build(m, ekf.run(m))
    gfg = mg.graph.linearize(mg.initial)
    tree = gfg.eliminateMultifrontal(gtsam.Ordering.ColamdGaussianFactorGraph(gfg), gtsam.EliminateQR)
    keys = [K.X(k) for k in range(mg.n_epochs)] + [K.V(k) for k in range(mg.n_epochs)] + [K.T(1)]
    ours = graph.marginals(tree, mg.initial.dims(), keys)
    isam = gtsam.ISAM2(_isam2_params(graph.GraphOptions()))
    isam.update(mg.graph, mg.initial)
    assert set(ours) == set(keys)
    # The sweep visits only the asked keys' cliques and their paths to the root: a few keys
    # get the very numbers the whole set got.
    few = [K.X(7), K.V(mg.n_epochs - 1), K.T(1)]
    some = graph.marginals(tree, mg.initial.dims(), few)
    assert set(some) == set(few)
    for key in few:
        np.testing.assert_array_equal(some[key], ours[key])
    for key in keys:
        ref = isam.marginalCovariance(key)
        scale = np.sqrt(np.outer(np.diag(ref), np.diag(ref)))
        assert np.max(np.abs(ours[key] - ref) / scale) < 1e-6, gtsam.Symbol(key).string()


@pytest.mark.parametrize("atmosphere", [True, False])
def test_double_differences_carry_the_shared_reference_noise(scenario, atmosphere):
    """An epoch's double differences share the reference channel's single-difference noise
    (covariance sigma^2 (I + 1 1^T), the EKF's D D^T). The graph's cpgps factors of one epoch,
    with ambiguities and atmosphere given, must put exactly that information on the pose:
    J^T (sigma^2 (I + 1 1^T))^-1 J per measurement type, J the rows' pose Jacobians. One row per
    double difference with the single-difference sigma (the graph before 2026-12-16) gives
    J^T J / sigma^2, for 4 channels 4 times too much along 1."""
    info, want, _, _ = _pose_information_of_an_epoch(scenario, graph.GraphOptions(range_bias_states=atmosphere,
                                                                                  dd_rows=False))
    np.testing.assert_allclose(info[3:, 3:], want[3:, 3:], rtol=1e-3, atol=1e-6 * np.abs(want).max())


@pytest.mark.parametrize("solver", ["batch", "isam2-smoothed"])
def test_whole_solves_stop_after_a_small_step_with_the_same_answer(scenario, solver):
    """The small-step convergence (``converge_rotation_rad``, on by default) of the batch smoother
    and of iSAM2's smoothed solve saves the elimination that only confirmed convergence: on a
    300 s sgps mission (seed 31) each takes fewer linearizations than with the test off, and its
    answer and sigmas are the same to 1e-4 m and 1e-4 relative (pre-registered at 1,200 s:
    ``benchmarks/probe_batch_step.py``, ``probe_smoothed_step.py``)."""
    m, _, _ = simulate(scenario.truncated(300.0), "sgps", 31)
    off_opts = graph.GraphOptions(converge_rotation_rad=0.0)
    if solver == "batch":
        e = ekf.run(m)
        on, off = graph.batch(m, init=e), graph.batch(m, off_opts, init=e)
    else:
        on, off = graph.isam2(m)[1], graph.isam2(m, off_opts)[1]
    assert on.solver_iterations < off.solver_iterations
    assert np.max(np.abs(on.position_e_m - off.position_e_m)) < 1e-4
    assert np.max(np.abs(on.target_position_e_m - off.target_position_e_m)) < 1e-4
    rel = np.sqrt(np.trace(on.position_cov_n_m2, axis1=1, axis2=2) / np.trace(off.position_cov_n_m2, axis1=1, axis2=2))
    assert np.max(np.abs(rel - 1.0)) < 1e-4


@pytest.mark.parametrize("receiver", ["sgps", "cpgps"])
def test_batch_takes_its_first_step_by_cholesky_with_the_qr_answer(scenario, monkeypatch, receiver):
    """The batch's first Gauss-Newton step is GTSAM's sequential Cholesky where GTSAM takes it
    (``batch._cholesky_step``; ``probe_batch_cholesky``, ``probe_batch_cholesky_carrier``): on a
    300 s mission (seed 31; cpgps with its ambiguity links, which at 1e-6 cycles made GTSAM refuse
    it) it is taken once, it returns a step, and the answer, the sigmas and the iteration count are
    those of the QR-only batch to 1e-6 m and 1e-6 relative (both end on QR's converged step:
    measured 1e-8 m). A system GTSAM calls indeterminate gives None (the caller then takes QR's
    step)."""
    import importlib

    batch_module = importlib.import_module("fgsar.estimators.graph.batch")
    m, _, _ = simulate(scenario.truncated(300.0), receiver, 31)
    e = ekf.run(m)
    steps = []
    real = batch_module._cholesky_step

    def counted(lin, ordering):
        d = real(lin, ordering)
        steps.append(d is not None)
        return d

    monkeypatch.setattr(batch_module, "_cholesky_step", counted)
    chol = graph.batch(m, init=e)
    assert steps == [True]
    monkeypatch.setattr(batch_module, "_cholesky_step", lambda lin, ordering: None)
    qr = graph.batch(m, init=e)
    assert chol.solver_iterations == qr.solver_iterations
    assert np.max(np.abs(chol.position_e_m - qr.position_e_m)) < 1e-6
    assert np.max(np.abs(chol.target_position_e_m - qr.target_position_e_m)) < 1e-6
    rel = np.sqrt(np.trace(chol.position_cov_n_m2, axis1=1, axis2=2) / np.trace(qr.position_cov_n_m2, axis1=1, axis2=2))
    assert np.max(np.abs(rel - 1.0)) < 1e-6
    singular = gtsam.GaussianFactorGraph()  # x1 appears only beside x0 in one row: indeterminate
    singular.add(gtsam.JacobianFactor(0, np.eye(1), 1, np.ones((1, 1)), np.zeros(1), gtsam.noiseModel.Unit.Create(1)))
    order = gtsam.Ordering()
    order.push_back(0)
    order.push_back(1)
    assert real(singular, order) is None


def test_batch_compensates_the_imu_a_block_at_a_time_with_the_same_answer(scenario, monkeypatch):
    """The batch smoother compensates its IMU intervals ``PREPARE_INTERVALS`` at a time (its peak
    memory, ``benchmarks/probe_batch_memory.py``): with blocks of 7 intervals on a 300 s sgps
    mission (seed 31) every interval of the build comes from a block pass (300 intervals:
    ceil(300 / 7) = 43 passes, none of one interval alone; the outer relinearization then folds
    every factor, ``ImuRows._fold``, and compensates none again), and the answer and
    covariances are those of one pass over the whole mission to 1e-6 m and 1e-9 of the largest
    covariance (the within-interval sums are taken per block: rounding only; measured 7e-10 m^2
    on covariances of 11 m^2)."""
    from fgsar.estimators.graph import imu_rows

    m, _, _ = simulate(scenario.truncated(300.0), "sgps", 31)
    e = ekf.run(m)
    passes = []
    real = imu_rows.ImuRows._intervals

    def counted(self, ks, *args):
        passes.append(len(ks))
        return real(self, ks, *args)

    folds = []
    real_fold = imu_rows.ImuRows._fold

    def fold_counted(self, navs):
        again = real_fold(self, navs)
        folds.append(again.size)
        return again

    monkeypatch.setattr(imu_rows.ImuRows, "_intervals", counted)
    monkeypatch.setattr(imu_rows.ImuRows, "_fold", fold_counted)
    monkeypatch.setattr(imu_rows, "PREPARE_INTERVALS", 7)
    blocks = graph.batch(m, init=e)
    assert passes == [7] * 42 + [6] and folds and set(folds) == {0}  # the build; each rebuild folded all
    monkeypatch.setattr(imu_rows, "PREPARE_INTERVALS", 10**6)
    passes.clear()
    whole = graph.batch(m, init=e)
    assert passes == [300]
    assert np.max(np.abs(blocks.position_e_m - whole.position_e_m)) < 1e-6
    assert np.max(np.abs(blocks.target_position_e_m - whole.target_position_e_m)) < 1e-6
    scale = np.abs(whole.position_cov_n_m2).max()  # the QR sweep's rounding on this stiff chain: 1e-10 of it
    np.testing.assert_allclose(blocks.position_cov_n_m2, whole.position_cov_n_m2, rtol=1e-6, atol=1e-9 * scale)


def test_double_difference_rows_hold_the_built_in_factors_information_and_answer(scenario):
    """cpgps with the atmosphere variables: an epoch's double differences as one linear factor
    (``dd_rows``, the default) on the pose, ambiguities, ionosphere and troposphere put on the
    pose the information of GTSAM's double-difference factors on the carrier and code bias
    variables (the test above: the shared reference's covariance), to 1e-3 (the built-in path's
    0.1 mm ties), and the epoch has no bias variables; on a 300 s mission (seed 31) the batch and
    iSAM2 online answers agree with the built-in path's to 1e-4 m (measured 5e-5 m; the batch
    builds the rows again at its solution, ``relin_dd_position_m``)."""

    info, want, mg, k = _pose_information_of_an_epoch(scenario, graph.GraphOptions())
    np.testing.assert_allclose(info[3:, 3:], want[3:, 3:], rtol=1e-3, atol=1e-6 * np.abs(want).max())
    assert not [key for key in mg.initial.keys() if gtsam.Symbol(key).chr() in (ord("m"), ord("g"))]
    m, _, _ = simulate(scenario.truncated(300.0), "cpgps", 31)
    e = ekf.run(m)
    off = graph.GraphOptions(dd_rows=False)
    for on, of in ((graph.batch(m, init=e), graph.batch(m, off, init=e)),
                   (graph.isam2(m, smoothed=False)[0], graph.isam2(m, off, smoothed=False)[0])):
        assert np.max(np.abs(on.position_e_m - of.position_e_m)) < 1e-4
        rel = np.sqrt(np.trace(on.position_cov_n_m2, axis1=1, axis2=2) / np.trace(of.position_cov_n_m2, axis1=1, axis2=2))
        assert np.max(np.abs(rel - 1.0)) < 1e-3


def _pose_information_of_an_epoch(scenario, opts):
    """cpgps, 8 s, seed 5, epoch 5 (4 channels): the information the epoch's double differences
    put on the pose with the ambiguities and atmosphere given, the per-epoch bias variables
    eliminated; and what the shared reference's covariance gives, J^T (sigma^2 (I + 1 1^T))^-1 J
    per measurement type from the built-in factors' pose rows J. Returns (info, want, graph, k)."""
    from factors import keys as K
    from fgsar.models.noise import code_sigma_m

    m, _, _ = simulate(scenario.truncated(8.0), "cpgps", 5)
    mg = graph.build(m, ekf.run(m), opts)
    builtin = mg if not mg.builder.dd_made else graph.build(m, ekf.run(m), dataclasses.replace(opts, dd_rows=False))
    k = 5
    used = np.flatnonzero(m.gnss.sv_id[k] > 0)
    assert used.size == 4
    mine = {K.X(k), K.W(k), K.Z(k)} | {f(k, int(j)) for f in (K.M, K.G, K.I) for j in used}
    mine |= {K.N(int(mg.builder.arc[j])) for j in used}
    given = {K.W(k), *(K.N(int(mg.builder.arc[j])) for j in used), *(K.I(k, int(j)) for j in used)}
    sub = gtsam.NonlinearFactorGraph()
    rows = {"phase": [], "code": []}
    s = m.spec
    sig = {"phase": np.sqrt(2.0) * s.carrier_phase_sigma_m, "code": code_sigma_m(s, True)}
    for i in range(builtin.graph.size()):
        f = builtin.graph.at(i)
        if f is None or not set(f.keys()) <= mine or not set(f.keys()) - given - {K.X(k)}:
            continue  # another epoch's, or a factor on given variables only
        sub.add(f)
        if K.X(k) in f.keys():  # a double difference: its pose row, unwhitened
            A = f.linearize(builtin.initial).jacobian()[0][:, :6]
            kind = "phase" if f.noiseModel().sigmas()[0] < 0.1 else "code"
            rows[kind].append(A[0] * sig[kind])
    assert len(rows["phase"]) == len(rows["code"]) == used.size - 1
    want = np.zeros((6, 6))
    for kind, J in rows.items():
        J = np.array(J)
        cov = sig[kind] ** 2 * (np.eye(len(J)) + np.ones((len(J), len(J))))
        want += J.T @ np.linalg.solve(cov, J)
    if mg.builder.dd_made:  # the rows: one factor, the given variables' columns dropped
        jf = mg.graph.at(mg.builder.dd_index[k]).linearize(mg.initial)
        keys = list(jf.keys())
        col = sum(6 if key == K.X(k) else 1 for key in keys[: keys.index(K.X(k))])  # every other variable is scalar
        A = jf.jacobian()[0][:, col : col + 6]
        return A.T @ A, want, mg, k
    # Information on the pose, the given variables conditioned on, the per-epoch biases eliminated.
    gfg = sub.linearize(builtin.initial)
    ks = [int(key) for key in sub.keyVector()]
    cond = [key for key in ks if key in given]
    free = [key for key in ks if key not in given and key != K.X(k)]
    order = gtsam.Ordering()
    for key in cond + free + [K.X(k)]:
        order.push_back(key)
    A, _ = gfg.jacobian(order)
    assert A.shape[1] == len(cond) + len(free) + 6  # every variable but the pose is scalar
    H = A.T @ A
    x = slice(A.shape[1] - 6, None)  # the pose, last
    b = slice(len(cond), A.shape[1] - 6)  # the per-epoch biases; the given variables' columns dropped
    hx, hb, hxb = H[x, x], H[b, b], H[x, b]
    return hx - hxb @ np.linalg.solve(hb, hxb.T), want, mg, k



@pytest.mark.parametrize("receiver", ["sgps", "dgps", "cpgps"])
def test_at_the_last_epoch_the_smoother_and_the_ekf_know_the_same(scenario, receiver):
    """At a mission's last epoch a filter and a smoother of the same model hold the same
    information, so the EKF's position covariance there must equal the batch smoother's (10 s
    mission, seed 3, 0.1 %; measured 1e-5 relative). Fails when the two models part: the EKF's
    cpgps ambiguity prior at one epoch's code sigma, or the graph's double differences without
    the shared reference noise, put the variances 1.8 and 2.2 times apart (both checked)."""
    m, _, _ = simulate(scenario.truncated(10.0), receiver, 3)
    e = ekf.run(m)
    b = graph.batch(m, init=e)
    np.testing.assert_allclose(e.position_cov_n_m2[-1], b.position_cov_n_m2[-1], rtol=1e-3,
                               atol=1e-3 * np.max(np.abs(b.position_cov_n_m2[-1])))


@pytest.fixture(scope="module")
def mission_700s(u2_scenario):
    m, _, _ = simulate(u2_scenario.truncated(700.0), "sgps", 6)
    return m, ekf.run([m])[0]


@pytest.mark.parametrize("k", [50, 200, 360])  # straight and level (50, 200); in the first turn (360)
def test_block_preintegration_equals_the_sample_by_sample_compensation(mission_700s, k):
    """The IMU factors' preintegration with ``imu_block_samples`` 10 (two samples per block, the Earth rate, Coriolis and
    sculling compensation applied to the blocks at first order) against the increments
    compensated sample by sample and preintegrated one by one. Measured (seed 6000, the default
    U-2 scenario): rotation 8e-12 rad straight, 7e-9 rad in the turn; position 2e-8 / 4e-7 m;
    velocity 5e-8 / 1e-7 m/s (the IMU factor's own sigmas over a second: 1e-4 m, 2e-4 m/s);
    covariance diagonal 0.07 %."""
    from factors import imu as fimu
    from fgsar.estimators.graph.builder import GraphBuilder
    from fgsar.estimators.graph.nav import Nav

    m, e = mission_700s
    b = GraphBuilder(m, dataclasses.replace(graph.GraphOptions(), imu_block_samples=10), complete=True)
    nav = Nav(e.C_eb[k - 1], e.position_e_m[k - 1], e.velocity_e_mps[k - 1])
    got = b.preintegrate(k, nav)
    dth, dv, dt, g_e = b._compensate([k], nav.C_eb[None], nav.r_e[None], nav.v_e[None])[0][:4]
    _, acc_psd, gyr_psd, _ = b._coarse([k], nav.C_eb[None], nav.r_e[None], nav.v_e[None])[0]
    p = fimu.plain_params(g_e, m.spec.gyro_arw_rad_per_rts, m.spec.accel_vrw_mps_per_rts, gyro_extra_psd=gyr_psd,
                          accel_extra_psd=acc_psd)
    want = fimu.preintegrate(p, dth, dv, dt)
    assert np.max(np.abs(gtsam.Rot3.Logmap(want.deltaRij().between(got.deltaRij())))) < 3e-8
    np.testing.assert_allclose(got.deltaPij(), want.deltaPij(), rtol=0, atol=2e-6)
    np.testing.assert_allclose(got.deltaVij(), want.deltaVij(), rtol=0, atol=5e-7)
    np.testing.assert_allclose(np.diag(got.preintMeasCov()), np.diag(want.preintMeasCov()), rtol=0.01)


def test_ambiguity_spans_bound_each_variable_and_keep_the_answer(scenario):
    """cpgps, 300 s, seed 31: with an ambiguity variable per 60 s span (the default), no
    ambiguity variable is tied to more than a span's epochs (each epoch's tie, the arc's prior and
    the links to the spans either side), while one variable per arc (``ambiguity_span_s`` None)
    is tied to every epoch of its arc; and the batch and iSAM2 online answers agree to 1e-5 m (the
    links hold the copies equal to 1e-4 cycles, 19 um)."""
    m, _, _ = simulate(scenario, "cpgps", 31)
    e = ekf.run(m)
    off = graph.GraphOptions(ambiguity_span_s=None)

    def most_ties(options):
        mg = graph.build(m, e, options)
        count = {}
        for i in range(mg.graph.size()):
            for key in mg.graph.at(i).keys():
                if gtsam.Symbol(key).chr() == ord("n"):
                    count[key] = count.get(key, 0) + 1
        return max(count.values()), mg.builder

    n_on, b_on = most_ties(graph.GraphOptions())
    n_off, _ = most_ties(off)
    assert n_on <= 60 + 3 < 250 <= n_off, (n_on, n_off)
    assert any(c > 0 for c, _ in b_on.arc_copy.values())
    for on, of in ((graph.batch(m, init=e), graph.batch(m, off, init=e)),
                   (graph.isam2(m, smoothed=False)[0], graph.isam2(m, off, smoothed=False)[0])):
        assert np.max(np.abs(on.position_e_m - of.position_e_m)) < 1e-5
        assert np.nanmax(np.abs(on.target_position_e_m - of.target_position_e_m)) < 1e-5


@pytest.mark.parametrize("k", [50, 360])  # straight and level (50); in the first turn (360)
def test_a_folded_imu_factor_equals_one_compensated_again(mission_700s, k):
    """The outer relinearization moves an IMU factor to a new trajectory through its gravity and
    Earth rate (``ImuRows._fold``) instead of compensating its samples again. Moved by 1e-3 rad
    of attitude, 5 m and 0.1 m/s (more than the smoother moves the EKF's trajectory), the folded
    factor's error must equal that of a factor compensated and preintegrated at the new state
    (seed 6, 700 s; measured rotation 1.3e-12 rad, position 4.9e-8 m, velocity 6.0e-9 m/s straight,
    3.9e-12 rad / 1.1e-7 m / 1.5e-7 m/s in the turn; the factor's own sigmas 6e-7 rad, 1.1e-4 m,
    2e-4 m/s), where the factor left as it was is off by 3e-8 rad, 1e-5 m, 2e-5 m/s (checked, so
    the test can fail); a turn beyond ``FOLD_MAX_ROTATION_RAD`` is left to the full rebuild, its
    factor untouched."""
    from scipy.spatial.transform import Rotation

    from factors import keys as K
    from fgsar.estimators.graph import imu_rows
    from fgsar.estimators.graph.builder import GraphBuilder
    from fgsar.estimators.graph.nav import Nav

    m, e = mission_700s
    opts = graph.GraphOptions()
    nav = Nav(e.C_eb[k - 1], e.position_e_m[k - 1], e.velocity_e_mps[k - 1])
    b = GraphBuilder(m, opts, complete=True, keep_fold_parts=True)  # as the batch and iSAM2's smoothed answer
    folded = b.imu_factor(k, nav)
    kept_b = GraphBuilder(m, opts, complete=True)  # without: nothing to fold with, left to the full rebuild
    kept = kept_b.imu_factor(k, nav)
    turn = Rotation.from_rotvec([3e-4, -5e-4, 8e-4]).as_matrix()  # 1e-3 rad
    moved = Nav(turn @ nav.C_eb, nav.r_e + np.array([3.0, -4.0, 0.0]), nav.v_e + np.array([0.06, 0.0, -0.08]))
    assert b._fold({k - 1: moved}).tolist() == [kk for kk in range(1, b.n) if kk != k]
    assert k in kept_b._fold({k - 1: moved}).tolist()
    b2 = GraphBuilder(m, opts, complete=True)
    fresh = b2.imu_factor(k, moved)
    bias = gtsam.imuBias.ConstantBias(np.array([2e-4, -1e-4, 3e-4]), np.array([1e-7, 2e-7, -1e-7]))
    end = b2.preintegrate(k, moved).predict(gtsam.NavState(gtsam.Rot3(moved.C_eb), moved.r_e, moved.v_e), bias)
    vals = gtsam.Values()
    vals.insert(K.X(k - 1), gtsam.Pose3(gtsam.Rot3(moved.C_eb), moved.r_e))
    vals.insert(K.V(k - 1), moved.v_e)
    vals.insert(K.X(k), gtsam.Pose3(end.attitude(), end.position()))
    vals.insert(K.V(k), end.velocity())
    vals.insert(K.B(int(b.seg[k - 1])), bias)
    want = np.asarray(fresh.unwhitenedError(vals))
    np.testing.assert_allclose(want, 0.0, atol=1e-9)
    got = np.asarray(folded.unwhitenedError(vals)) - want
    off = np.abs(np.asarray(kept.unwhitenedError(vals)) - want)
    assert np.abs(got[:3]).max() < 1e-10 and np.abs(got[3:6]).max() < 5e-7 and np.abs(got[6:]).max() < 1e-6
    assert off[:3].max() > 1e-8 and off[3:6].max() > 5e-6 and off[6:].max() > 1e-5
    # Beyond the fold's reach: rebuilt in full, the factor as it was.
    far = Rotation.from_rotvec([0.0, 0.0, 2.0 * imu_rows.FOLD_MAX_ROTATION_RAD]).as_matrix()
    b3 = GraphBuilder(m, opts, complete=True, keep_fold_parts=True)
    f3 = b3.imu_factor(k, nav)
    assert k in b3._fold({k - 1: Nav(far @ nav.C_eb, nav.r_e, nav.v_e)}).tolist()
    np.testing.assert_array_equal(np.asarray(f3.unwhitenedError(vals)), np.asarray(kept.unwhitenedError(vals)))
