"""Monte Carlo runner: one file per run, resume, process pool vs Dask, the report (issue 7)."""

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from analysis.metrics import run_errors
from fgsar.cli import main
from fgsar.study import montecarlo

SCENARIO = str(Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml")
DURATION_S = 20.0  # a short mission: these tests are about the runner, not the estimators


def _study(out, seeds, estimators=("ekf", "batch")):
    return montecarlo.Study(scenario=SCENARIO, out_dir=str(out), receivers=("sgps", "cpgps"), estimators=estimators,
                            seeds=tuple(seeds), duration_s=DURATION_S)


def _numbers(path):
    """Every stored array of a run file except the wall-clock times."""
    results, meta = montecarlo.read_run(path)
    return {(name, key): v for name, arrays in results.items() for key, v in arrays.items()
            if "compute_time" not in key}


def test_resume_recomputes_only_missing_runs(tmp_path):
    st = _study(tmp_path, (1, 2))
    done, failed = montecarlo.run_study(st, score=run_errors, workers=1)
    assert len(done) == 4 and not failed
    kept = montecarlo.run_path(tmp_path, "sgps", 1)
    lost = montecarlo.run_path(tmp_path, "cpgps", 2)
    before = kept.stat().st_mtime_ns
    lost.unlink()  # as if the study had been killed before this run finished
    assert montecarlo.pending(st) == [("cpgps", 2)]
    done, failed = montecarlo.run_study(st, score=run_errors, workers=1)
    assert [(r, s) for r, s, _ in done] == [("cpgps", 2)] and not failed
    assert kept.stat().st_mtime_ns == before and lost.exists()
    assert not list(tmp_path.rglob("*.part"))


def test_blocked_ekfs_give_the_run_by_run_answers_and_a_resumed_block_the_same_files(tmp_path, monkeypatch):
    """A large study runs its EKFs on blocks of seeds (``EKF_BLOCK_RUNS``): each run's numbers agree
    with the run-by-run study's to rounding (1e-9 relative, 1e-6 absolute for errors near zero),
    and a run recomputed after a resume is bit-identical to the first (its block is rerun whole)."""
    seeds = (1, 2, 3, 4, 5)
    est = ("ekf", "ekf-paper", "batch")
    one = montecarlo.Study(scenario=SCENARIO, out_dir=str(tmp_path / "one"), receivers=("dgps",), estimators=est,
                           seeds=seeds, duration_s=DURATION_S)
    montecarlo.run_study(one, score=run_errors, workers=1)
    monkeypatch.setattr(montecarlo, "EKF_BLOCK_FROM_RUNS", 2)
    blk = dataclasses.replace(one, out_dir=str(tmp_path / "blk"))
    assert [len(b) for b in montecarlo.blocks(blk)] == [4, 1]
    calls = []
    real = montecarlo.prepare_block
    monkeypatch.setattr(montecarlo, "prepare_block", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    done, failed = montecarlo.run_study(blk, score=run_errors, workers=1)
    assert len(done) == 5 and not failed and len(calls) == 1 and len(calls[0]) == 4
    for seed in seeds:
        x = _numbers(montecarlo.run_path(one.out_dir, "dgps", seed))
        y = _numbers(montecarlo.run_path(blk.out_dir, "dgps", seed))
        assert x.keys() == y.keys()
        for key in x:
            np.testing.assert_allclose(y[key], x[key], rtol=1e-9, atol=1e-6, err_msg=str(key))
    path = montecarlo.run_path(blk.out_dir, "dgps", 3)
    before = _numbers(path)
    path.unlink()
    done, _ = montecarlo.run_study(blk, score=run_errors, workers=1)
    assert [s for _, s, _ in done] == [3] and len(calls) == 2
    after = _numbers(path)
    for key in before:
        np.testing.assert_array_equal(after[key], before[key], err_msg=str(key))


def test_a_failed_run_is_recorded_and_the_others_finish(tmp_path, monkeypatch):
    real = montecarlo.compute_run

    def flaky(scenario, receiver, seed, *args, **kw):
        if seed == 2:
            raise RuntimeError("simulated crash")
        return real(scenario, receiver, seed, *args, **kw)

    monkeypatch.setattr(montecarlo, "compute_run", flaky)
    done, failed = montecarlo.run_study(_study(tmp_path, (1, 2), ("ekf",)), score=run_errors, workers=1)
    assert len(done) == 2 and len(failed) == 2
    err = montecarlo.run_path(tmp_path, "sgps", 2).with_suffix(".error.txt")
    assert err.read_text().startswith("RuntimeError: simulated crash")
    assert not montecarlo.run_path(tmp_path, "sgps", 2).exists()


def test_process_pool_and_dask_local_cluster_give_identical_runs(tmp_path):
    a, b = tmp_path / "pool", tmp_path / "dask"
    montecarlo.run_study(_study(a, (3, 4)), score=run_errors, workers=2)
    montecarlo.run_study(_study(b, (3, 4)), score=run_errors, dask="local")
    for receiver in ("sgps", "cpgps"):
        for seed in (3, 4):
            x = _numbers(montecarlo.run_path(a, receiver, seed))
            y = _numbers(montecarlo.run_path(b, receiver, seed))
            assert x.keys() == y.keys()
            for key in x:
                np.testing.assert_array_equal(x[key], y[key], err_msg=str(key))


def test_cli_study_and_report(tmp_path, capsys):
    out = tmp_path / "st"
    code = main(["study", SCENARIO, "--receivers", "sgps", "--estimators", "ekf,batch", "--runs", "2",
                 "--duration", str(DURATION_S), "--workers", "1", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "report:" in text and "batch" in text
    html = (out / "report.html").read_text()
    assert "<table>" in html and "figures/position_sgps.png" in html
    assert (out / "figures" / "position_sgps.png").stat().st_size > 1000
    # table1: the verdict (2 runs: no interval), table2: model sizes, table3: aircraft errors.
    assert (out / "table1.csv").read_text().splitlines()[1].startswith("sgps,batch,ekf,2,—,too few runs,")
    rows = (out / "table3.csv").read_text().splitlines()
    assert (out / "table2.csv").read_text().splitlines()[1].startswith("sgps,74 (40 / 27 / 7),75 (39 / 30 / 6),18,")
    assert any(r.startswith("sgps,ekf,2,") for r in rows) and any(r.startswith("sgps,batch,2,") for r in rows)
    os.remove(out / "report.html")
    figure = (out / "figures" / "position_sgps.png").read_bytes()
    assert main(["report", str(out)]) == 0 and (out / "report.html").exists()
    # The figures drawn on two processes (the default, every core) and on one are the same files.
    assert main(["report", str(out), "--workers", "2"]) == 0
    assert (out / "figures" / "position_sgps.png").read_bytes() == figure
    assert main(["report", str(out), "--workers", "0"]) == 2


def test_cli_study_bad_input(tmp_path, capsys):
    assert main(["study", SCENARIO, "--receivers", "lgps", "--out", str(tmp_path)]) == 2
    assert "unknown receiver lgps" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "no runs/ folder" in capsys.readouterr().err


def test_a_study_directory_holds_one_study(tmp_path):
    montecarlo.run_study(_study(tmp_path, (1,), ("ekf",)), score=run_errors, workers=1)
    other = _study(tmp_path, (1, 2), ("ekf",))
    other.duration_s = 25.0
    with pytest.raises(montecarlo.FgsarError, match="duration_s 20.0, not 25.0"):
        montecarlo.run_study(other, score=run_errors, workers=1)
    done, _ = montecarlo.run_study(_study(tmp_path, (1, 2), ("ekf",)), score=run_errors, workers=1)  # more seeds: fine
    assert [(r, s) for r, s, _ in done] == [("sgps", 2), ("cpgps", 2)]


def test_a_killed_study_resumes_with_every_finished_run_intact(tmp_path):
    """A study process killed (SIGKILL) midway: every run file it left is complete and is kept
    as it is; the same command again computes only the missing runs and leaves no temporary
    file behind."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "st"
    args = ["study", SCENARIO, "--receivers", "sgps", "--estimators", "ekf", "--runs", "12", "--duration",
            str(DURATION_S), "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "fgsar", *args], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / "runs" / "sgps"
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline and len(list(runs.glob("run-*.h5"))) < 2:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = sorted(runs.glob("run-*.h5"))
    assert 2 <= len(finished) < 12, len(finished)
    stamps = {}
    for p in finished:
        montecarlo.read_run(p)  # complete, or this raises
        stamps[p] = p.stat().st_mtime_ns
    assert main(args) == 0
    assert len(list(runs.glob("run-*.h5"))) == 12
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())
    assert not list(out.rglob("*.part"))


def test_a_truncated_run_file_is_recomputed_on_resume(tmp_path):
    st = _study(tmp_path, (1,), ("ekf",))
    montecarlo.run_study(st, score=run_errors, workers=1)
    path = montecarlo.run_path(tmp_path, "sgps", 1)
    good = _numbers(path)
    path.write_bytes(path.read_bytes()[:200])  # a file cut short (a full disk, a killed copy)
    assert montecarlo.pending(st) == [("sgps", 1)]
    done, failed = montecarlo.run_study(st, score=run_errors, workers=1)
    assert [(r, s) for r, s, _ in done] == [("sgps", 1)] and not failed
    again = _numbers(path)
    assert again.keys() == good.keys() and all(np.array_equal(again[k], good[k]) for k in good)


def test_a_second_live_study_on_the_directory_is_refused_and_a_stale_lock_is_taken_over(tmp_path):
    import subprocess
    import sys

    from fgsar.errors import FgsarError

    st = _study(tmp_path, (1,), ("ekf",))
    tmp_path.mkdir(exist_ok=True)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / ".study.lock").write_text(str(holder.pid))
        with pytest.raises(FgsarError, match=f"another study \\(process {holder.pid}\\)"):
            montecarlo.run_study(st, score=run_errors, workers=1)
        assert not montecarlo.run_path(tmp_path, "sgps", 1).exists()
    finally:
        holder.kill()
        holder.wait()
    done, failed = montecarlo.run_study(st, score=run_errors, workers=1)  # its holder is gone: stale
    assert len(done) == 2 and not failed and not (tmp_path / ".study.lock").exists()


def test_a_duration_beyond_the_scenario_is_refused_before_any_run(tmp_path):
    from fgsar.errors import FgsarError

    st = montecarlo.Study(scenario=SCENARIO, out_dir=str(tmp_path), receivers=("sgps",), estimators=("ekf",),
                          seeds=(1,), duration_s=1e6)
    with pytest.raises(FgsarError, match="--duration 1e\\+06 s is beyond the scenario's"):
        montecarlo.run_study(st, score=run_errors, workers=1)
    assert not (tmp_path / "runs").exists()


def _children(pid):
    """PIDs whose parent is ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] if Path(f"/proc/{pid}").exists() else "X"
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc (Linux)")
@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "SIGKILL"])
def test_a_stopped_study_stops_its_workers(tmp_path, how):
    """A 2-worker study of 20 batch runs: SIGINT or SIGTERM to the parent ends it within 10 s with
    status 130 and its workers with it; SIGKILL of the parent leaves no worker running 10 s later."""
    import signal
    import subprocess
    import sys
    import time

    argv = ["study", SCENARIO, "--receivers", "sgps", "--estimators", "ekf,batch", "--runs", "20", "--duration", "300",
            "--workers", "2", "--out", str(tmp_path / "s")]
    # Ctrl-C as at a terminal: SIGINT raises KeyboardInterrupt in the study. A shell runs a
    # background job with SIGINT ignored, and Python keeps an inherited SIG_IGN, so a suite
    # started with ``&`` would otherwise see the study run to its end (seen 2026-12-20).
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            f"from fgsar.cli import main; sys.exit(main({argv!r}))")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        workers = []
        while len(workers) < 2 and time.monotonic() - t0 < 60:
            time.sleep(0.2)
            workers = _children(proc.pid)
        assert len(workers) >= 2, "the pool did not start"
        time.sleep(1.0)
        t1 = time.monotonic()
        proc.send_signal(getattr(signal, how))
        status = proc.wait(timeout=30)
        if how != "SIGKILL":
            assert time.monotonic() - t1 < 10.0
            assert status == 130, proc.stderr.read().decode()
        deadline = time.monotonic() + 10.0
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "a worker outlived its study"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_a_run_with_isam2_and_the_fixed_lag_smoother_gives_each_run_alones_answer():
    """A run asking for both builds their factors once (``graph.isam2_and_fixed_lag``): iSAM2's
    stored numbers are those of a run without the fixed-lag smoother to the bit, and the fixed-lag
    smoother's those of a run without iSAM2 to 1e-6 m (its factors made at iSAM2's online answer)."""
    both, meta = montecarlo.compute_run(SCENARIO, "cpgps", 3, ("ekf", "isam2", "isam2-smoothed", "fixed-lag"),
                                        DURATION_S, score=run_errors)
    alone, meta_alone = montecarlo.compute_run(SCENARIO, "cpgps", 3, ("ekf", "isam2", "isam2-smoothed"), DURATION_S,
                                               score=run_errors)
    # the shared builder's time, which both estimators' times count, is in the run's meta
    assert 0.0 < meta["shared_build_s"] < both["isam2"]["compute_time_s"] and "shared_build_s" not in meta_alone
    lag, _ = montecarlo.compute_run(SCENARIO, "cpgps", 3, ("ekf", "fixed-lag"), DURATION_S, score=run_errors)
    for name in ("ekf", "isam2", "isam2-smoothed"):
        for key, v in alone[name].items():
            if "compute_time" not in key:
                np.testing.assert_array_equal(both[name][key], v, err_msg=f"{name} {key}")
    for key in ("position_n_m", "velocity_n_mps", "target_n_m", "position_sigma_m"):
        np.testing.assert_allclose(both["fixed-lag"][key], lag["fixed-lag"][key], rtol=1e-6, atol=1e-6, err_msg=key)


def test_a_capped_estimator_runs_on_the_first_seeds_only_and_the_report_pairs_the_rest(tmp_path):
    """``Study.capped``: iSAM2 on the first two of three seeds and its smoothed answer on the
    first only, the EKF and batch on all three (so iSAM2's smoothed answer is computed only where
    listed); the report's verdict pairs batch with the EKF on three runs and iSAM2 on its two."""
    from analysis.report import summarize, write_report

    st = montecarlo.Study(scenario=SCENARIO, out_dir=str(tmp_path), receivers=("sgps",),
                          estimators=("ekf", "batch", "isam2", "isam2-smoothed"), seeds=(1, 2, 3),
                          duration_s=DURATION_S, capped=(("isam2", 2), ("isam2-smoothed", 1)))
    montecarlo.run_study(st, score=run_errors, workers=1)
    names = [set(montecarlo.read_run(montecarlo.run_path(tmp_path, "sgps", s))[0]) for s in (1, 2, 3)]
    assert names[0] == {"ekf", "batch", "isam2", "isam2-smoothed"}
    assert names[1] == {"ekf", "batch", "isam2"} and names[2] == {"ekf", "batch"}
    write_report(tmp_path)
    rows, *_ = summarize(tmp_path)
    assert rows["sgps"]["batch"]["paired"]["runs"] == 3 and np.all(np.isfinite(rows["sgps"]["batch"]["paired"]["position"]))
    assert rows["sgps"]["isam2"]["paired"]["runs"] == 2 and rows["sgps"]["isam2"]["runs"] == 2
    assert rows["sgps"]["isam2-smoothed"]["runs"] == 1
    other = montecarlo.Study(**{**st.__dict__, "capped": (("isam2", 3), ("isam2-smoothed", 1))})
    with pytest.raises(montecarlo.FgsarError, match="capped"):
        montecarlo.run_study(other, score=run_errors, workers=1)
    with pytest.raises(montecarlo.FgsarError, match="capped estimator 'fixed-lag'"):
        montecarlo.Study(**{**st.__dict__, "capped": (("fixed-lag", 1),)}).validate()


def test_a_study_from_before_isam2_smoothed_was_its_own_estimator_resumes_only_as_one(tmp_path):
    """A manifest of format 1 (no "format"): its "isam2" runs hold iSAM2's smoothed answer too, so
    resuming it with the same list would add runs without it; the check refuses that, naming the
    list to resume with, and accepts the list with "isam2-smoothed" (capped alike)."""
    import json

    st = montecarlo.Study(scenario=SCENARIO, out_dir=str(tmp_path), estimators=("ekf-paper", "batch", "isam2"),
                          seeds=(1, 2), duration_s=DURATION_S, capped=(("isam2", 1),))
    old = {"scenario": str(Path(SCENARIO).resolve()), "estimators": list(st.estimators), "duration_s": DURATION_S,
           "lag_s": st.lag_s, "capped": [["isam2", 1]]}
    (tmp_path / "study.json").write_text(json.dumps(old))
    with pytest.raises(montecarlo.FgsarError, match="isam2-smoothed"):
        montecarlo._check_same_study(st)
    montecarlo._check_same_study(montecarlo.Study(**{**st.__dict__, "estimators": ("ekf-paper", "batch", "isam2", "isam2-smoothed"),
                                                    "capped": (("isam2", 1), ("isam2-smoothed", 1))}))
    (tmp_path / "study.json").write_text(json.dumps(old | {"format": montecarlo.STUDY_FORMAT}))
    montecarlo._check_same_study(st)  # a manifest of the current format means what it lists


def test_a_study_from_before_the_full_order_ekf_was_the_default_reads_with_the_names_of_today(tmp_path):
    """Until format 3 (manifest) / 2 (run file) "ekf" was the EKF without IMU-bias states and
    "ekf-full" the one with them: such a study resumes only under today's names for what it holds
    ("ekf-white-bias", "ekf"), and its run files read with their results renamed so; a run file
    of the current format keeps its names."""
    import json

    old = {"scenario": str(Path(SCENARIO).resolve()), "estimators": ["ekf", "ekf-full", "batch"], "duration_s": DURATION_S,
           "lag_s": 60.0, "capped": [["ekf-full", 1]], "format": 2}
    (tmp_path / "study.json").write_text(json.dumps(old))
    st = montecarlo.Study(scenario=SCENARIO, out_dir=str(tmp_path), estimators=("ekf", "batch"), seeds=(1, 2),
                          duration_s=DURATION_S)
    with pytest.raises(montecarlo.FgsarError, match="ekf-white-bias"):
        montecarlo._check_same_study(st)
    montecarlo._check_same_study(montecarlo.Study(**{**st.__dict__, "estimators": ("ekf-white-bias", "ekf", "batch"),
                                                    "capped": (("ekf", 1),)}))
    arrays = {"state_count": np.int64(26)}
    for fmt, names, read_as in ((1, ("ekf", "ekf-full", "batch"), {"ekf-white-bias", "ekf", "batch"}),
                                (montecarlo.RUN_FORMAT, ("ekf", "ekf-white-bias"), {"ekf", "ekf-white-bias"})):
        path = tmp_path / f"run-{fmt}.h5"
        montecarlo.write_run(path, {n: arrays | {"state_count": np.int64(i)} for i, n in enumerate(names)}, {"format": fmt})
        results, _ = montecarlo.read_run(path)
        assert set(results) == read_as
        if fmt == 1:  # the same arrays under the new names
            assert int(results["ekf-white-bias"]["state_count"]) == 0 and int(results["ekf"]["state_count"]) == 1
