"""Integer ambiguity resolution: LAMBDA itself, and fixing in the graph estimators."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from fgsar.estimators import ambiguity as A

from .conftest import SCENARIOS


def _random_problem(rng, n, correlated):
    M = rng.normal(size=(n, n)) * rng.uniform(0.05, 2.0)
    Q = M @ M.T + 1e-3 * np.eye(n)
    if correlated:  # the GNSS case: ambiguities strongly correlated through the position
        u = rng.normal(size=n)
        Q += 50.0 * np.outer(u, u)
    return rng.normal(size=n) * 30.0, Q


def test_lambda_finds_the_integer_least_squares_solution():
    """Seed 0, 200 problems of 1-4 ambiguities: LAMBDA's best and second-best are at least as
    close as the best and second-best of an exhaustive search of a box around the rounded
    float, and their distances are what they claim (exact to 1e-9 relative)."""
    rng = np.random.default_rng(0)
    for trial in range(200):
        n = int(rng.integers(1, 5))
        a, Q = _random_problem(rng, n, trial % 3 == 0)
        cands, dist, Z, _ = A.lambda_search(a, Q)
        Qi = np.linalg.inv(Q)
        q = lambda z, a=a, Qi=Qi: (z - a) @ Qi @ (z - a)  # noqa: E731
        assert np.allclose(dist, [q(cands[:, 0]), q(cands[:, 1])], rtol=1e-9, atol=1e-12)
        assert not np.array_equal(cands[:, 0], cands[:, 1])
        span = {1: 12, 2: 10, 3: 6, 4: 4}[n]
        grid = np.round(a) + np.array(list(itertools.product(range(-span, span + 1), repeat=n)), dtype=float)
        d = grid - a
        box = np.sort(np.einsum("ki,ij,kj->k", d, Qi, d))  # every candidate of the box at once
        assert dist[0] <= box[0] * (1 + 1e-9) + 1e-12, trial
        assert dist[1] <= box[1] * (1 + 1e-9) + 1e-12, trial
        assert np.allclose(Z, np.round(Z)) and abs(round(np.linalg.det(Z))) == 1  # unimodular


def test_decorrelation_reduces_the_ambiguity_correlation():
    rng = np.random.default_rng(1)
    a, Q = _random_problem(rng, 4, True)
    L, d = A.ldl(Q)
    assert np.allclose(L.T @ np.diag(d) @ L, Q)
    Z = A.reduction(L, d)
    assert np.all(np.abs(np.tril(L, -1)) <= 0.5 + 1e-12)  # size-reduced
    Qz = Z.T @ Q @ Z
    corr = lambda S: np.abs(S / np.sqrt(np.outer(np.diag(S), np.diag(S))) - np.eye(len(S))).max()  # noqa: E731
    assert corr(Qz) < corr(Q)
    assert np.prod(np.diag(Qz)) < np.prod(np.diag(Q))


def test_resolve_fixes_precise_floats_and_refuses_poor_ones():
    """Seed 2, 300 draws of 5 ambiguities around known integers with a correlated covariance.
    Precise (per-ambiguity sigma about 0.05 cycles): at least 99 % of draws fixed in full and
    every fixed integer right. Poor (sigma about 0.7 cycles): at most 5 % of fixes accepted,
    and no accepted fix wrong in more than 1 % of draws."""
    rng = np.random.default_rng(2)
    n = 5
    u = rng.normal(size=(n, n))
    base = u @ u.T / n + np.eye(n)
    for scale, min_fixed, max_fixed in ((0.05**2, 0.99, 1.0), (0.7**2, 0.0, 0.05)):
        Q = scale * base / np.mean(np.diag(base))
        Lc = np.linalg.cholesky(Q)
        fixed = wrong = 0
        for _ in range(300):
            truth = rng.integers(-500, 500, size=n)
            fix = A.resolve(truth + Lc @ rng.normal(size=n), Q, partial=False)
            if fix.fixed:
                fixed += 1
                wrong += int(not np.array_equal(fix.integers, truth))
        assert min_fixed * 300 <= fixed <= max_fixed * 300
        assert wrong <= 3


def test_partial_fix_is_a_set_of_integer_combinations():
    rng = np.random.default_rng(3)
    truth = rng.integers(-50, 50, size=4)
    Q = np.diag([4.0, 1e-3, 2e-3, 1.5e-3])  # one ambiguity poorly known, three precisely
    fix = A.resolve(truth + np.array([1.7, 0.01, -0.02, 0.03]), Q)
    assert fix.fixed and not fix.full
    assert np.array_equal(fix.combinations @ truth, fix.integers)


def test_lambda_rejects_bad_input():
    with pytest.raises(ValueError, match="not finite"):
        A.lambda_search([np.nan, 1.0], np.eye(2))
    with pytest.raises(np.linalg.LinAlgError):
        A.lambda_search([0.3, 1.0], np.array([[1.0, 2.0], [2.0, 1.0]]))


# --------------------------------------------------------------- in the graph
def _correct(est, mission, truth):
    """Fixed epochs, and those whose every fixed double difference (against the epoch's first
    tracked channel) is within 0.05 cycles of the true integer."""
    sd = truth.gnss_ambiguity_cycles - truth.base_ambiguity_cycles
    fixed = np.flatnonzero(est.ambiguity_fixed)
    right = 0
    for k in fixed:
        tracked = np.flatnonzero(mission.gnss.sv_id[k] > 0)
        ref, others = tracked[0], tracked[1:]
        err = est.ambiguity_dd_cycles[k, others] - (sd[k, others] - sd[k, ref])
        right += int(np.all(np.abs(err) < 0.05))
    return fixed.size, right


def _rms(est, truth):
    i = np.searchsorted(truth.nav_time_s, est.time_s)
    return np.sum((est.position_e_m - truth.nav_position_e_m[i]) ** 2, axis=1)


@pytest.fixture(scope="module")
def rtk_runs():
    """The favourable scenario (all in view, quiet atmosphere), 300 s, seeds 31 and 32."""
    from fgsar.estimators import ekf, graph
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(SCENARIOS / "u2_racetrack_rtk.toml").truncated(300.0)
    fix = dataclasses.replace(graph.GraphOptions(), fix_ambiguities=True)
    runs = []
    for seed in (31, 32):
        mission, truth, _ = simulate(scen, "cpgps", seed)
        init = ekf.run(mission)
        runs.append((mission, truth, graph.batch(mission, init=init), graph.batch(mission, fix, init=init)))
    return runs


@pytest.mark.xdist_group("ambiguity-rtk")  # shares the module fixture rtk_runs
def test_batch_fixes_right_integers_and_beats_the_float_solution(rtk_runs):
    """Seeds 31-32, 300 s each, u2_racetrack_rtk: at least half the epochs fixed, at least 99 % of
    fixed epochs with every integer right, and the fixed solution's pooled aircraft position RMS
    at least 3 times below the float solution's on the same missions (the issue's figure).
    Measured 2026-12-14: all 602 epochs fixed and right, fixed 1.08 cm against float 5.86 cm,
    5.4x (2.96x before the atmospheric residuals were scaled with the baseline)."""
    n_epochs = n_fixed = n_right = 0
    se_float, se_fixed = [], []
    for mission, truth, float_est, fixed_est in rtk_runs:
        assert float_est.ambiguity_fixed is None
        f, r = _correct(fixed_est, mission, truth)
        n_epochs += fixed_est.time_s.size
        n_fixed += f
        n_right += r
        se_float.append(_rms(float_est, truth))
        se_fixed.append(_rms(fixed_est, truth))
    assert n_fixed >= 0.5 * n_epochs
    assert n_right >= 0.99 * n_fixed
    rms_float = np.sqrt(np.mean(np.concatenate(se_float)))
    rms_fixed = np.sqrt(np.mean(np.concatenate(se_fixed)))
    assert rms_fixed * 3.0 <= rms_float, (rms_fixed, rms_float)


@pytest.mark.xdist_group("ambiguity-rtk")  # shares the module fixture rtk_runs
def test_isam2_fixes_online_and_its_smoothed_fix_equals_batch(rtk_runs):
    """Seed 32: iSAM2's online fixes are right in at least 99 % of fixed epochs; its smoothed
    solution and the batch smoother both fix every epoch, and agree within 1 cm."""
    from fgsar.estimators import graph

    mission, truth, _, batch_fixed = rtk_runs[1]
    online, smoothed = graph.isam2(mission, dataclasses.replace(graph.GraphOptions(), fix_ambiguities=True))
    f, r = _correct(online, mission, truth)
    assert f > 0 and r >= 0.99 * f
    assert not online.ambiguity_fixed[0]  # the first epoch cannot be fixed: the floats start at code level
    # Both whole-mission solutions fix every epoch (measured: all 301), so they hold the same
    # integer constraints and must agree.
    assert smoothed.ambiguity_fixed.all() and batch_fixed.ambiguity_fixed.all()
    assert np.max(np.linalg.norm(smoothed.position_e_m - batch_fixed.position_e_m, axis=1)) < 0.01


def test_paper_receiver_does_not_fix_wrong_integers():
    """Seed 31, the paper's four-channel receiver and atmosphere, 300 s: the float double
    differences have sigmas of cycles, so LAMBDA's success rate is below the acceptance floor
    and nothing is fixed; what the batch smoother accepts (nothing) is right. The test fails if
    LAMBDA was never tried, if it reports a success rate at the floor or above, or if anything
    is fixed on the whole-mission solution."""
    from fgsar.estimators import ambiguity, ekf, graph
    from fgsar.estimators.graph.solve import _solve_whole
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    mission, truth, _ = simulate(load_scenario(SCENARIOS / "u2_racetrack.toml").truncated(300.0), "cpgps", 31)
    opts = dataclasses.replace(graph.GraphOptions(), fix_ambiguities=True)
    init = ekf.run(mission)
    mg = graph.build(mission, init, opts)
    values, _, _ = _solve_whole(mg.graph, mg.initial, opts)
    _, flags, fixer = graph.resolve_ambiguities(mg.graph, values, mg.builder, opts)
    assert fixer.last is not None
    assert fixer.last.success_rate < ambiguity.MIN_SUCCESS_RATE and not fixer.last.fixed
    assert not flags.any()
    est = graph.batch(mission, opts, init=init)
    f, r = _correct(est, mission, truth)
    assert f == 0 and r == f


@pytest.mark.xdist_group("ambiguity-rtk")  # shares the module fixture rtk_runs
def test_fixed_estimate_file_round_trip_and_cli(rtk_runs, tmp_path, capsys):
    """The per-epoch fixed flags and double differences survive the Estimate file; the CLI
    refuses --fix-ambiguities where it has no meaning, with one clear line."""
    from fgsar.cli import main
    from fgsar.data.estimate import read_estimate, write_estimate
    from fgsar.data.mission import write_mission
    from fgsar.estimators import ekf

    mission, _, _, fixed = rtk_runs[0]
    write_estimate(tmp_path / "e.h5", fixed)
    back = read_estimate(tmp_path / "e.h5")
    assert np.array_equal(back.ambiguity_fixed, fixed.ambiguity_fixed)
    assert np.array_equal(back.ambiguity_dd_cycles, fixed.ambiguity_dd_cycles, equal_nan=True)
    write_estimate(tmp_path / "f.h5", ekf.run(mission))
    assert read_estimate(tmp_path / "f.h5").ambiguity_fixed is None
    write_mission(tmp_path / "m.h5", mission)
    for est in ("ekf", "fixed-lag"):
        code = main(["estimate", str(tmp_path / "m.h5"), "--estimator", est, "--fix-ambiguities",
                     "--out", str(tmp_path / "x.h5")])
        assert code == 2 and not (tmp_path / "x.h5").exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("fgsar: error: --fix-ambiguities") for line in err)
