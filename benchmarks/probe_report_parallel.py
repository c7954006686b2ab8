"""Probe (issue 20): the report's figures drawn on the study's cores in parallel.

Pre-registered: this protocol was committed before its runs. Why: issue 20's acceptance command
(``benchmarks.bench_study.ACCEPTANCE``, goal 18 s) took 58.4 s, of which the report, re-rendered
in a fresh interpreter, 7.3 s (``study.json``, 2026-12-20). cProfile of ``fgsar report`` on that
command's study directory (2026-12-20, development, a busy machine): 13.5 s profiled, 10.4 s in
drawing the 16 figures (``analysis.report._figures``; 9.0 s in ``savefig``), 2.4 s importing,
the tables and the page the rest. The figures are independent of each other, and while the
report is drawn the study's workers are done, so the cores are idle. The change: the figures are
drawn by a pool of forked processes (``fgsar.data.io.parallel_outputs``; forked, so the runs'
arrays are not copied or pickled), each figure's file still written through ``atomic_path``
and renamed into place with the report's other files at the end of its ``output_set`` (all or
none, as before); ``fgsar report`` uses the available cores, ``fgsar study`` its ``--workers``.
Where the fork start method is missing, or with one worker, the figures are drawn one by one as
before.

- code: ``BASE_COMMIT`` (figures one by one) and the working tree, each in its own fresh process,
  alternated;
- case ``report``: ``fgsar report`` (``cli.main``, imports included) on a copy of one study
  directory made once by the base code with the acceptance command, REPEAT (5) repetitions each;
- case ``acceptance``: the acceptance command itself, in a fresh study directory, REPEAT_ACCEPT
  (3) repetitions each;
- figures: wall time per repetition, the median of the per-repetition ratio (new over base), and
  the SHA-256 of every figure file and of ``report.html`` and ``tables.md`` (report case);
- decision rule: the change stays if the report case's median ratio is at most 0.8, the
  acceptance case's median ratio below 1.0, and every figure, ``report.html`` and ``tables.md``
  are byte-identical between base and new; otherwise it is reverted. Reported either way.

Outcome (2026-12-20, sixteenth session, 10.0 min; ``probe-report-parallel.json``): kept by the
rule. ``fgsar report`` 7.86 -> 4.70 s (median ratio 0.627; base 5.9-8.0 s, new 4.3-5.3 s); all 18
outputs byte-identical over the ten renders; the acceptance command 77.4 -> 58.9 s (ratio 0.84),
but its base repetitions ran 58.3 to 77.6 s, so most of that ratio is the machine's noise: the
report's own saving is about 3 s of the command's 55-65 s. The first start of this probe was
stopped after a forked worker, terminated at the pool's end under the command line's SIGTERM
handler, printed a KeyboardInterrupt traceback (once in nine reports); the workers now restore
SIGTERM's default and end by close and join, and the probe ran again from the start on that code.

``python -m benchmarks.probe_report_parallel`` writes ``benchmarks/results/probe-report-parallel.json``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_study import ACCEPTANCE
from benchmarks.probe_coarse_preintegration import ROOT, alternated, write_decision

BASE_COMMIT = "427f6c3"
REPEAT, REPEAT_ACCEPT = 5, 3
REPORT_LIMIT, ACCEPT_LIMIT = 0.8, 1.0


def _one(case, out_path):
    """In a fresh process on the code on ``sys.path``: ``case`` "report" re-renders a copy of
    ``STUDY_DIR`` (timed from this process's start, imports included), "acceptance" runs
    ``ACCEPTANCE`` in a fresh directory; the wall time and, for "report", the outputs' hashes."""
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        if case == "report":
            d = Path(tmp) / "study"
            shutil.copytree(STUDY_DIR, d)  # noqa: F821 - defined by the script alternated() writes
            shutil.rmtree(d / "figures")
            from fgsar.cli import main

            main(["report", str(d)])
            seconds = time.perf_counter() - t0
            files = sorted([p for p in (d / "figures").iterdir()]) + [d / "report.html", d / "tables.md"]
            names = [p.name for p in files]
            hashes = [hashlib.sha256(p.read_bytes()).hexdigest() for p in files]
        else:
            args = list(ACCEPTANCE) + ["--out", str(Path(tmp) / "study")]
            subprocess.run([sys.executable, "-m", "fgsar", *args], check=True, capture_output=True,
                           env=dict(os.environ))
            seconds = time.perf_counter() - t0
            names, hashes = [], []
    np.savez(out_path, seconds=seconds, names=np.array(names), hashes=np.array(hashes))


def run():
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(base)], check=True)
        subprocess.run(["git", "-C", str(base), "checkout", "-q", BASE_COMMIT], check=True)
        study = Path(tmp) / "study"
        subprocess.run([sys.executable, "-m", "fgsar", *ACCEPTANCE, "--out", str(study)], check=True,
                       capture_output=True, cwd=base, env={**__import__("os").environ, "PYTHONPATH": str(base)})
        shutil.rmtree(base)
        consts = {"STUDY_DIR": str(study), "ACCEPTANCE": ACCEPTANCE}
        rep = alternated(_one, consts, ("report",), REPEAT, BASE_COMMIT)["report"]
        acc = alternated(_one, consts, ("acceptance",), REPEAT_ACCEPT, BASE_COMMIT)["acceptance"]
    cases, keep = [], True
    for name, res, limit in (("report", rep, REPORT_LIMIT), ("acceptance", acc, ACCEPT_LIMIT)):
        tb = np.array([float(d["seconds"]) for d in res["base"]])
        tn = np.array([float(d["seconds"]) for d in res["new"]])
        ratio = float(np.median(tn / tb))
        ok = ratio <= limit if name == "report" else ratio < limit
        case = {"case": name, "median_s": float(np.median(tn)), "min_s": float(tn.min()), "max_s": float(tn.max()),
                "base_median_s": float(np.median(tb)), "times_s": {"base": tb.tolist(), "new": tn.tolist()},
                "ratio_new_over_base": ratio, "limit": limit, "met": bool(ok)}
        if name == "report":
            outs = [dict(zip(d["names"].tolist(), d["hashes"].tolist())) for d in res["base"] + res["new"]]
            same = all(o == outs[0] for o in outs)
            case["outputs"] = len(outs[0])
            case["outputs_identical"] = bool(same)
            ok = ok and same
        keep = keep and ok
        cases.append(case)
    return write_decision("probe-report-parallel", __doc__, cases, t0, keep, BASE_COMMIT)


if __name__ == "__main__":
    print(run().read_text())
