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


def machine():
    """Where the figures came from."""
    import numpy
    import scipy

    try:
        import gtsam

        gtsam_version = getattr(gtsam, "__version__", "unknown")
    except ImportError:  # pragma: no cover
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
