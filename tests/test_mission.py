import dataclasses

import h5py
import numpy as np
import pytest

from fgsar.cli import main
from fgsar.data.mission import read_mission, read_truth, validate_mission, write_mission, write_truth
from fgsar.errors import FgsarError

from .conftest import SCENARIOS


def _equal(a, b):
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b)
        for f in dataclasses.fields(a):
            _equal(getattr(a, f.name), getattr(b, f.name))
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
        assert a.dtype == b.dtype
    else:
        assert a == b


@pytest.mark.parametrize("receiver", ["sgps", "cpgps"])
def test_write_read_round_trip(simulated, tmp_path, receiver):
    mission, truth, _ = simulated[receiver]
    write_mission(tmp_path / "m.h5", mission)
    write_truth(tmp_path / "t.h5", truth)
    _equal(read_mission(tmp_path / "m.h5"), mission)
    _equal(read_truth(tmp_path / "t.h5"), truth)
    assert list(tmp_path.glob("*.part")) == []


@pytest.fixture()
def mission_file(simulated, tmp_path):
    path = tmp_path / "m.h5"
    write_mission(path, simulated["sgps"][0])
    return path


def test_other_version_and_wrong_kind(mission_file, simulated, tmp_path):
    with h5py.File(mission_file, "r+") as h5:
        h5.attrs["format_version"] = 2
    with pytest.raises(FgsarError, match="format_version"):
        read_mission(mission_file)
    write_truth(tmp_path / "t.h5", simulated["sgps"][1])
    with pytest.raises(FgsarError, match="fgsar_format"):
        read_mission(tmp_path / "t.h5")


def test_missing_and_mistyped_datasets_are_named(mission_file):
    with h5py.File(mission_file, "r+") as h5:
        del h5["baro/altitude_m"]
    with pytest.raises(FgsarError, match="/baro/altitude_m is missing"):
        read_mission(mission_file)
    with h5py.File(mission_file, "r+") as h5:
        h5["baro/altitude_m"] = np.array([b"x", b"y"])
    with pytest.raises(FgsarError, match="/baro/altitude_m must be numeric"):
        read_mission(mission_file)


def test_truncated_file(mission_file):
    data = mission_file.read_bytes()
    mission_file.write_bytes(data[: len(data) // 3])
    with pytest.raises(FgsarError, match=str(mission_file)):
        read_mission(mission_file)


def test_content_errors_name_the_record(simulated):
    m = simulated["sgps"][0]
    bad = dataclasses.replace(m, imu=dataclasses.replace(m.imu, dv_b_mps=m.imu.dv_b_mps.copy()))
    bad.imu.dv_b_mps[123, 1] = np.nan
    with pytest.raises(FgsarError, match=r"/imu/dv_b_mps: non-finite value at record \(123, 1\)"):
        validate_mission(bad)
    bad.imu.dv_b_mps[123, 1] = 50.0  # 5,000 m/s^2 over its 10 ms; one record of the (n,) norms: not "(123,)"
    with pytest.raises(FgsarError, match=r"/imu/dv_b_mps: specific force \(m/s\^2\) [0-9.]+ at record 123 is outside"):
        validate_mission(bad)
    t = m.baro.time_s.copy()
    t[10] = t[9]
    with pytest.raises(FgsarError, match="/baro/time_s: times must increase strictly; record 10") as err:
        validate_mission(dataclasses.replace(m, baro=dataclasses.replace(m.baro, time_s=t)))
    # the times as a user writes them, not numpy's repr (np.float64(9.0))
    assert f"record 10 ({float(t[10])!r} s) follows {float(t[9])!r} s" in str(err.value)
    tid = m.sar.target_id.copy()
    tid[1] = 9
    sar = dataclasses.replace(m.sar, target_id=tid, collection_id=None)
    with pytest.raises(FgsarError, match="record 1 looks at target 9"):
        validate_mission(dataclasses.replace(m, sar=sar))
    ids = m.gnss.sv_id.copy()
    ids[5, 2] = 31
    with pytest.raises(FgsarError, match="satellite id 31 at record \\(5, 2\\) has no ephemeris"):
        validate_mission(dataclasses.replace(m, gnss=dataclasses.replace(m.gnss, sv_id=ids)))
    t = m.imu.time_s.copy()
    t[500:] += 0.5
    with pytest.raises(FgsarError, match="/imu/time_s: gap") as err:
        validate_mission(dataclasses.replace(m, imu=dataclasses.replace(m.imu, time_s=t)))
    assert "np." not in str(err.value)
    t = m.baro.time_s.copy()
    t[-1] = m.imu.time_s[-1] + 5.0
    with pytest.raises(FgsarError, match="/baro/time_s: record") as err:
        validate_mission(dataclasses.replace(m, baro=dataclasses.replace(m.baro, time_s=t)))
    assert "np." not in str(err.value) and f"at {float(t[-1])!r} s is outside the IMU span" in str(err.value)


def test_simulate_command_is_reproducible(tmp_path, capsys):
    scen = str(SCENARIOS / "u2_racetrack.toml")
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    assert main(["simulate", scen, "--receiver", "dgps", "--seed", "9", "--out", str(a), "--truth", str(tmp_path / "t.h5")]) == 0
    assert main(["simulate", scen, "--receiver", "dgps", "--seed", "9", "--out", str(b)]) == 0
    _equal(read_mission(a), read_mission(b))
    assert "3701 GNSS epochs" in capsys.readouterr().out
    code = main(["simulate", scen, "--receiver", "xgps", "--seed", "9", "--out", str(a)])
    assert code == 2
    assert "--receiver" in capsys.readouterr().err


def test_simulate_duration_gives_a_study_runs_mission(tmp_path, capsys):
    """``simulate --duration`` cuts the scenario as a study cuts its runs: the same seed gives the
    very Mission a study run of that length estimates; a cut beyond the end or inside a turn is one
    line naming the command and the file, status 2, no file."""
    from fgsar.study.montecarlo import _simulate

    scen = str(SCENARIOS / "u2_racetrack.toml")
    out = tmp_path / "m.h5"
    assert main(["simulate", scen, "--receiver", "sgps", "--seed", "9", "--duration", "300", "--out", str(out)]) == 0
    assert "301 GNSS epochs" in capsys.readouterr().out
    _equal(read_mission(out), _simulate(scen, "sgps", 9, 300.0)[2])
    for duration, message in (("99999", "beyond the scenario's"), ("1100", "segment; cut in a straight one")):
        bad = tmp_path / f"bad-{duration}.h5"
        assert main(["simulate", scen, "--receiver", "sgps", "--seed", "9", "--duration", duration, "--out", str(bad)]) == 2
        err = capsys.readouterr().err
        assert f"simulate: --duration {duration} s" in err and message in err and "u2_racetrack.toml" in err, err
        assert len(err.strip().splitlines()) == 1 and not bad.exists()


def test_optional_spec_attribute_defaults_and_required_ones_are_named(mission_file):
    """A Mission file from before the code-noise correlation time reads as white code noise;
    a missing required attribute is still an error naming it."""
    assert read_mission(mission_file).spec.pseudorange_noise_correlation_s == 0.5
    with h5py.File(mission_file, "r+") as h5:
        del h5["spec"].attrs["pseudorange_noise_correlation_s"]
    assert read_mission(mission_file).spec.pseudorange_noise_correlation_s == 0.0
    with h5py.File(mission_file, "r+") as h5:
        h5["spec"].attrs["pseudorange_noise_correlation_s"] = -1.0
    with pytest.raises(FgsarError, match="pseudorange_noise_correlation_s"):
        read_mission(mission_file)
    with h5py.File(mission_file, "r+") as h5:
        h5["spec"].attrs["pseudorange_noise_correlation_s"] = 0.5
    # The IMU scale-factor and misalignment sigmas: written by the simulator (the scenario's
    # 100 ppm accelerometer scale factor), absent in older files (read as 0), range-checked.
    assert read_mission(mission_file).spec.accel_scale_factor_sigma == pytest.approx(100e-6)
    with h5py.File(mission_file, "r+") as h5:
        for name in ("gyro_scale_factor_sigma", "gyro_misalignment_sigma_rad", "accel_scale_factor_sigma",
                     "accel_misalignment_sigma_rad"):
            del h5["spec"].attrs[name]
    spec = read_mission(mission_file).spec
    assert (spec.gyro_scale_factor_sigma, spec.accel_misalignment_sigma_rad) == (0.0, 0.0)
    with h5py.File(mission_file, "r+") as h5:
        h5["spec"].attrs["gyro_misalignment_sigma_rad"] = 2.0
    with pytest.raises(FgsarError, match="gyro_misalignment_sigma_rad"):
        read_mission(mission_file)
    with h5py.File(mission_file, "r+") as h5:
        del h5["spec"].attrs["pseudorange_sigma_m"]
    with pytest.raises(FgsarError, match="/spec/pseudorange_sigma_m is missing"):
        read_mission(mission_file)


def _write_text(path, text, fail=False):
    """A job for ``parallel_outputs``: write ``text`` to ``path`` through ``atomic_path``."""
    from fgsar.data import io

    with io.atomic_path(path) as tmp:
        tmp.write_text(text)
        if fail:
            raise OSError(28, "No space left on device")
    return path.name


def test_parallel_outputs_stand_or_fall_with_their_set(tmp_path):
    """``fgsar.data.io.parallel_outputs`` on two forked workers: the results in the jobs' order;
    inside an ``output_set`` the files appear only when the set ends, and one job's failure leaves
    no file of any job and no temporary file; without a set the files are there on return."""
    from fgsar.data import io

    jobs = [(_write_text, (tmp_path / f"f{i}.txt", f"text {i}")) for i in range(5)]
    with io.output_set():
        assert io.parallel_outputs(jobs, workers=2) == [f"f{i}.txt" for i in range(5)]
        assert not any(p.suffix == ".txt" for p in tmp_path.iterdir())  # not yet: the set decides
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"f{i}.txt" for i in range(5)]
    assert (tmp_path / "f3.txt").read_text() == "text 3"
    for p in tmp_path.iterdir():
        p.unlink()
    bad = jobs[:2] + [(_write_text, (tmp_path / "f2.txt", "half", True))] + jobs[3:]
    with pytest.raises(OSError, match="No space left"):
        with io.output_set():
            io.parallel_outputs(bad, workers=2)
    assert not list(tmp_path.iterdir())
    assert io.parallel_outputs(jobs[:3], workers=2) == ["f0.txt", "f1.txt", "f2.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f0.txt", "f1.txt", "f2.txt"]


def test_outputs_of_one_command_stand_or_fall_together(tmp_path, simulated, monkeypatch, capsys):
    """``fgsar.data.io.output_set``: a failure at the second output leaves neither file (not a
    first one that looks complete), and no temporary file; without a failure both are there."""
    from fgsar.data import io

    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    with pytest.raises(OSError):
        with io.output_set():
            write_mission(a, simulated["sgps"][0])
            with io.atomic_path(b) as tmp:
                tmp.write_bytes(b"half")
                raise OSError(28, "No space left on device")
    assert not a.exists() and not b.exists() and not list(tmp_path.iterdir())
    with io.output_set():
        write_mission(a, simulated["sgps"][0])
        write_truth(b, simulated["sgps"][1])
    assert a.exists() and b.exists() and len(list(tmp_path.iterdir())) == 2
    # The command line: simulate's Truth fails to write, the Mission is not left behind.
    import fgsar.data.mission as mission_module

    def full_disk(path, truth):
        with io.atomic_path(path):
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(mission_module, "write_truth", full_disk)
    out, truth = tmp_path / "m.h5", tmp_path / "t.h5"
    scen = SCENARIOS / "u2_racetrack.toml"
    assert main(["simulate", str(scen), "--receiver", "sgps", "--seed", "1", "--out", str(out), "--truth", str(truth)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert not out.exists() and not truth.exists()
