"""Timing harness: repetitions, medians, spread, peak memory, JSON output."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
import tracemalloc
from datetime import UTC, datetime
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def _commit():
    """The checkout's commit (with ``+dirty`` when tracked files other than the results differ
    from it), or None."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":!benchmarks/results"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def calibration(repeat=5):
    """Milliseconds (median of ``repeat``) of three fixed workloads of the kinds the estimators
    spend their time on, so that figures of different days can be told apart from the machine's
    own speed (the development VM has run the same code 1.1-3 times slower from one day to the
    next): ``gtsam_calls_ms``, 20,000 ``integrateMeasurement`` calls from Python (GTSAM through
    pybind11); ``numpy_small_ms``, 2,000 rounds of 3x3 products, inverses and 100-row einsums
    (numpy's per-call overhead); ``python_ms``, a pure-Python loop of 300,000 additions."""
    import gtsam
    import numpy as np

    p = gtsam.PreintegrationParams.MakeSharedU(9.81)
    acc, gyr = np.array([0.1, 0.2, -9.8]), np.array([1e-3, -2e-3, 3e-3])
    a, b = np.eye(3) * 2.0 + 0.1, np.ones((100, 3))

    def gtsam_calls():
        pim = gtsam.PreintegratedImuMeasurements(p)
        for _ in range(20_000):
            pim.integrateMeasurement(acc, gyr, 0.01)

    def numpy_small():
        for _ in range(2_000):
            np.linalg.inv(a @ a.T)
            np.einsum("ij,nj->ni", a, b)

    def python_loop():
        t = 0
        for i in range(300_000):
            t += i

    return {name: round(measure(fn, repeat, memory=False)[0]["median_s"] * 1e3, 2)
            for name, fn in (("gtsam_calls_ms", gtsam_calls), ("numpy_small_ms", numpy_small), ("python_ms", python_loop))}


def machine():
    """Where the figures came from: the machine, the versions, the commit and the machine's speed
    on :func:`calibration`'s workloads at the time."""
    from importlib.metadata import PackageNotFoundError, version

    import numpy
    import scipy

    try:  # the wheel's module has no __version__; its package metadata has
        gtsam_version = version("gtsam")
    except PackageNotFoundError:  # pragma: no cover
        gtsam_version = None
    import fgsar

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "gtsam": gtsam_version,
        "fgsar": fgsar.__version__,
        "commit": _commit(),
        "calibration": calibration(),
    }


def measure(fn, repeat=3, memory=True):
    """Run ``fn`` ``repeat`` times; return timing statistics and the last result."""
    times, result = [], None
    for _ in range(repeat):
        result = None  # the previous result is freed outside the timed call
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    out = {
        "repeat": repeat,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "times_s": times,
    }
    if memory:
        tracemalloc.start()
        fn()
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        out["peak_traced_mib"] = peak / 2**20
    return out, result


def write(name, cases, notes=""):
    RESULTS.mkdir(parents=True, exist_ok=True)
    doc = {
        "benchmark": name,
        "when_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": machine(),
        "notes": notes,
        "cases": cases,
    }
    path = RESULTS / f"{name}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=2))
    os.replace(tmp, path)
    return path
