"""EKF baseline: Monte Carlo consistency, target convergence, bad input, CLI.

Statistical checks: seeds 1..RUNS (the tuning used seeds 1000-1011), RUNS = 24
by default (environment FGSAR_EKF_RUNS; 48 until 2026-12-16, halved for the suite's
five-minute budget: both pass at 24 and 48), the first 700 s of the U-2 mission
(both SAR collections, 375-435 s and 570-630 s, and 70 s after; the 1,200 s analysed window until
2026-12-16, shortened for the same budget, a CHOICE: environment FGSAR_EKF_WINDOW_S
restores it). Acceptance band for the ratio of the ensemble RMS error to the
RMS filter sigma: [0.7, 1.4] per axis (issue 4). The navigation ratio pools 24 runs
over 700 epochs (errors correlated over minutes: a few hundred independent
samples, a sampling spread of about 6 %), so a filter whose sigma is off by 1.5x
fails it; the target's, from one epoch per run, has a spread of about 14 %, and
its NEES is held to the chi-square 95 % band for 24 x 3 degrees of freedom.
"""

import dataclasses
import os

import numpy as np
import pytest

from analysis.metrics import consistency_ratio, nees, nees_band, run_errors
from fgsar.errors import FgsarError
from fgsar.estimators import ekf

RUNS = int(os.environ.get("FGSAR_EKF_RUNS", "24"))
RATIO_BAND = (0.7, 1.4)
WINDOW_S = float(os.environ.get("FGSAR_EKF_WINDOW_S", "700"))


@pytest.fixture(scope="module")
def window_scenario(u2_scenario):
    """The analysed window (the suite's scenario: collections at 2 Hz, ``conftest.thinned``)."""
    return u2_scenario.truncated(WINDOW_S)


@pytest.fixture(scope="module")
def mc(window_scenario):
    from fgsar.simulation.simulate import simulate

    cache, sims = {}, {}

    def get(receiver, options=None):
        """(RunErrors, Estimates) of the EKF with ``options`` (None: the default) on the receiver's
        RUNS missions (simulated once per receiver)."""
        key = (receiver, options)
        if key not in cache:
            if receiver not in sims:
                sims[receiver] = [simulate(window_scenario, receiver, seed) for seed in range(1, RUNS + 1)]
            got = sims[receiver]
            ests = ekf.run([m for m, _, _ in got]) if options is None else ekf.run([m for m, _, _ in got], options)
            cache[key] = [run_errors(e, t) for e, (_, t, _) in zip(ests, got)], ests
        return cache[key]

    return get


# One xdist group per receiver: its Monte Carlo fixture is computed once, by one worker.
RECEIVERS = [pytest.param(r, marks=pytest.mark.xdist_group(f"ekf-mc-{r}")) for r in ("sgps", "dgps", "cpgps")]


@pytest.mark.statistical
@pytest.mark.parametrize("receiver", RECEIVERS)
def test_navigation_consistency(mc, receiver):
    errs, _ = mc(receiver)
    for name, sig in (("position_n_m", "position_sigma_m"), ("velocity_n_mps", "velocity_sigma_mps")):
        e = np.stack([getattr(r, name) for r in errs])
        s = np.stack([getattr(r, sig) for r in errs])
        ratio = consistency_ratio(e, s)
        assert np.all((ratio >= RATIO_BAND[0]) & (ratio <= RATIO_BAND[1])), f"{receiver} {name}: {ratio}"


@pytest.mark.statistical
@pytest.mark.parametrize("receiver", RECEIVERS)
def test_target_consistency_and_nees(mc, receiver):
    errs, _ = mc(receiver)
    e = np.stack([r.target_n_m[-1, 0] for r in errs])[:, None]  # after both looks
    c = np.stack([r.target_cov_n_m2[-1, 0] for r in errs])[:, None]
    ratio = consistency_ratio(e, np.sqrt(np.diagonal(c, axis1=-2, axis2=-1)))
    assert np.all((ratio >= RATIO_BAND[0]) & (ratio <= RATIO_BAND[1])), f"{receiver} target: {ratio}"
    lo, hi = nees_band(RUNS, 3)
    mean_nees = nees(e, c).mean()
    assert lo <= mean_nees <= hi, f"{receiver} target NEES {mean_nees:.2f} outside [{lo:.2f}, {hi:.2f}]"


@pytest.mark.statistical
@pytest.mark.parametrize("receiver", RECEIVERS)
def test_paper_filter_is_not_over_confident_on_the_target(mc, receiver):
    """``ekf-paper`` on the same RUNS missions: its mean target NEES after both collections at or
    below the upper edge of the chi-square 95 % band (24 x 3 degrees of freedom), the rule its
    white range-error scale was tuned by (``benchmarks/tune_paper_conservative.py``, tuning seeds
    2000-2059 at the shipped collection rate; these seeds and the suite's thinned collections
    were not used there). One-sided: the reduced-order filter is allowed to be conservative."""
    errs, _ = mc(receiver, ekf.paper_options(receiver))
    e = np.stack([r.target_n_m[-1, 0] for r in errs])[:, None]
    c = np.stack([r.target_cov_n_m2[-1, 0] for r in errs])[:, None]
    hi = nees_band(RUNS, 3)[1]
    mean_nees = nees(e, c).mean()
    assert mean_nees <= hi, f"ekf-paper {receiver} target NEES {mean_nees:.2f} above {hi:.2f}"


@pytest.mark.statistical
@pytest.mark.parametrize("receiver", RECEIVERS)
def test_target_error_decreases_at_each_look(mc, receiver, window_scenario):
    errs, ests = mc(receiver)
    t = ests[0].time_s
    looks = window_scenario.sar.looks
    k_before = int(np.searchsorted(t, looks[0].time_s)) - 1
    k1 = int(np.searchsorted(t, looks[0].time_s + looks[0].dwell_s))  # after each collection's last sample
    k2 = int(np.searchsorted(t, looks[1].time_s + looks[1].dwell_s))
    rms = [np.sqrt(np.mean([np.sum(r.target_n_m[k, 0] ** 2) for r in errs])) for k in (k_before, k1, k2)]
    assert rms[0] > rms[1] > rms[2], rms


def test_batch_equals_single_runs(window_scenario):
    from fgsar.simulation.simulate import simulate

    short = window_scenario.truncated(200.0)
    ms = [simulate(short, "dgps", s)[0] for s in (7, 8)]
    both = ekf.run(ms)
    one = ekf.run(ms[1])
    np.testing.assert_allclose(both[1].position_e_m, one.position_e_m, atol=1e-6)
    np.testing.assert_allclose(both[1].position_cov_n_m2, one.position_cov_n_m2, rtol=1e-9, atol=1e-12)
    # INS 11, IMU biases 6, clock 2, one range-error state per satellite tracked, station
    # troposphere, SAR biases 4 (dr_CL, dC, dr_D, dF: one slot, reset per collection) + target 3.
    n_sats = np.unique(ms[1].gnss.sv_id[ms[1].gnss.sv_id > 0]).size
    assert n_sats > 4  # this window's 4 channels see more satellites than 4
    assert one.state_count == 11 + 6 + 2 + n_sats + 1 + 4 + 3


@pytest.mark.parametrize("receiver", ["sgps", "dgps"])
def test_a_satellite_keeps_its_range_error_when_it_changes_channel(window_scenario, receiver):
    """The correlated range errors belong to satellites, not channels: the same data with two
    satellites tracked in each other's channel from epoch 60 on give the same estimate (a
    per-channel state would restart both errors and move the solution by metres)."""
    from fgsar.simulation.simulate import simulate
    from tests.conftest import swap_channels

    m, _, _ = simulate(window_scenario.truncated(120.0), receiver, 11)
    a, b = ekf.run(m), ekf.run(swap_channels(m, 60, 0, 1))
    np.testing.assert_allclose(b.position_e_m, a.position_e_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.position_cov_n_m2, a.position_cov_n_m2, rtol=1e-6, atol=1e-9)


def test_imu_bias_variant(window_scenario):
    from analysis.metrics import run_errors
    from fgsar.simulation.simulate import simulate

    short = window_scenario.truncated(300.0)
    m, t, _ = simulate(short, "sgps", 3)
    base = ekf.run(m, ekf.white_bias_options())
    ext = ekf.run(m)  # the default: the full-order EKF
    assert ext.state_count == base.state_count + 6
    assert (ext.estimator, base.estimator) == ("ekf", "ekf-white-bias")
    assert ekf.run(m, ekf.EkfOptions(imu_bias_states=False)).estimator == "ekf-white-bias"
    e_base = np.sqrt(np.mean(run_errors(base, t).position_n_m ** 2))
    e_ext = np.sqrt(np.mean(run_errors(ext, t).position_n_m ** 2))
    assert e_ext < 2.0 * e_base


def test_bad_missions_are_rejected_with_the_record(window_scenario):
    from fgsar.simulation.simulate import simulate

    m, _, _ = simulate(window_scenario.truncated(100.0), "sgps", 1)
    dv = m.imu.dv_b_mps.copy()
    dv[42, 0] = np.nan
    with pytest.raises(FgsarError, match=r"/imu/dv_b_mps: non-finite value at record \(42, 0\)"):
        ekf.run(dataclasses.replace(m, imu=dataclasses.replace(m.imu, dv_b_mps=dv)))
    t = m.gnss.time_s.copy()
    t[5] = t[4]
    with pytest.raises(FgsarError, match="/gnss/time_s: times must increase strictly; record 5"):
        ekf.run(dataclasses.replace(m, gnss=dataclasses.replace(m.gnss, time_s=t)))
    sar = dataclasses.replace(m.sar, time_s=np.array([50.0]), target_id=np.array([3], np.int32),
                              range_m=np.array([4e4]), range_rate_mps=np.array([1.0]), collection_id=None)
    with pytest.raises(FgsarError, match="record 0 looks at target 3"):
        ekf.run(dataclasses.replace(m, sar=sar))


def test_estimate_command(tmp_path, capsys, window_scenario):
    from fgsar.cli import main
    from fgsar.data.estimate import read_estimate

    scen = tmp_path / "short.toml"
    from .conftest import SCENARIOS

    text = (SCENARIOS / "u2_racetrack.toml").read_text()
    scen.write_text(text)
    mfile, efile = tmp_path / "m.h5", tmp_path / "e.h5"
    assert main(["simulate", str(scen), "--receiver", "cpgps", "--seed", "4", "--out", str(mfile)]) == 0
    # A short recorded mission: cut the file's mission to 200 s through the API, as a user would write one.
    from fgsar.data.mission import read_mission, write_mission

    m = read_mission(mfile)
    n_imu = 20000
    cut = dataclasses.replace(
        m,
        imu=dataclasses.replace(m.imu, time_s=m.imu.time_s[: n_imu + 1], dtheta_b_rad=m.imu.dtheta_b_rad[:n_imu], dv_b_mps=m.imu.dv_b_mps[:n_imu]),
        baro=dataclasses.replace(m.baro, time_s=m.baro.time_s[:201], altitude_m=m.baro.altitude_m[:201]),
        gnss=dataclasses.replace(
            m.gnss, time_s=m.gnss.time_s[:201], sv_id=m.gnss.sv_id[:201],
            rover=dataclasses.replace(m.gnss.rover, **{f.name: getattr(m.gnss.rover, f.name)[:201] for f in dataclasses.fields(m.gnss.rover)}),
            base=dataclasses.replace(m.gnss.base, **{f.name: getattr(m.gnss.base, f.name)[:201] for f in dataclasses.fields(m.gnss.base)}),
        ),
        # The SAR samples inside the 200 s (none: the collections start at 375 s).
        sar=dataclasses.replace(m.sar, **{f.name: getattr(m.sar, f.name)[m.sar.time_s <= 200.0]
                                          for f in dataclasses.fields(m.sar)}),
    )
    write_mission(mfile, cut)
    assert main(["estimate", str(mfile), "--estimator", "ekf", "--out", str(efile)]) == 0
    est = read_estimate(efile)
    assert est.time_s.size == 201 and est.receiver == "cpgps" and est.estimator == "ekf"
    assert "ekf on" in capsys.readouterr().out
    assert main(["estimate", str(tmp_path / "none.h5"), "--out", str(efile)]) == 2


@pytest.mark.parametrize("receiver, states", [("sgps", 18), ("dgps", 18), ("cpgps", 20)])
def test_paper_configuration_has_the_papers_state_counts(window_scenario, receiver, states):
    from fgsar.simulation.simulate import simulate

    m, t, _ = simulate(window_scenario.truncated(60.0), receiver, 2)
    est = ekf.run(m, ekf.paper_options(receiver))  # 11 INS + 2 clock / 4 ambiguities + 5 SAR
    assert est.state_count == states
    err = run_errors(est, t)
    assert np.all(np.isfinite(err.position_n_m))


@pytest.mark.parametrize("form", ["scaled", "added"])
def test_the_prediction_widening_brings_the_nis_to_its_mean(form):
    """``Updates._inflated`` at a majority failure, both ``EkfOptions.prediction_inflation``
    forms, on a random positive-definite P (seed 41) of the sgps layout: the widened update's NIS
    equals the row count (to the bisection's tolerance), P stays positive definite and the
    un-widened states' block is untouched; "scaled" keeps the correlation coefficients of the
    widened states with the rest, "added" keeps their covariances (so the coefficients shrink)."""
    from types import SimpleNamespace

    from fgsar.estimators.ekf.layout import _Layout
    from fgsar.estimators.ekf.updates import Updates
    from fgsar.models.noise import RECEIVERS

    rng = np.random.default_rng(41)
    L = _Layout(RECEIVERS["sgps"], 6, 1, True, True, True, 6)
    A = rng.normal(size=(L.n, L.n))
    P = (A @ A.T / L.n + 0.1 * np.eye(L.n))[None]
    H = rng.normal(size=(1, 6, L.n))
    Rm = np.eye(6)[None]
    S = H @ P @ np.swapaxes(H, -1, -2) + Rm
    y = (np.linalg.cholesky(S[0]) @ rng.normal(size=6) * 8.0)[None]  # an innovation far over the gate
    me = SimpleNamespace(L=L, opt=ekf.EkfOptions(prediction_inflation=form))
    Pw, coast = Updates._inflated(me, P, y, H, Rm, np.array([True]))
    Pw = Pw[0]
    assert not coast.any()
    Sw = H[0] @ Pw @ H[0].T + Rm[0]
    assert y[0] @ np.linalg.solve(Sw, y[0]) == pytest.approx(6.0, rel=1e-6)
    assert np.all(np.linalg.eigvalsh(Pw) > 0)
    wide = np.zeros(L.n, bool)
    for sl in (L.p, L.v, L.psi, L.clock):
        wide[sl] = True
    rest = ~wide
    np.testing.assert_array_equal(Pw[np.ix_(rest, rest)], P[0][np.ix_(rest, rest)])
    cross, cross0 = Pw[np.ix_(wide, rest)], P[0][np.ix_(wide, rest)]
    if form == "added":
        np.testing.assert_array_equal(cross, cross0)
    else:
        corr = cross / np.sqrt(np.outer(np.diag(Pw)[wide], np.diag(Pw)[rest]))
        corr0 = cross0 / np.sqrt(np.outer(np.diag(P[0])[wide], np.diag(P[0])[rest]))
        np.testing.assert_allclose(corr, corr0, rtol=1e-12)
    assert np.all(np.diag(Pw)[wide] > 1.5 * np.diag(P[0])[wide])


def test_an_unknown_prediction_widening_is_refused(window_scenario):
    from fgsar.simulation.simulate import simulate

    mission, _, _ = simulate(window_scenario, "sgps", 41)
    with pytest.raises(FgsarError, match="prediction_inflation must be 'scaled', 'added', 'added-coast' or 'by-receiver'"):
        ekf.run(mission, ekf.EkfOptions(prediction_inflation="multiplied"))


def test_the_fed_back_slip_reference_counts_no_correction_as_motion():
    """``EkfOptions.slip_reference``: the slip test's reference moved by every correction fed back
    since the previous epoch measures the mechanization's motion alone. The paper's reduced filter
    on a clean cpgps mission (the U-2 scenario cut at 300 s, seed 43; the simulation has no slips):
    measured, the "corrected" reference (the default, ``benchmarks/probe_slip_reference.py``)
    restarts ambiguities at epochs 15, 44, 68 and 74, where its baro and SAR corrections are taken
    for motion; "fed-back" restarts none. An unknown reference is refused."""
    from fgsar.estimators.ekf.filter import _Filter
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    from .conftest import SCENARIOS

    scen = load_scenario(SCENARIOS / "u2_racetrack.toml").truncated(300.0)
    mission, _, _ = simulate(scen, "cpgps", 43)
    restarts = {}
    for ref in ("corrected", "fed-back"):
        filt = _Filter([mission], ekf.paper_options("cpgps", slip_reference=ref))
        filt.run()
        restarts[ref] = [k for k, _, _ in filt.slips]
    assert len([k for k in restarts["corrected"] if k > 10]) >= 2
    assert restarts["fed-back"] == []
    with pytest.raises(FgsarError, match="slip_reference must be 'corrected' or 'fed-back'"):
        ekf.run(mission, ekf.EkfOptions(slip_reference="previous"))


def test_a_dgps_ekf_widens_an_imu_fault_as_added_process_noise():
    """``prediction_inflation="by-receiver"`` (the default) widens a dgps prediction by adding the
    fault's process noise (``PREDICTION_INFLATION_BY_RECEIVER``, by the pre-registered
    ``benchmarks/probe_fault_inflation_differential.py``). Ten accelerometer-x increments +0.2 m/s
    (under the spike floors) at 300 s of the gross-error mission (U-2 600 s, SAR thinned by 5),
    seed 42: measured, mean position NEES from 310 s 9.13 against 30.25 with "scaled" (clean
    5.13), RMS 3.12 against 3.35 m. Bounds: the default's answer is "added"'s to the bit, its NEES
    under half of "scaled"'s, its RMS at most 1.05 times. Every receiver has a form (and a
    (filter, receiver) entry of ``PREDICTION_INFLATION_BY_FILTER`` one of the forms). With the IMU
    watch off: on by default for dgps since ``benchmarks/probe_ekf_imu_replay.py``, it finds this
    burst and replays it before the widening's form matters (mean NEES 5.81 with either form)."""
    from benchmarks.probe_ekf_fault_inflation import _burst, _figures
    from fgsar.estimators.ekf.options import PREDICTION_INFLATION_BY_FILTER, PREDICTION_INFLATION_BY_RECEIVER
    from fgsar.models.noise import RECEIVERS
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    from .conftest import SCENARIOS

    assert set(PREDICTION_INFLATION_BY_RECEIVER) == set(RECEIVERS)
    assert set(PREDICTION_INFLATION_BY_RECEIVER.values()) <= {"scaled", "added", "added-coast"}
    assert {rx for _, rx in PREDICTION_INFLATION_BY_FILTER} <= set(RECEIVERS)
    assert set(PREDICTION_INFLATION_BY_FILTER.values()) <= {"scaled", "added", "added-coast"}

    scen = load_scenario(SCENARIOS / "u2_racetrack.toml").sar_thinned(5).truncated(600.0)
    mission, truth, _ = simulate(scen, "dgps", 42)
    burst = _burst(mission, 0.2)
    default = ekf.run(burst, ekf.EkfOptions(imu_watch_span_s=None))
    added, scaled = (ekf.run(burst, ekf.EkfOptions(prediction_inflation=f, imu_watch_span_s=None)) for f in ("added", "scaled"))
    np.testing.assert_array_equal(default.position_e_m, added.position_e_m)
    d, s = _figures(default, truth), _figures(scaled, truth)
    assert d["nees_window"] < 0.5 * s["nees_window"]
    assert d["pos_sq_m2"] ** 0.5 <= 1.05 * s["pos_sq_m2"] ** 0.5


def test_a_widening_that_cannot_explain_the_update_coasts():
    """``prediction_inflation="added-coast"``: where even the largest widening of the navigation
    and clock states (sigmas times 1,000) leaves the NIS over the row count, the run is not
    widened and is flagged to coast (its rows left out by ``_update``). Random P (seed 42, the sgps
    layout); rows that see only the other states (the widened states' columns of H zero) with an
    innovation far over the gate: coast, P untouched; the same rows seeing the navigation states:
    widened, no coast."""
    from types import SimpleNamespace

    from fgsar.estimators.ekf.layout import _Layout
    from fgsar.estimators.ekf.updates import Updates
    from fgsar.models.noise import RECEIVERS

    rng = np.random.default_rng(42)
    L = _Layout(RECEIVERS["sgps"], 6, 1, True, True, True, 6)
    A = rng.normal(size=(L.n, L.n))
    P = (A @ A.T / L.n + 0.1 * np.eye(L.n))[None]
    wide = np.zeros(L.n, bool)
    for sl in (L.p, L.v, L.psi, L.clock):
        wide[sl] = True
    me = SimpleNamespace(L=L, opt=ekf.EkfOptions(prediction_inflation="added-coast"))
    H = rng.normal(size=(1, 6, L.n))
    Rm = np.eye(6)[None]
    for sees_navigation in (False, True):
        Hs = H if sees_navigation else np.where(wide, 0.0, H)
        S = Hs @ P @ np.swapaxes(Hs, -1, -2) + Rm
        y = (np.linalg.cholesky(S[0]) @ rng.normal(size=6) * 8.0)[None]
        Pw, coast = Updates._inflated(me, P, y, Hs, Rm, np.array([True]))
        assert coast[0] == (not sees_navigation)
        if sees_navigation:
            assert np.all(np.diag(Pw[0])[wide] > np.diag(P[0])[wide])
        else:
            np.testing.assert_array_equal(Pw, P)
