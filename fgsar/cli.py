"""The ``fgsar`` command line.

``main(argv)`` returns the exit status, so the commands are testable without a
subprocess. Bad input prints one line, ``fgsar: error: ...``, to standard
error and returns 2; nothing is left half-written.

This is the application layer: it is the one module of ``fgsar`` that may
import ``analysis`` (for figures and reports), and it does so lazily.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path

import numpy as np

from fgsar import __version__
from fgsar.data.io import atomic_path, output_set
from fgsar.errors import FgsarError
from fgsar.units import FT_M

#: CSV columns of ``fgsar profile --out``: ``<quantity>_<frame>_<unit>``.
PROFILE_COLUMNS = (
    "time_mission_s",
    "x_ecef_m", "y_ecef_m", "z_ecef_m",
    "lat_geodetic_deg", "lon_geodetic_deg", "height_geodetic_m",
    "vn_ned_mps", "ve_ned_mps", "vd_ned_mps",
    "roll_nb_deg", "pitch_nb_deg", "heading_nb_deg",
)


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so ``main`` controls the exit."""

    def error(self, message):
        raise FgsarError(message)


def _same_file(a, b):
    a, b = Path(a), Path(b)
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


#: The data files an output may not overwrite unless it writes the same kind: a recorded Mission (or
#: a Truth) named by mistake as another command's output would be lost.
_KEPT_KINDS = ("mission", "truth")


def _fgsar_kind(path):
    """The ``fgsar_format`` of an existing fgsar HDF5 file, or None (no such file, not HDF5, not fgsar's)."""
    if not path.is_file():
        return None
    import h5py

    try:
        with h5py.File(path, "r") as h5:
            kind = h5.attrs.get("fgsar_format")
    except OSError:
        return None
    return kind if isinstance(kind, str) else None


def _check_paths(inputs, outputs, kinds=None):
    """Refuse, before any work, an output that would destroy an input or another output, or
    that cannot be written: ``inputs`` and ``outputs`` map an option name to a path (None: not
    given); ``kinds`` maps an output's option to the kind of file it writes ("mission", "truth",
    "estimate", ...): an existing Mission or Truth file is overwritten only by its own kind. One
    line naming the option; nothing is written."""
    given = [(k, v) for k, v in outputs.items() if v]
    for i, (name, path) in enumerate(given):
        out = Path(path)
        if out.is_dir():
            raise FgsarError(f"{name} {path}: is a directory; expected a file name")
        for in_name, in_path in inputs.items():
            if in_path and _same_file(out, in_path):
                raise FgsarError(f"{name} {path}: is the input {in_name}; writing it would destroy the input")
        found = _fgsar_kind(out)
        if found in _KEPT_KINDS and found != (kinds or {}).get(name):
            raise FgsarError(f"{name} {path}: is an existing {found.capitalize()} file; writing it would destroy it "
                             "(choose another name, or remove it first)")
        for other, other_path in given[:i]:
            if _same_file(out, other_path):
                raise FgsarError(f"{name} {path}: is also {other}; give each output its own file")
        parent = out.parent if str(out.parent) else Path(".")
        if not parent.is_dir():
            raise FgsarError(f"{name} {path}: folder {parent} does not exist")
        if not os.access(parent, os.W_OK):
            raise FgsarError(f"{name} {path}: folder {parent} is not writable")


def _rate_hz(text):
    value = _positive_float(text)
    if value > 1000.0:
        raise argparse.ArgumentTypeError(f"expected at most 1000 Hz, got {text!r}")
    return value


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0.0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _cmd_profile(args) -> int:
    from fgsar.scenario import load_scenario

    _check_paths({"scenario": args.scenario}, {"--out": args.out, "--plot": args.plot}, {"--out": "csv", "--plot": "png"})
    scen = load_scenario(args.scenario)
    profile = scen.profile()
    n = int(np.floor(profile.duration_s * args.rate + 1e-9))
    t = np.arange(n + 1) / args.rate
    kin = profile.kinematics(t)
    with output_set():  # both or neither
        if args.out:
            with atomic_path(args.out) as tmp:
                with open(tmp, "w", newline="") as fh:
                    w = csv.writer(fh)
                    w.writerow(PROFILE_COLUMNS)
                    lat_deg = np.degrees(kin.lla[:, 0])
                    lon_deg = np.degrees(kin.lla[:, 1])
                    euler_deg = np.degrees(kin.euler_rad)
                    for i in range(t.size):
                        w.writerow(
                            [f"{t[i]:.6f}"]
                            + [f"{x:.4f}" for x in kin.r_e[i]]
                            + [f"{lat_deg[i]:.10f}", f"{lon_deg[i]:.10f}", f"{kin.lla[i, 2]:.4f}"]
                            + [f"{x:.6f}" for x in kin.v_n[i]]
                            + [f"{x:.8f}" for x in euler_deg[i]]
                        )
        if args.plot:
            from analysis.profile_plot import plot_profile

            with atomic_path(args.plot) as tmp:
                plot_profile(kin, f"{scen.name}: {scen.description}", tmp, scen.analysis_window_s)
    if args.out:
        print(f"wrote {t.size} rows at {args.rate:g} Hz to {args.out}")
    if args.plot:
        print(f"wrote the profile plot to {args.plot}")
    speed = np.linalg.norm(kin.v_n, axis=1)
    print(
        f"{scen.name}: {len(scen.segments)} segments, {profile.duration_s:.1f} s, "
        f"altitude {kin.lla[:, 2].min() / FT_M:,.0f}-{kin.lla[:, 2].max() / FT_M:,.0f} ft, "
        f"speed {speed.min():.1f}-{speed.max():.1f} m/s, "
        f"analysed window {scen.analysis_window_s[0]:g}-{scen.analysis_window_s[1]:g} s"
    )
    return 0


def _whole(minimum, below):
    """An argparse type: a whole number of at least ``minimum`` (``below`` says what it must be)."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {below}, got {text!r}")
        return value

    return parse


_seed = _whole(0, "a non-negative seed")
_count = _whole(1, "at least 1")


def _cmd_simulate(args) -> int:
    import time

    from fgsar.data.mission import write_mission, write_truth
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    _check_paths({"scenario": args.scenario}, {"--out": args.out, "--truth": args.truth},
                 {"--out": "mission", "--truth": "truth"})

    scen = load_scenario(args.scenario)
    if args.duration is not None:  # cut as a study cuts its runs: the same seed gives a study run's Mission
        scen = scen.cut(args.duration, "simulate", args.scenario)
    t0 = time.perf_counter()
    mission, truth, report = simulate(scen, args.receiver, args.seed, all_in_view=args.all_in_view)
    elapsed = time.perf_counter() - t0
    for line in report.skipped_looks:
        print(f"fgsar: warning: {line}", file=sys.stderr)
    with output_set():  # both or neither
        write_mission(args.out, mission)
        if args.truth:
            write_truth(args.truth, truth)
    g = mission.gnss
    print(
        f"simulated {scen.name} with {args.receiver}, seed {args.seed}: {mission.imu.dtheta_b_rad.shape[0]} IMU samples, "
        f"{g.time_s.size} GNSS epochs ({g.sv_id.shape[1]} channels), {mission.baro.time_s.size} baro, "
        f"{mission.sar.time_s.size} SAR measurements in {elapsed:.1f} s -> {args.out}"
        + (f" (truth: {args.truth})" if args.truth else "")
    )
    return 0


def _progress(label):
    """A tqdm progress bar on standard error for long runs (None when tqdm is missing)."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None, None
    bar = tqdm(total=None, desc=label, unit="epoch", leave=False, file=sys.stderr, mininterval=0.5)

    def update(done, total):
        if bar.total is None:
            bar.reset(total=total)
        bar.update(done - bar.n)

    return update, bar


def _cmd_estimate(args) -> int:
    from fgsar.data.estimate import write_estimate
    from fgsar.data.mission import read_mission
    from fgsar.estimators import ekf, estimate

    _check_paths({"mission": args.mission}, {"--out": args.out, "--smoothed-out": args.smoothed_out},
                 {"--out": "estimate", "--smoothed-out": "estimate"})
    mission = read_mission(args.mission)
    if args.no_robust and (args.gate_sigma is not None or args.huber is not None):
        raise FgsarError("--no-robust turns the gate and the Huber noise off; give it without --gate-sigma or --huber")
    # The options' own defaults unless a flag is given (the gate on, Huber off).
    robust = {"gate_sigma": None} if args.no_robust else (
        {} if args.gate_sigma is None else {"gate_sigma": args.gate_sigma})
    if args.estimator in ("ekf", "ekf-white-bias", "ekf-paper"):
        if args.smoothed_out:
            raise FgsarError("--smoothed-out: only isam2 gives an online and a smoothed solution")
        if args.fix_ambiguities:
            raise FgsarError("--fix-ambiguities: the EKF keeps the paper's float ambiguities; use batch or isam2")
        if args.huber is not None:
            raise FgsarError("--huber: a graph option; the EKF rejects outliers with --gate-sigma")
        if args.estimator == "ekf-paper":
            if args.imu_bias_states:
                raise FgsarError("--imu-bias-states: the paper's reduced-order filter has no IMU-bias states")
            options = ekf.paper_options(mission.receiver, height_constraint=args.height_constraint, **robust)
        elif args.estimator == "ekf-white-bias":
            if args.imu_bias_states:
                raise FgsarError("--imu-bias-states: ekf-white-bias is the EKF without them; use --estimator ekf")
            options = ekf.white_bias_options(height_constraint=args.height_constraint, **robust)
        else:
            options = ekf.EkfOptions(height_constraint=args.height_constraint, **robust)
        (est,) = estimate(mission, args.estimator, options)
        outs = [(args.out, est)]
    else:
        from fgsar.estimators import graph

        if args.imu_bias_states:
            raise FgsarError("--imu-bias-states: an EKF option")
        if args.smoothed_out and args.estimator != "isam2":
            raise FgsarError("--smoothed-out: only isam2 gives an online and a smoothed solution")
        if args.fix_ambiguities and (mission.receiver != "cpgps" or args.estimator == "fixed-lag"):
            raise FgsarError(f"--fix-ambiguities: needs a cpgps Mission ({args.mission} is {mission.receiver}) "
                             "and the batch or isam2 estimator")
        opts = graph.GraphOptions(lag_s=args.lag, fix_ambiguities=args.fix_ambiguities, huber_k=args.huber,
                                  height_constraint=args.height_constraint, **robust)
        update, bar = _progress(args.estimator) if args.estimator != "batch" else (None, None)  # batch: no epochs
        try:
            got = estimate(mission, args.estimator, opts, progress=update)
            est = got[0]
            outs = [(args.out, est)] + ([(args.smoothed_out, got[1])] if args.smoothed_out else [])
        finally:
            if bar is not None:
                bar.close()
    with output_set():  # all or none
        for path, e in outs:
            write_estimate(path, e)
    print(
        f"{est.estimator} on {args.mission} ({mission.receiver}, {est.state_count} states): "
        f"{est.time_s.size} epochs in {est.compute_time_s:.1f} s -> {', '.join(str(p) for p, _ in outs)}"
    )
    for path, e in outs:
        print(f"  {path}: {e.consistency_line()}")
        if e.ambiguity_fixed is not None:
            print(f"  {path}: ambiguities fixed at {int(e.ambiguity_fixed.sum())} of {e.time_s.size} epochs")
    return 0


#: Estimator names that changed, with what a user of the old name should use now.
_RENAMED = {"ekf-full": "the full-order EKF is 'ekf', the default, since 2026-12-17 "
                        "(the EKF without IMU-bias states is 'ekf-white-bias')"}


def _names(text, allowed, what):
    items = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [x for x in items if x not in allowed]
    renamed = [f"{x}: {_RENAMED[x]}" for x in bad if x in _RENAMED]
    if renamed:
        raise argparse.ArgumentTypeError("; ".join(renamed))
    if bad or not items:
        raise argparse.ArgumentTypeError(f"unknown {what} {', '.join(bad) or '(none)'}; expected some of {','.join(allowed)}")
    return items


def _one_name(allowed, what):
    """An argparse type for one name of ``allowed`` (a renamed one is refused saying what it is now)."""
    def check(text):
        if "," in text:
            raise argparse.ArgumentTypeError(f"one {what}, not a list")
        return _names(text, allowed, what)[0]
    return check


def _run_study(study, workers, dask):
    from analysis.metrics import run_errors
    from fgsar.study import montecarlo

    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    todo = montecarlo.pending(study)
    have = len(study.receivers) * len(study.seeds) - len(todo)
    print(f"study: {len(todo)} runs to compute" + (f" ({have} already stored, kept)" if have else "") + f" -> {study.out_dir}")
    bar = tqdm(total=len(todo), desc="runs", unit="run", file=sys.stderr) if tqdm and todo else None

    def progress(done, total, err):
        if bar is not None:
            bar.update(1)
        if err:
            print(f"fgsar: warning: a run failed: {err}", file=sys.stderr)

    try:
        done, failed = montecarlo.run_study(study, score=run_errors, workers=workers, dask=dask, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    return done, failed


def _cmd_compare(args) -> int:
    from analysis.compare import FIGURES, truth_mismatch, write_compare
    from fgsar.data.mission import read_mission, read_truth
    from fgsar.estimators import estimate

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FgsarError(f"--out {args.out}: is a file; expected a directory (compare.html and figures/ go in it)")
    written = [out / "compare.html"] + [out / "figures" / f"{n}.png" for n in FIGURES]
    for in_name, in_path in (("mission", args.mission), ("--truth", args.truth)):
        if in_path and any(_same_file(w, in_path) for w in written):
            raise FgsarError(f"--out {args.out}: would overwrite the input {in_name} {in_path}; choose another directory")
    if not out.exists():
        parent = out.parent if str(out.parent) else Path(".")
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            raise FgsarError(f"--out {args.out}: folder {parent} does not exist or is not writable")
    mission = read_mission(args.mission)
    truth = None
    if args.truth:
        truth = read_truth(args.truth)
        wrong = truth_mismatch(mission, truth)
        if wrong:
            raise FgsarError(f"{args.truth}: {wrong}; expected the Truth written with {args.mission}")
    ests = {}
    for name in args.estimators:
        options = None  # the defaults (robust)
        if args.no_robust and name in ("ekf-paper", "ekf-white-bias"):
            from fgsar.estimators import ekf

            options = (ekf.paper_options(mission.receiver, gate_sigma=None) if name == "ekf-paper"
                       else ekf.white_bias_options(gate_sigma=None))
        elif args.no_robust:
            from fgsar.estimators import options_type

            options = options_type(name)(gate_sigma=None)
        got = estimate(mission, name, options)
        for e in got:
            label = name + ("-smoothed" if e.smoothed and len(got) > 1 else "")
            ests[label] = e
            print(f"  {label}: {e.compute_time_s:.1f} s; {e.consistency_line()}")
    path = write_compare(out, str(args.mission), mission, ests, truth)
    print(f"compare: {path}")
    return 0


def _cmd_study(args) -> int:
    from fgsar.study import montecarlo

    study = montecarlo.Study(
        scenario=args.scenario, out_dir=args.out, receivers=args.receivers, estimators=args.estimators,
        seeds=tuple(range(args.seed0, args.seed0 + args.runs)), duration_s=args.duration, lag_s=args.lag,
    )
    _, failed = _run_study(study, args.workers, args.dask)
    # After a Dask cluster (whose client may leave threads behind) the figures are drawn here, one
    # by one: forking a process with threads is not safe.
    return _report(args.out, failed, 1 if args.dask else args.workers)


def _report(out_dir, failed=(), workers=None):
    """Write the study's report (its figures drawn on ``workers`` processes; None: every core)."""
    from analysis.report import write_report

    path, headline = write_report(out_dir, workers)
    print(headline)
    print(f"report: {path}")
    if failed:
        print(f"fgsar: warning: {len(failed)} run(s) failed; see the *.error.txt files under {out_dir}/runs", file=sys.stderr)
        return 1
    return 0


def _cmd_report(args) -> int:
    return _report(args.dir, workers=args.workers)


#: The demo's runs: enough EKF and batch runs for paired intervals that are numbers (a bootstrap
#: needs at least 3), iSAM2 on fewer (a CHOICE for a demo of about 3 minutes on 2 cores).
DEMO_RUNS = 3
DEMO_ISAM2_RUNS = 1


def _cmd_demo(args) -> int:
    from pathlib import Path

    from fgsar.study import montecarlo

    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "u2_racetrack.toml"
    if not scenario.is_file():
        raise FgsarError(f"{scenario}: the demo scenario is not there (fgsar demo runs from a clone, installed with pip install -e)")
    study = montecarlo.Study(
        scenario=str(scenario), out_dir=args.out, receivers=montecarlo.RECEIVERS,
        estimators=("ekf", "ekf-paper", "batch", "isam2", "isam2-smoothed"),
        seeds=tuple(range(1, 1 + args.runs)), duration_s=args.duration,
        capped=(("isam2", min(args.runs, args.isam2_runs)), ("isam2-smoothed", min(args.runs, args.isam2_runs))),
    )
    _, failed = _run_study(study, args.workers, None)
    return _report(args.out, failed, args.workers)


def build_parser() -> argparse.ArgumentParser:
    from fgsar import estimators
    from fgsar.models.noise import RECEIVERS

    parser = _Parser(
        prog="fgsar",
        description="Factor-graph SAR/GPS/INS integration for target geolocation.",
    )
    parser.add_argument("--version", action="version", version=f"fgsar {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("profile", help="draw a scenario's flight profile and write its truth as CSV")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--rate", type=_rate_hz, default=1.0, metavar="HZ", help="truth sample rate (default 1 Hz, at most 1000)")
    p.add_argument("--plot", metavar="FILE.png", help="write a ground-track / altitude / speed figure")
    p.add_argument("--out", metavar="FILE.csv", help="write the truth trajectory as CSV")
    p.set_defaults(func=_cmd_profile)

    p = sub.add_parser("simulate", help="simulate a mission (what the aircraft records) and its truth")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--receiver", required=True, choices=tuple(RECEIVERS), help="GPS receiver")
    p.add_argument("--seed", required=True, type=_seed, help="random seed (the same seed gives the same files)")
    p.add_argument("--out", required=True, metavar="MISSION.h5", help="Mission file to write")
    p.add_argument("--truth", metavar="TRUTH.h5", help="also write the Truth file (for analysis only)")
    p.add_argument("--all-in-view", action="store_true", help="track every satellite above the mask")
    p.add_argument("--duration", type=_positive_float, metavar="S",
                   help="mission length, cut in a straight segment (default: the whole scenario; a study's runs "
                        "are cut at the end of the analysed window or at its --duration)")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("estimate", help="run an estimator on a Mission file")
    p.add_argument("mission", help="Mission HDF5 file (simulated or recorded)")
    p.add_argument("--estimator", default="ekf", type=_one_name(estimators.ESTIMATORS, "estimator"), metavar="NAME",
                   help=f"one of {','.join(estimators.ESTIMATORS)} (default ekf, the full-order EKF; ekf-paper: the "
                        "paper's reduced-order filter; ekf-white-bias: the EKF without IMU-bias states, the default "
                        "until 2026-12-17)")
    p.add_argument("--no-height-constraint", dest="height_constraint", action="store_false",
                   help="ignore the Mission's terrain height at the targets (/targets/terrain_height_m), used by default")
    p.add_argument("--lag", type=_positive_float, default=60.0, metavar="S", help="fixed-lag window (default 60 s)")
    p.add_argument("--smoothed-out", metavar="SMOOTHED.h5", help="isam2: also write the final smoothed solution")
    p.add_argument("--imu-bias-states", action="store_true",
                   help="EKF: gyro and accel bias states (the default since 2026-12-17; accepted for old scripts)")
    p.add_argument("--gate-sigma", type=_positive_float, metavar="K",
                   help="gross-error gate at K sigmas (default 5): the EKF's innovation gate, the graph's screen")
    p.add_argument("--huber", type=_positive_float, metavar="K",
                   help="graph estimators: Huber noise on code and baro beyond K sigmas (default 3)")
    p.add_argument("--no-robust", action="store_true",
                   help="the Gaussian estimators of the paper: no gate, no Huber noise, no IMU-spike, clock-jump or "
                        "range-jump repair (not recommended on recorded data)")
    p.add_argument("--fix-ambiguities", action="store_true",
                   help="cpgps, batch or isam2: fix the integer ambiguities (LAMBDA, ratio test) and feed them back")
    p.add_argument("--out", required=True, metavar="ESTIMATE.h5", help="Estimate file to write")
    p.set_defaults(func=_cmd_estimate)

    from fgsar.study.montecarlo import ESTIMATORS, RECEIVERS

    p = sub.add_parser("compare", help="run several estimators on one Mission and write their comparison page")
    p.add_argument("mission", help="Mission HDF5 file (simulated or recorded)")
    p.add_argument("--truth", metavar="TRUTH.h5", help="the mission's Truth file (simulated): adds errors and NEES")
    p.add_argument("--estimators", type=lambda s: _names(s, estimators.ESTIMATORS, "estimator"), default=("ekf", "batch", "isam2"),
                   metavar="LIST", help=f"comma-separated, the first the reference (default ekf,batch,isam2; of {','.join(estimators.ESTIMATORS)})")
    p.add_argument("--no-robust", action="store_true", help="the paper's Gaussian estimators: no gross-error gate")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory: compare.html and figures/")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("study", help="Monte Carlo study: receivers x estimators x runs, stored per run, and its report")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--receivers", type=lambda t: _names(t, RECEIVERS, "receiver"), default=RECEIVERS,
                   help="comma-separated (default sgps,dgps,cpgps)")
    p.add_argument("--estimators", type=lambda t: _names(t, ESTIMATORS, "estimator"), default=("ekf", "batch", "isam2"),
                   help=f"comma-separated from {','.join(ESTIMATORS)} (default ekf,batch,isam2; batch-fixed: cpgps only; "
                        "isam2-smoothed: iSAM2's final solution, the batch smoother's to 1 cm). The online "
                        "estimators cost the most: a 1,200 s run took EKF 2.6-4.8 s, batch 2.8-3.8, isam2 "
                        "5.0-6.2, fixed-lag 5.8-7.2 on the development machine (a run a core); with ekf,batch a "
                        "300-run study took about 15 minutes on 2 cores, with all four 45-53 "
                        "(benchmarks/results/probe-study-subsets.json, study.json)")
    p.add_argument("--runs", type=_count, default=10, help="runs per receiver (default 10)")
    p.add_argument("--seed0", type=_seed, default=1, help="first seed (runs use seed0, seed0+1, ...)")
    p.add_argument("--duration", type=_positive_float, metavar="S", help="mission length (default: the analysed window)")
    p.add_argument("--lag", type=_positive_float, default=60.0, metavar="S", help="fixed-lag window (default 60 s)")
    p.add_argument("--workers", type=_count, help="local processes (default: all cores)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster (tcp://host:port, or 'local')")
    p.add_argument("--out", required=True, metavar="DIR", help="study directory (runs already there are kept)")
    p.set_defaults(func=_cmd_study)

    p = sub.add_parser("report", help="re-render a study's report from its stored runs")
    p.add_argument("dir", help="study directory written by 'fgsar study' or 'fgsar demo'")
    p.add_argument("--workers", type=_count, help="processes drawing the figures (default: all cores)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("demo", help="the main job: the U-2 study, three receivers, EKF vs batch vs iSAM2, and its report")
    p.add_argument("--runs", type=_count, default=DEMO_RUNS,
                   help=f"runs per receiver of the EKFs and the batch smoother (default {DEMO_RUNS})")
    p.add_argument("--isam2-runs", type=_count, default=DEMO_ISAM2_RUNS,
                   help=f"of those, the runs that also get iSAM2, the slowest estimator (default {DEMO_ISAM2_RUNS})")
    p.add_argument("--duration", type=_positive_float, default=650.0, metavar="S",
                   help="mission length (default 650 s: both SAR sets, a few minutes on 2 cores; the paper's "
                        "window is 1,200 s, 'fgsar study' uses it)")
    p.add_argument("--workers", type=_count, help="local processes (default: all cores)")
    p.add_argument("--out", default="fgsar-out", metavar="DIR", help="output directory (default fgsar-out)")
    p.set_defaults(func=_cmd_demo)
    return parser


def _sigterm_as_interrupt():
    """SIGTERM stops a command as Ctrl-C does (a study stops its workers; status 130). Returns
    the handler it replaced (None off the main thread, where signals cannot be handled)."""
    import signal
    import threading

    def handler(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, handler)


def main(argv=None) -> int:
    """Run the command line; returns the process exit status."""
    import signal

    previous = _sigterm_as_interrupt()
    try:
        return _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv) -> int:
    parser = build_parser()
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help and --version
            return int(exc.code or 0)
        return args.func(args)
    except FgsarError as exc:
        print(f"fgsar: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fgsar: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # permissions, a full disk, a vanished folder: one line, no traceback
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"fgsar: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


def main_exit():  # pragma: no cover - the console-script wrapper
    """Entry point of the ``fgsar`` console script."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    main_exit()
