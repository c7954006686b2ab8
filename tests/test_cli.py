import csv
import subprocess
import sys

import pytest

from fgsar.cli import PROFILE_COLUMNS, main

from .conftest import SCENARIOS

GOOD = (SCENARIOS / "u2_racetrack.toml").read_text()


def _run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_help_lists_commands(capsys):
    code, out, _ = _run(["--help"], capsys)
    assert code == 0
    assert "profile" in out


def test_profile_writes_csv_and_plot(tmp_path, capsys):
    csv_path, png_path = tmp_path / "truth.csv", tmp_path / "p.png"
    code, out, err = _run(
        [
            "profile",
            str(SCENARIOS / "u2_racetrack.toml"),
            "--rate", "0.5",
            "--out", str(csv_path),
            "--plot", str(png_path),
        ],
        capsys,
    )
    assert code == 0, err
    with open(csv_path) as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == PROFILE_COLUMNS
    assert len(rows) == 1 + 1851
    assert float(rows[-1][0]) == pytest.approx(3700.0)
    assert float(rows[1][4]) == pytest.approx(35.0)
    assert float(rows[1][6]) == pytest.approx(65000 * 0.3048)
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert list(tmp_path.glob("*.part")) == []


def _scenario(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "edit, expected",
    [
        (lambda s: s.replace('type = "climb"', 'type = "loop"'), "segment[8].type"),
        (lambda s: s.replace("duration_s = 310.0", "duration_s = -310.0"), "segment[0].duration_s"),
        (lambda s: s.replace("latitude_deg = 35.0", "latitude_deg = 95.0"), "initial.latitude_deg"),
        (lambda s: s.replace("altitude_ft = 65000.0", "altitude = 65000.0"), "the unit is missing"),
        (lambda s: s.replace("speed_mps = 183.0", "speed_mps = 183.0\nspeeed_mps = 1.0"), "unknown key"),
        (lambda s: s.replace("format_version = 1", "format_version = 7"), "format_version"),
        (lambda s: s.replace("[initial]", "[initial"), "not valid TOML"),
        (lambda s: s.replace("window_end_s = 1200.0", "window_end_s = 9000.0"), "window_end"),
        # Bounds on what would make the work or the memory explode (issue 21's probe), each named:
        (lambda s: s.replace("duration_s = 310.0", "duration_s = 1e12", 1), "expected at most 100000 s"),
        (lambda s: s.replace("speed_mps = 183.0", "speed_mps = 1e30", 1), "initial.speed_mps: expected at most 1000"),
        (lambda s: s.replace("heading_change_deg = 180.0", "heading_change_deg = 1e6", 1), "heading_change_deg"),
        (lambda s: s.replace("turn_rate_dps = 1.5", "turn_rate_dps = 1e-12", 1), "turn_rate_dps: expected at least"),
        (lambda s: s.replace("rate_hz = 100.0", "rate_hz = 1e6", 1), "imu.rate_hz: expected at most 2000"),
    ],
)
def test_bad_scenarios_give_one_clear_line(tmp_path, capsys, edit, expected):
    path = _scenario(tmp_path, edit(GOOD))
    out_csv = tmp_path / "out.csv"
    code, out, err = _run(["profile", str(path), "--out", str(out_csv)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("fgsar: error: ")
    assert str(path) in lines[0]
    assert expected in lines[0]
    assert "Traceback" not in err
    assert not out_csv.exists()


def test_missing_file_and_bad_flag(tmp_path, capsys):
    code, _, err = _run(["profile", str(tmp_path / "nope.toml")], capsys)
    assert code == 2 and "file not found" in err and str(tmp_path / "nope.toml") in err
    code, _, err = _run(["profile", str(SCENARIOS / "u2_racetrack.toml"), "--rate", "-1"], capsys)
    assert code == 2 and "--rate" in err
    code, _, err = _run(["profile", str(SCENARIOS / "u2_racetrack.toml"), "--rate", "1e9"], capsys)
    assert code == 2 and "--rate" in err and "at most 1000 Hz" in err
    code, _, err = _run(["nosuchcommand"], capsys)
    assert code == 2


def test_a_renamed_estimator_is_refused_saying_what_it_is_now(tmp_path, capsys):
    """``ekf-full`` (the full-order EKF's name until 2026-12-17) is refused by ``estimate`` and
    ``study`` with one line naming today's ``ekf``; an unknown name lists the estimators."""
    for argv in (["estimate", str(tmp_path / "m.h5"), "--estimator", "ekf-full", "--out", str(tmp_path / "e.h5")],
                 ["study", str(SCENARIOS / "u2_racetrack.toml"), "--estimators", "ekf-full,batch", "--out",
                  str(tmp_path / "s")]):
        code, _, err = _run(argv, capsys)
        assert code == 2 and "ekf-full: the full-order EKF is 'ekf'" in err and len(err.strip().splitlines()) == 1
    code, _, err = _run(["estimate", str(tmp_path / "m.h5"), "--estimator", "ekff", "--out", str(tmp_path / "e.h5")], capsys)
    assert code == 2 and "unknown estimator ekff; expected some of ekf,ekf-white-bias,ekf-paper" in err
    assert not (tmp_path / "s").exists() and not (tmp_path / "e.h5").exists()


def test_console_script_exit_status(tmp_path):
    # The installed entry point, as a user runs it: non-zero exit, no traceback.
    proc = subprocess.run(
        [sys.executable, "-m", "fgsar.cli", "profile", str(tmp_path / "missing.toml")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1


def _short_scenario(tmp_path):
    """A copy of the U-2 scenario in tmp_path (the tests try to overwrite it)."""
    path = tmp_path / "s.toml"
    path.write_text(GOOD)
    return path


@pytest.mark.parametrize("case", ["estimate-out-is-mission", "estimate-two-outs-same", "simulate-truth-is-out",
                                  "profile-out-is-scenario", "out-is-a-directory", "out-folder-missing"])
def test_an_output_cannot_destroy_an_input_or_another_output(tmp_path, capsys, case):
    """Each case: status 2, one line naming the option, the inputs byte-for-byte unchanged and
    no output file written."""
    scen = _short_scenario(tmp_path)
    mission = tmp_path / "m.h5"
    mission.write_bytes(b"not read: the paths are checked before any input is")
    before = {p: p.read_bytes() for p in (scen, mission)}
    (tmp_path / "dir").mkdir()
    argv, option = {
        "estimate-out-is-mission": (["estimate", str(mission), "--out", str(mission)], "--out"),
        "estimate-two-outs-same": (["estimate", str(mission), "--estimator", "isam2", "--out", str(tmp_path / "e.h5"),
                                    "--smoothed-out", str(tmp_path / "e.h5")], "--smoothed-out"),
        "simulate-truth-is-out": (["simulate", str(scen), "--receiver", "sgps", "--seed", "1",
                                   "--out", str(tmp_path / "x.h5"), "--truth", str(tmp_path / "x.h5")], "--truth"),
        "profile-out-is-scenario": (["profile", str(scen), "--out", str(scen)], "--out"),
        "out-is-a-directory": (["estimate", str(mission), "--out", str(tmp_path / "dir")], "--out"),
        "out-folder-missing": (["estimate", str(mission), "--out", str(tmp_path / "no" / "e.h5")], "--out"),
    }[case]
    code, out, err = _run(argv, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"fgsar: error: {option} "), err
    assert "Traceback" not in err
    assert {p: p.read_bytes() for p in (scen, mission)} == before
    assert not (tmp_path / "e.h5").exists() and not (tmp_path / "x.h5").exists()


def test_estimate_uses_the_estimators_default_options_and_its_flags_change_them(tmp_path, capsys):
    """``fgsar estimate`` without flags gives what ``estimate(mission, name)`` gives (the gate on,
    Huber off: a CLI that turned Huber on by default moved iSAM2's online positions by 0.33 m on
    this 30 s mission, measured); ``--huber 3`` and ``--no-robust`` are the options they name."""
    import dataclasses

    import numpy as np

    from fgsar.data.estimate import read_estimate
    from fgsar.data.mission import write_mission
    from fgsar.estimators import graph
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    mission, _, _ = simulate(load_scenario(SCENARIOS / "u2_racetrack.toml").truncated(30.0), "sgps", 3)
    write_mission(tmp_path / "m.h5", mission)
    base = graph.GraphOptions()
    for flags, options in (([], base), (["--huber", "3"], dataclasses.replace(base, huber_k=3.0)),
                           (["--no-robust"], dataclasses.replace(base, gate_sigma=None))):
        out = tmp_path / f"e{len(flags)}.h5"
        code, _, err = _run(["estimate", str(tmp_path / "m.h5"), "--estimator", "isam2", *flags, "--out", str(out)], capsys)
        assert code == 0, err
        want = graph.isam2(mission, options)[0]
        np.testing.assert_allclose(read_estimate(out).position_e_m, want.position_e_m, rtol=0, atol=1e-9)


def test_an_output_does_not_overwrite_a_mission_or_truth_file_of_another_kind(tmp_path, capsys):
    """A recorded Mission (or a Truth) named by mistake as another command's output is refused with
    one line and left byte-for-byte as it was; a Mission is still overwritten by a new simulated
    Mission (its own kind)."""
    import h5py

    scen = _short_scenario(tmp_path)
    kept = {}
    for kind in ("mission", "truth"):
        path = tmp_path / f"recorded-{kind}.h5"
        with h5py.File(path, "w") as h5:
            h5.attrs["fgsar_format"] = kind
        kept[kind] = path
    before = {p: p.read_bytes() for p in kept.values()}
    other = tmp_path / "other.h5"
    other.write_bytes(b"not read: the paths are checked before any input is")
    for argv, option, kind in (
        (["estimate", str(other), "--out", str(kept["mission"])], "--out", "Mission"),
        (["estimate", str(other), "--estimator", "isam2", "--out", str(tmp_path / "e.h5"),
          "--smoothed-out", str(kept["truth"])], "--smoothed-out", "Truth"),
        (["simulate", str(scen), "--receiver", "sgps", "--seed", "1", "--out", str(kept["truth"])], "--out", "Truth"),
        (["simulate", str(scen), "--receiver", "sgps", "--seed", "1", "--out", str(tmp_path / "x.h5"),
          "--truth", str(kept["mission"])], "--truth", "Mission"),
        (["profile", str(scen), "--out", str(kept["mission"])], "--out", "Mission"),
    ):
        code, _, err = _run(argv, capsys)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1, err
        assert lines[0].startswith(f"fgsar: error: {option} ") and f"is an existing {kind} file" in lines[0], err
    assert {p: p.read_bytes() for p in kept.values()} == before
    assert not (tmp_path / "e.h5").exists() and not (tmp_path / "x.h5").exists()
    code, _, err = _run(["simulate", str(scen), "--receiver", "sgps", "--seed", "1", "--duration", "20",
                         "--out", str(kept["mission"])], capsys)
    assert code == 0, err
    assert kept["mission"].read_bytes() != before[kept["mission"]]
