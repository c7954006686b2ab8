"""``fgsar compare``: one Mission, several estimators, one page (issue 22).

The page is opened in headless Chromium as in ``test_report``; its numbers are checked against
the estimators run here on the same Mission.
"""

from __future__ import annotations

import dataclasses
import re

import h5py
import numpy as np
import pytest

from analysis.metrics import run_errors
from fgsar.cli import main
from fgsar.data.mission import read_mission, write_mission, write_truth
from fgsar.estimators import ekf
from fgsar.units import FT_M

from .test_report import _page_check

pytestmark = pytest.mark.xdist_group("compare")  # one worker simulates the shared mission


@pytest.fixture(scope="module")
def files(tmp_path_factory, u2_scenario):
    """sgps, seed 51, 90 s, one collection of 21 samples at 60-70 s: the Mission and its Truth."""
    from fgsar.simulation.simulate import simulate

    s = u2_scenario.truncated(90.0)
    look = dataclasses.replace(u2_scenario.sar.looks[0], time_s=60.0, count=21, interval_s=0.5)
    mission, truth, _ = simulate(dataclasses.replace(s, sar=dataclasses.replace(s.sar, looks=(look,))), "sgps", 51)
    d = tmp_path_factory.mktemp("compare")
    write_mission(d / "m.h5", mission)
    write_truth(d / "t.h5", truth)
    return d, mission, truth


def _rows(html):
    table = re.search(r"<table>(.*?)</table>", html, re.S).group(1)
    rows = re.findall(r"<tr>(.*?)</tr>", table, re.S)
    return [re.findall(r"<td>(.*?)</td>", r, re.S) for r in rows[1:]]


def test_compare_without_truth_writes_a_complete_page(files, tmp_path, capsys):
    d, mission, _ = files
    assert main(["compare", str(d / "m.h5"), "--estimators", "ekf,batch,isam2", "--out", str(tmp_path / "c")]) == 0
    page = tmp_path / "c" / "compare.html"
    html = page.read_text()
    rows = _rows(html)
    assert [r[0] for r in rows] == ["ekf", "batch", "isam2", "isam2-smoothed"]
    assert "position RMS" not in html  # no truth, no errors
    check = _page_check(page)
    assert check["broken"] == "" and int(check["images"]) == 4  # trajectory, targets, NIS, compute time
    assert int(check["tables"]) == 1 and int(check["empty-tables"]) == 0
    # The page's consistency figures are the estimators' own (the EKF's, recomputed here).
    e = ekf.run(mission)
    assert rows[0][4] == f"{e.chi2_per_dof:.3f}" and int(rows[0][6]) == e.rejected_measurements
    assert "chi2/dof" in capsys.readouterr().out


def test_compare_with_truth_reports_the_errors(files, tmp_path):
    d, mission, truth = files
    assert main(["compare", str(d / "m.h5"), "--truth", str(d / "t.h5"), "--estimators", "ekf,ekf-paper",
                 "--out", str(tmp_path / "c")]) == 0
    page = tmp_path / "c" / "compare.html"
    rows = _rows(page.read_text())
    r = run_errors(ekf.run(mission), truth)
    rms = float(np.sqrt(np.mean(np.sum(r.position_n_m**2, axis=1))))
    te = float(np.linalg.norm(r.target_n_m[-1, 0]))
    assert rows[0][9] == f"{rms / FT_M:.2f} ft ({rms:.2f} m)"  # feet first, as in the study report
    assert rows[0][11] == f"{te / FT_M:.2f} ft ({te:.2f} m)"
    check = _page_check(page)
    assert check["broken"] == "" and int(check["empty-tables"]) == 0


def _write_by_hand(path, m):
    """A Mission written with h5py from the table in docs/mission-format.md, not by fgsar."""
    with h5py.File(path, "w") as h5:
        h5.attrs.update({"fgsar_format": "mission", "format_version": 1, "name": "hand-made",
                         "receiver": m.receiver, "start_time_utc": m.start_time_utc})
        h5["imu/time_s"], h5["imu/dtheta_b_rad"], h5["imu/dv_b_mps"] = m.imu.time_s, m.imu.dtheta_b_rad, m.imu.dv_b_mps
        h5["baro/time_s"], h5["baro/altitude_m"] = m.baro.time_s, m.baro.altitude_m
        h5["gnss/time_s"], h5["gnss/sv_id"] = m.gnss.time_s, m.gnss.sv_id
        for name in ("pseudorange_m", "carrier_phase_m", "sv_position_e_m"):
            h5[f"gnss/rover/{name}"] = getattr(m.gnss.rover, name)
        for name in ("time_s", "target_id", "range_m", "range_rate_mps", "collection_id"):
            h5[f"sar/{name}"] = getattr(m.sar, name)
        for name in ("target_id", "position_e_m", "covariance_e_m2", "terrain_height_m", "terrain_height_sigma_m"):
            h5[f"targets/{name}"] = getattr(m.targets, name)
        h5.create_group("alignment").attrs["time_s"] = m.alignment.time_s
        for name in ("position_e_m", "velocity_e_mps", "C_eb", "position_sigma_m", "velocity_sigma_mps",
                     "attitude_sigma_rad"):
            h5[f"alignment/{name}"] = getattr(m.alignment, name)
        spec = h5.create_group("spec")
        for f in dataclasses.fields(m.spec):
            value = getattr(m.spec, f.name)
            if np.ndim(value):
                spec[f.name] = value  # the two lever arms
            else:
                spec.attrs[f.name] = value


def test_compare_reads_a_mission_written_by_hand(files, tmp_path):
    d, mission, _ = files
    path = tmp_path / "hand.h5"
    _write_by_hand(path, mission)
    np.testing.assert_array_equal(read_mission(path).gnss.rover.pseudorange_m, mission.gnss.rover.pseudorange_m)
    assert main(["compare", str(path), "--estimators", "ekf", "--out", str(tmp_path / "c")]) == 0
    check = _page_check(tmp_path / "c" / "compare.html")
    assert check["broken"] == "" and int(check["images"]) == 4


def test_compare_refuses_bad_input_with_one_line(files, tmp_path, capsys):
    d, _, _ = files
    (tmp_path / "file").write_text("x")
    cases = [
        (["compare", str(d / "m.h5"), "--out", str(tmp_path / "file")], "is a file; expected a directory"),
        (["compare", str(d / "t.h5"), "--out", str(tmp_path / "c")], "fgsar_format"),
        (["compare", str(d / "m.h5"), "--truth", str(d / "m.h5"), "--out", str(tmp_path / "c")], "fgsar_format"),
        (["compare", str(d / "m.h5"), "--estimators", "ekf,kalman", "--out", str(tmp_path / "c")], "unknown estimator kalman"),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert not (tmp_path / "c").exists()


def test_consistency_line_reads_its_figure_against_the_band():
    """The truth-free line: above, inside and below the 95 % band of chi2/dof (10,000 dof: band
    0.972-1.028), each with its own reading; below names the code sigma's white equivalent, the
    cause measured on clean data (benchmarks/dev_chi2_by_kind.py)."""
    from types import SimpleNamespace

    from fgsar.data.estimate import Estimate

    def line(chi2):
        return Estimate.consistency_line(SimpleNamespace(chi2_dof=10_000, chi2_per_dof=chi2, rejected_measurements=2,
                                                        rejected_by_kind="", estimator="ekf"))

    assert "ABOVE its band" in line(1.1) and "do not trust the sigmas" in line(1.1)
    assert "inside its band" in line(1.0)
    assert "below its band" in line(0.8) and "white-equivalent" in line(0.8)
    # The paper's filter names its own cause (its white stand-in for the range errors), the others do not.
    paper = Estimate.consistency_line(SimpleNamespace(chi2_dof=10_000, chi2_per_dof=0.5, rejected_measurements=0,
                                                      rejected_by_kind="", estimator="ekf-paper"))
    assert "stand-in for the range errors" in paper and "stand-in" not in line(0.8)
    assert "0.972-1.028" in line(1.0) and line(1.0).endswith("2 measurements rejected as gross errors")
    assert Estimate.consistency_line(SimpleNamespace(chi2_dof=0, chi2_per_dof=float("nan"), rejected_measurements=0,
                                                     rejected_by_kind="", estimator="ekf")).startswith("no consistency figure")
    kinds = Estimate.consistency_line(SimpleNamespace(chi2_dof=10_000, chi2_per_dof=1.0, rejected_measurements=11,
                                                      rejected_by_kind="imu 1, sar 10", estimator="batch"))
    assert kinds.endswith("11 measurements rejected as gross errors (imu 1, sar 10)"), kinds
