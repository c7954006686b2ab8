"""Monte Carlo studies: scenario x receivers x estimators x runs (seeds).

Each run (one receiver, one seed, every estimator of the study) is stored in its
own HDF5 file, written atomically
(``runs/<receiver>/run-<seed>.h5``), so an interrupted study resumes where it
stopped and a finished run is never recomputed. A run that fails is recorded
(``run-<seed>.error.txt``, with its error) and does not stop the others. A large
study computes its runs in blocks of consecutive seeds whose EKFs run together
(:func:`blocks`, ``EKF_BLOCK_RUNS``); everything else is computed run by run.

The run file holds, per estimator, the errors against the truth (scored by the
function the caller passes, ``analysis.metrics.run_errors`` from the CLI; the
simulator's truth goes to it, never to an estimator) at the estimator's epochs, the estimator's own sigmas, the
target errors and covariances, and the compute times. Statistics are computed
from the stored files (:func:`load_study`), so a report can be re-rendered
without recomputing anything.

Executors: a local process pool (``workers``; 1 runs in this process), or a
Dask distributed cluster (``dask="tcp://host:port"`` or ``"local"`` for a
``LocalCluster``). The seeds fix every random draw, so any executor gives
bit-identical run files.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import signal
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from fgsar import __version__
from fgsar.data.io import atomic_path
from fgsar.errors import FgsarError
from fgsar.estimators import ESTIMATORS as _ESTIMATOR_NAMES
from fgsar.models.noise import RECEIVERS as _RECEIVER_KINDS

RECEIVERS = tuple(_RECEIVER_KINDS)
#: The estimators of ``fgsar.estimators.estimate``, "batch-fixed": the batch smoother with
#: integer ambiguity resolution (cpgps runs only), and "isam2-smoothed": iSAM2's final
#: whole-mission solution. A study computes it only when asked: it is the batch smoother's
#: answer (to 1 cm, tested), and it costs a quarter to a third of an iSAM2 run (measured
#: 2026-12-17, 1,200 s, ``benchmarks/results/probe-online-reads.json``: iSAM2 without it took
#: 0.69 (sgps) and 0.74 (cpgps) of the time with it).
_EXTRA = {"batch": "batch-fixed", "isam2": "isam2-smoothed"}
ESTIMATORS = tuple(n for e in _ESTIMATOR_NAMES for n in ((e, _EXTRA[e]) if e in _EXTRA else (e,)))
#: A run file's format. 2 (2026-12-17): "ekf" is the full-order EKF (with IMU-bias states), the
#: name "ekf-full" is gone and the EKF without IMU-bias states is "ekf-white-bias"; a run file of
#: format 1 reads with its results renamed so (``_RENAMED_IN_2``).
RUN_FORMAT = 2
_RENAMED_IN_2 = {"ekf": "ekf-white-bias", "ekf-full": "ekf"}


def _renamed_to_2(names):
    """Estimator names of format 1 (a run file's or a manifest's) in format 2's."""
    return [_RENAMED_IN_2.get(n, n) for n in names]


@dataclass
class Study:
    """What to compute and where."""

    scenario: str
    out_dir: str
    receivers: tuple = RECEIVERS
    estimators: tuple = ("ekf", "batch", "isam2")
    seeds: tuple = tuple(range(1, 5))
    duration_s: float | None = None  # None: the end of the scenario's analysed window
    lag_s: float = 60.0
    #: Estimators run on fewer seeds than the others: ``((name, runs), ...)``, each on the first
    #: ``runs`` seeds only (the demo runs the slow iSAM2 on fewer runs than the EKFs and the batch
    #: smoother, so that the paired EKF-batch intervals get real run counts in its time).
    capped: tuple = ()

    def estimators_for(self, seed):
        """The estimators of the run with ``seed``."""
        caps = dict(self.capped)
        i = list(self.seeds).index(seed)
        return tuple(e for e in self.estimators if e not in caps or i < caps[e])

    def validate(self):
        bad = [r for r in self.receivers if r not in RECEIVERS]
        if bad:
            raise FgsarError(f"study: unknown receiver(s) {', '.join(bad)}; expected some of {', '.join(RECEIVERS)}")
        bad = [e for e in self.estimators if e not in ESTIMATORS]
        if bad:
            raise FgsarError(f"study: unknown estimator(s) {', '.join(bad)}; expected some of {', '.join(ESTIMATORS)}")
        if not self.seeds:
            raise FgsarError("study: no runs (expected --runs of at least 1)")
        for name, runs in self.capped:
            if name not in self.estimators or int(runs) < 1:
                raise FgsarError(f"study: capped estimator {name!r} with {runs} runs: expected one of the study's "
                                 "estimators and at least 1 run")
        if not Path(self.scenario).is_file():
            raise FgsarError(f"{self.scenario}: scenario file not found")
        # The scenario once, here, before any worker starts (not run by run).
        from fgsar.scenario import load_scenario

        scen = load_scenario(self.scenario)
        if self.duration_s is not None:
            scen.cut(float(self.duration_s), "study", self.scenario)


def run_path(out_dir, receiver, seed) -> Path:
    return Path(out_dir) / "runs" / receiver / f"run-{seed:05d}.h5"


def _error_path(out_dir, receiver, seed) -> Path:
    return run_path(out_dir, receiver, seed).with_suffix(".error.txt")


#: A study of at least this many runs per receiver runs its EKFs on blocks of ``EKF_BLOCK_RUNS``
#: consecutive seeds at once (the EKF is vectorized over missions of one structure: measured
#: 2026-12-17, dgps 1,200 s, four missions in one pass 10.8 s against 35.4 s one by one; the
#: estimates agree to 5e-9 m, rounding). The blocks follow the study's seed list, not the
#: executor or the runs still to compute, so a study gives the same run files on any executor
#: and when resumed (a resumed block recomputes its EKFs on all its missions). CHOICEs: 4 runs a
#: block (3.3 times measured at 4, other sizes not measured; 4 missions in memory); from 16 runs a receiver, so that a small
#: study keeps one run per task for the pool's balance.
EKF_BLOCK_RUNS = 4
EKF_BLOCK_FROM_RUNS = 16
_EKF_NAMES = ("ekf", "ekf-white-bias", "ekf-paper")


def _simulate(scenario_path, receiver, seed, duration_s):
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    scen = load_scenario(scenario_path)
    duration = scen.analysis_window_s[1] if duration_s is None else duration_s
    scen = scen.truncated(float(duration))
    mission, truth, report = simulate(scen, receiver, seed)
    return scen, float(duration), mission, truth, report


def prepare_block(scenario_path, receiver, runs, duration_s=None):
    """Simulate a block of runs and run their EKFs together: ``runs`` is ((seed, estimators), ...);
    returns {seed: prepared} for :func:`compute_run` (the simulation and the EKF estimates)."""
    from fgsar.estimators import default_options, ekf

    sims = {seed: _simulate(scenario_path, receiver, seed, duration_s) for seed, _ in runs}
    ekfs = {seed: {} for seed, _ in runs}
    for name in _EKF_NAMES:
        # "ekf" always: the smoother's starting point and the study's baseline.
        seeds = [seed for seed, est in runs if name in est or name == "ekf"]
        if seeds:
            for seed, e in zip(seeds, ekf.run([sims[s][2] for s in seeds], default_options(name, receiver))):
                ekfs[seed][name] = e
    return {seed: (*sims[seed], ekfs[seed]) for seed, _ in runs}


def compute_run(scenario_path, receiver, seed, estimators, duration_s=None, lag_s=60.0, *, score, prepared=None):
    """Simulate one mission and run the estimators on it; returns {name: arrays} and meta.

    ``score(estimate, truth)`` gives the errors stored per estimator (``analysis.metrics.run_errors``:
    the study runs estimators and stores their errors, the scoring is the analysis side's, passed
    in by the caller; no estimator sees the truth). ``prepared``: this run's entry of
    :func:`prepare_block` (the mission simulated and its EKFs run with the block's), or None.
    """
    from fgsar.estimators import estimate
    from fgsar.estimators.graph import GraphOptions, isam2_and_fixed_lag

    if prepared is None:
        scen, duration, mission, truth, report = _simulate(scenario_path, receiver, seed, duration_s)
        done = {}
    else:
        scen, duration, mission, truth, report, done = prepared
    results = {}
    ekfs = {}
    for name in _EKF_NAMES:
        if name in done:
            ekfs[name] = done[name]
        elif name in estimators or name == "ekf":
            (ekfs[name],) = estimate(mission, name)
    e_ekf = ekfs["ekf"]  # the smoother's starting point, and the study's baseline
    ests = {name: e for name, e in ekfs.items() if name in estimators}
    opts = GraphOptions(lag_s=lag_s)
    timing = {}  # the builder iSAM2 and the fixed-lag smoother share, whose time each of them counts
    if "batch" in estimators:
        (ests["batch"],) = estimate(mission, "batch", opts, init=e_ekf)
    if "batch-fixed" in estimators and receiver == "cpgps":
        (ests["batch-fixed"],) = estimate(mission, "batch", dataclasses.replace(opts, fix_ambiguities=True), init=e_ekf)
    want_isam2 = "isam2" in estimators or "isam2-smoothed" in estimators
    if want_isam2 and "fixed-lag" in estimators:  # one builder for the two where it makes the same factors
        answers = isam2_and_fixed_lag(mission, opts, smoothed="isam2-smoothed" in estimators, timing=timing)
        ests.update((name, e) for name, e in zip(("isam2", "isam2-smoothed", "fixed-lag"), answers) if name in estimators)
    elif want_isam2:
        answers = estimate(mission, "isam2", opts, smoothed="isam2-smoothed" in estimators)
        ests.update((name, e) for name, e in zip(("isam2", "isam2-smoothed"), answers) if name in estimators)
    elif "fixed-lag" in estimators:
        (ests["fixed-lag"],) = estimate(mission, "fixed-lag", opts)
    for name, est in ests.items():
        r = score(est, truth)
        results[name] = {
            "time_s": r.time_s,
            "position_n_m": r.position_n_m,
            "velocity_n_mps": r.velocity_n_mps,
            "attitude_n_rad": r.attitude_n_rad,
            "position_sigma_m": r.position_sigma_m,
            "velocity_sigma_mps": r.velocity_sigma_mps,
            "attitude_sigma_rad": r.attitude_sigma_rad,
            "position_cov_n_m2": r.position_cov_n_m2,
            "target_n_m": r.target_n_m,
            "target_cov_n_m2": r.target_cov_n_m2,
            "compute_time_s": np.float64(est.compute_time_s),
            "epoch_compute_time_s": est.epoch_compute_time_s,
            "state_count": np.int64(est.state_count),
        }
        if est.ambiguity_fixed is not None:
            results[name]["ambiguity_fixed"] = est.ambiguity_fixed.astype(np.int8)
    meta = {
        "scenario": scen.name,
        "receiver": receiver,
        "seed": int(seed),
        "duration_s": float(duration),
        # "After a SAR set" is after its collection's last sample.
        "look_times_s": [float(lk.time_s + lk.dwell_s) for lk in scen.sar.looks],
        "sar_samples": int(mission.sar.time_s.size),
        "look_target_ids": [int(lk.target_id) for lk in scen.sar.looks],
        "target_ids": [int(t) for t in mission.targets.target_id],
        # The estimators' default: the terrain height is used wherever the Mission gives one.
        "height_constraint": mission.targets.terrain_height_m is not None,
        "analysis_window_s": [float(x) for x in scen.analysis_window_s],
        "skipped_looks": list(report.skipped_looks),
        "fgsar": __version__,
        "format": RUN_FORMAT,
    }
    if timing:
        meta["shared_build_s"] = float(timing["shared_build_s"])
    return results, meta


def write_run(path, results, meta):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["meta"] = json.dumps(meta)
            for name, arrays in results.items():
                g = f.create_group(name)
                for key, value in arrays.items():
                    g.create_dataset(key, data=value)


def read_run(path):
    try:
        with h5py.File(path, "r") as f:
            meta = json.loads(f.attrs["meta"])
            if meta.get("format", 0) > RUN_FORMAT:
                raise FgsarError(f"{path}: run file format {meta['format']} is newer than this fgsar reads ({RUN_FORMAT})")
            results = {name: {k: np.asarray(v[()]) for k, v in f[name].items()} for name in f.keys()}
        if meta.get("format", 1) < 2:
            results = dict(zip(_renamed_to_2(results), results.values()))
    except (OSError, KeyError, ValueError) as exc:
        raise FgsarError(f"{path}: not a readable fgsar run file ({exc})") from None
    return results, meta


def _task(args):
    """One block of runs in a worker: compute and write each pending run, or record its failure.
    Returns a status per pending run. The block's EKFs run together (:func:`prepare_block`); if
    that fails, each run computes its own, so that one bad run fails alone."""
    scenario, out_dir, receiver, block, pending_seeds, duration_s, lag_s, score = args
    prepared = {}
    if len(block) > 1:
        try:
            prepared = prepare_block(scenario, receiver, block, duration_s)
        except Exception:  # noqa: BLE001 - each run then meets (and records) its own failure
            prepared = {}
    return [_run_one(scenario, out_dir, receiver, seed, estimators, duration_s, lag_s, score, prepared.get(seed),
                     len(block) if seed in prepared else 1)
            for seed, estimators in block if seed in pending_seeds]


def _run_one(scenario, out_dir, receiver, seed, estimators, duration_s, lag_s, score, prepared, block_runs):
    t0 = time.perf_counter()
    try:
        results, meta = compute_run(scenario, receiver, seed, estimators, duration_s, lag_s, score=score,
                                    prepared=prepared)
        # This run's own wall time; a run of a block of several shares the block's simulations and
        # EKFs, which are not in it (its EKFs' compute_time_s is their share of the block's).
        meta["wall_s"] = time.perf_counter() - t0
        meta["ekf_block_runs"] = block_runs
        write_run(run_path(out_dir, receiver, seed), results, meta)
        err = _error_path(out_dir, receiver, seed)
        if err.exists():
            err.unlink()
        return receiver, seed, None
    except Exception as exc:  # a failed run is recorded and the study goes on
        path = _error_path(out_dir, receiver, seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            Path(tmp).write_text(f"{type(exc).__name__}: {exc}\n\n{traceback.format_exc()}")
        return receiver, seed, f"{type(exc).__name__}: {exc}"


def blocks(study: Study):
    """The study's blocks of runs, per receiver: ((seed, estimators), ...) of consecutive seeds
    (``EKF_BLOCK_RUNS`` a block from ``EKF_BLOCK_FROM_RUNS`` runs on, else one run each)."""
    size = EKF_BLOCK_RUNS if len(study.seeds) >= EKF_BLOCK_FROM_RUNS else 1
    seeds = list(study.seeds)
    return [tuple((s, study.estimators_for(s)) for s in seeds[i:i + size]) for i in range(0, len(seeds), size)]


def _one_blas_thread():
    """Pool workers use one BLAS thread each: the pool is the parallelism, and BLAS threads on
    top of it oversubscribe the cores (measured: the graph's covariance sweep takes twice as
    long with two BLAS threads on a 2-core machine whose other core is busy)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _worker_init():
    """A pool worker: one BLAS thread; Ctrl-C is the parent's to handle (it stops the pool); and
    on Linux the kernel ends the worker when the parent dies, even by SIGKILL (no orphans left
    writing run files)."""
    _one_blas_thread()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the CLI's handler a forked worker inherits
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except OSError:  # pragma: no cover - another libc
            pass
    if os.getppid() != parent:  # the parent died before the request took hold
        os._exit(1)


#: Seconds a stopped study's workers have to end on SIGTERM before they are killed (a CHOICE: a
#: worker ends at once unless SIGTERM finds it before ``_worker_init`` reset the handler it
#: inherited, when it ends only at its next Python instruction).
STOP_GRACE_S = 2.0


def _stop_pool(pool, futures):
    """Stop a pool now: cancel the queued runs, end the running ones (their temporary files are
    dropped at the next start; no run file is half written); a worker still alive after
    ``STOP_GRACE_S`` is killed."""
    for fut in futures:
        fut.cancel()
    procs = list(getattr(pool, "_processes", {}).values())
    for proc in procs:
        proc.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
    pool.shutdown(wait=False, cancel_futures=True)


def _readable(path):
    """Whether a run file opens and holds its metadata (a truncated file does not open); its
    arrays are read by the report."""
    try:
        with h5py.File(path, "r") as f:
            json.loads(f.attrs["meta"])
        return True
    except (OSError, KeyError, ValueError):
        return False


def pending(study: Study):
    """The (receiver, seed) runs whose file is missing or unreadable (a truncated file, say)."""
    out = []
    for r in study.receivers:
        for s in study.seeds:
            path = run_path(study.out_dir, r, s)
            if not (path.exists() and _readable(path)):
                out.append((r, s))
    return out


def _lock(out):
    """Hold ``out/.study.lock`` for this process: refuse a second live study on the directory."""
    path = Path(out) / ".study.lock"
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(path.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            alive = pid > 0 and pid != os.getpid()
            if alive:
                try:
                    os.kill(pid, 0)
                except ProcessLookupError:
                    alive = False
                except PermissionError:
                    pass
            if alive:
                raise FgsarError(f"{out}: another study (process {pid}) is writing to this directory; "
                                 "wait for it to finish or use another --out") from None
            path.unlink(missing_ok=True)  # a stale lock: its study is gone
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        return path
    raise FgsarError(f"{out}: cannot take the study lock {path}")


def run_study(study: Study, *, score, workers=None, dask=None, progress=None):
    """Compute the missing runs of ``study``; returns (computed, failed) lists.

    ``score(estimate, truth)``: the errors stored per estimator (see :func:`compute_run`; a
    module-level function, so that pool and Dask workers can take it)."""
    study.validate()
    out = Path(study.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _check_same_study(study)
    lock = _lock(out)
    try:
        return _run_locked(study, out, score, workers, dask, progress)
    finally:
        lock.unlink(missing_ok=True)


def _run_locked(study, out, score, workers, dask, progress):
    # Temporary files of runs a killed study was writing: never complete, safe to drop (this
    # process holds the directory's lock, so no other study is writing them).
    for stale in (out / "runs").glob("*/.run-*.part"):
        stale.unlink(missing_ok=True)
    todo = pending(study)
    for r, s in todo:  # an unreadable run file is recomputed
        run_path(out, r, s).unlink(missing_ok=True)
    tasks = []
    for r in study.receivers:
        wanted = {s for rr, s in todo if rr == r}
        for block in blocks(study):
            mine = tuple(s for s, _ in block if s in wanted)
            if mine:
                tasks.append((str(study.scenario), str(out), r, block, mine, study.duration_s, study.lag_s, score))
    _write_manifest(study, workers, dask)
    done, failed = [], []

    def record(statuses):
        for receiver, seed, err in statuses:
            (failed if err else done).append((receiver, seed, err))
            if progress is not None:
                progress(len(done) + len(failed), len(todo), err)

    if not tasks:
        return done, failed
    if dask is not None:
        from fgsar.study.dask_executor import map_tasks

        for res in map_tasks(_task, tasks, dask):
            record(res)
    elif (workers or os.cpu_count() or 1) <= 1 or len(tasks) == 1:
        for t in tasks:
            record(_task(t))
    else:
        pool = ProcessPoolExecutor(max_workers=min(workers or os.cpu_count() or 1, len(tasks)),
                                   initializer=_worker_init)
        futures = []
        try:
            futures = [pool.submit(_task, t) for t in tasks]
            for fut in as_completed(futures):
                record(fut.result())
        except BaseException:  # Ctrl-C, SIGTERM (the CLI raises KeyboardInterrupt for it), or a crash
            _stop_pool(pool, futures)
            raise
        pool.shutdown(wait=True)
    return done, failed


#: What makes stored runs comparable: a directory holds one study of these settings.
_IDENTITY = ("scenario", "estimators", "duration_s", "lag_s", "capped")
#: The manifest's format. 2 (2026-12-17): "isam2" is iSAM2's online answer only and
#: "isam2-smoothed" its own estimator; a study of format 1 (no "format" key) computed both for
#: "isam2", so its settings read as if "isam2-smoothed" was listed beside it (and capped alike).
#: 3 (2026-12-17): "ekf" is the full-order EKF; the estimators of a study of format 1 or 2 read
#: renamed as its run files are (``RUN_FORMAT`` 2: "ekf" -> "ekf-white-bias", "ekf-full" -> "ekf").
STUDY_FORMAT = 3


def as_current_format(manifest):
    """A manifest's identity settings in the current format (see ``STUDY_FORMAT``)."""
    m = dict(manifest)
    if m.get("format", 1) < 2 and "isam2" in m.get("estimators", []) and "isam2-smoothed" not in m["estimators"]:
        est = list(m["estimators"])
        est.insert(est.index("isam2") + 1, "isam2-smoothed")
        m["estimators"] = est
        m["capped"] = [c for cap in m.get("capped", []) for c in ([cap, ["isam2-smoothed", cap[1]]]
                                                                   if cap[0] == "isam2" else [cap])]
    if m.get("format", 1) < 3:
        m["estimators"] = _renamed_to_2(m.get("estimators", []))
        m["capped"] = [[_RENAMED_IN_2.get(c[0], c[0]), c[1]] for c in m.get("capped", [])]
    return m


def _check_same_study(study):
    """Refuse to mix runs of other settings into a study directory (resume needs the same study)."""
    path = Path(study.out_dir) / "study.json"
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        raise FgsarError(f"{path}: not a readable study manifest; use another --out") from None
    old = as_current_format(old)
    new = {"scenario": str(Path(study.scenario).resolve()), "estimators": list(study.estimators),
           "duration_s": study.duration_s, "lag_s": study.lag_s, "capped": [list(c) for c in study.capped]}
    diff = [k for k in _IDENTITY if old.get(k, [] if k == "capped" else None) != new[k]]
    if diff:
        k = diff[0]
        raise FgsarError(f"{path}: this directory holds a study with {k} {old.get(k)!r}, not {new[k]!r}; "
                         f"resume it with the same settings or use another --out")


def _write_manifest(study, workers, dask):
    import scipy

    man = {
        "scenario": str(Path(study.scenario).resolve()),
        "receivers": list(study.receivers),
        "estimators": list(study.estimators),
        "seeds": [int(s) for s in study.seeds],
        "duration_s": study.duration_s,
        "lag_s": study.lag_s,
        "capped": [list(c) for c in study.capped],
        "format": STUDY_FORMAT,
        "executor": f"dask {dask}" if dask else f"process pool, {workers or os.cpu_count()} workers",
        "versions": {"fgsar": __version__, "python": platform.python_version(), "numpy": np.__version__,
                     "scipy": scipy.__version__, "gtsam": _gtsam_version()},
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.platform()}",
    }
    path = Path(study.out_dir) / "study.json"
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(man, indent=2))


def _gtsam_version():
    try:
        from importlib.metadata import version

        return version("gtsam")
    except Exception:  # pragma: no cover
        return "unknown"


def load_study(out_dir):
    """Every stored run of a study directory: {receiver: [(results, meta), ...]} and failures."""
    out = Path(out_dir)
    if not (out / "runs").is_dir():
        raise FgsarError(f"{out}: no runs/ folder (expected a directory written by 'fgsar study')")
    runs, failures = {}, {}
    for rdir in sorted((out / "runs").iterdir()):
        if not rdir.is_dir():
            continue
        for p in sorted(rdir.glob("run-*.h5")):
            runs.setdefault(rdir.name, []).append(read_run(p))
        for p in sorted(rdir.glob("run-*.error.txt")):
            failures.setdefault(rdir.name, []).append((p.name, p.read_text().splitlines()[0]))
    if not runs:
        raise FgsarError(f"{out}: no finished runs to report")
    return runs, failures
