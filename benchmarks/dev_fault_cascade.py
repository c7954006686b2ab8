"""The screens' minority rule on clean missions: how often it fires (a development check, 2026-12-24).

One IMU increment +5 m/s (500 m/s^2 over its 10 ms, under the Mission check's 1,000 m/s^2) in the
default U-2 mission (sgps, seed 5, 700 s, at 400 s) made the EKF's gate exclude the pseudoranges
that would have corrected the pulled prediction, epoch after epoch: 474 m RMS aircraft error with
2,442 rows rejected (a cascade), and the batch smoother, started from it, 194 m. The EKF's GNSS
updates now exclude at most a minority of their rows; when a majority fails, the run keeps every
row and the predicted covariance of position, velocity, attitude and clock is scaled until the
update's NIS is its mean (``Updates._inflated``); the graph's code screen likewise rejects only a
minority (``noise.minority``). On clean data neither should happen: a majority of an epoch's
channels 5 sigmas off a consistent prediction is far rarer than one in a million.

Committed before its run. Missions: the default U-2 scenario (1,200 s) and the fighter (600 s),
seeds 7301-7303 (fresh), every receiver; the EKF (its updates counted) and the batch's build
(the graph's code screen). Figures: GNSS updates, updates the minority rule fired in (EKF), epochs
the graph's screen would have rejected a majority in, rows rejected. Reading, fixed before the
runs: the rule is fit for the default if it fires in at most one GNSS update in 10,000 of each
scenario's clean missions. ``python -m benchmarks.dev_fault_cascade`` writes
``benchmarks/results/dev-fault-cascade.json``.

Second part, the batch's IMU-interval screen (``batch._imu_fault``; added later on 2026-12-24,
committed before its run): after the solve, the IMU factor with the largest chi-square beyond the
EKF's 9-row gate (46.1 at 5 sigma) is left out and the graph built and solved again. Missions: as
above with seeds 7311-7313 (fresh), every receiver, the batch. Figures: the largest IMU-factor
chi-square at the solution per mission (the margin under the gate), intervals left out. Reading,
fixed before the runs: fit for the default if no interval is left out on any clean mission (one
would cost a second solve and an interval's information). ``python -m benchmarks.dev_fault_cascade
imu`` writes ``benchmarks/results/dev-imu-screen.json``.

Third part, receiver clock jumps (``GnssUpdates._clock_jump`` and ``GnssRows._clock_jump_m``; added
later on 2026-12-24, committed before its run): a 1 ms jump of the rover clock (every pseudorange
+299,792.458 m from 300 s on; sgps, seed 5, 700 s) gave EKF 213 m RMS, batch 775 m, iSAM2 659 m;
both now detect a jump (the EKF: the innovations' median beyond 5 innovation sigmas; the graph:
the second difference of the code residuals' median beyond 5 of its sigmas) and let the clock
take it. Missions: the U-2 (1,200 s) and the fighter, seeds 7321-7323 (fresh), sgps and dgps (the
receivers with a clock); the EKF, the batch's build and iSAM2 online. Figures: jumps found on
clean missions. Reading, fixed before the runs: fit for the default if none is found.
``python -m benchmarks.dev_fault_cascade clock`` writes ``benchmarks/results/dev-clock-jumps.json``.

Fourth part, range-error jumps (``GnssRows._range_jumps``; added in the next session, 2026-12-24,
committed before its run): one satellite's pseudoranges +30 m from 300 s on (sgps, tuning seed
1001, 600 s) gave the batch 17.0 m RMS and iSAM2 19.3 m (clean 2.9), nothing rejected (the step is
under the code screen's reach); the graph now tests each satellite's residual change between
consecutive epochs (less the median change) against 5 x sqrt(2) white code sigmas and lets a jump
through that channel's range-error step. On tuning seeds 1001-1003 (U-2 1,200 s and the fighter,
sgps and dgps, batch and iSAM2) no jump was found and the statistic's largest value was 3.64 (the
threshold 5). Missions: the U-2 (1,200 s) and the fighter, seeds 7391-7395 (fresh), sgps and dgps;
the batch's build and iSAM2 online. Figures: jumps found, the largest statistic. Reading, fixed
before the runs: fit for the default if no jump is found on any clean mission.
``python -m benchmarks.dev_fault_cascade range`` writes ``benchmarks/results/dev-range-jumps.json``.

Fifth part, the EKF's range-error jumps (``GnssUpdates._range_jump``, the graph's test on the
innovation less the previous post-fit residual; added after the fourth part's run, committed
before its own): the +10 m step on one satellite (sgps, tuning seed 1001, 600 s) gave the EKF 5.89 m
RMS (8 rows rejected), now 2.75 m (clean 2.90). Missions: as the fourth part's with seeds
7396-7400 (fresh), sgps and dgps, the EKF (full order; the paper's filter and the white-bias one
have no range-error states and no test). Figures: jumps found, the largest statistic (threshold 5).
Reading, fixed before the runs: fit for the default if no jump is found on any clean mission.
``python -m benchmarks.dev_fault_cascade rangeekf`` writes ``benchmarks/results/dev-range-jumps-ekf.json``.

Sixth part, both again after a change (the same session, committed before its runs): a jump let
through at once cut the range-error chain on every moderate outlier (dgps, 5 % N(0, 30 m)
outliers: batch 2.6 m RMS against 0.9 m; the suite's outlier test failed), so a first failure now
holds the measurement out and only a second failure at the next epoch confirms a step (the
fourth and fifth parts' runs were of the one-epoch version; same statistic). Missions: as there,
seeds 7401-7405 (graph: batch and iSAM2) and 7406-7410 (EKF), fresh. Figures: jumps confirmed,
pseudoranges rejected (held out by the test or by the screens; on clean data none should be), the
largest statistic. Reading, fixed before the runs: fit for the default if no jump is confirmed and
no pseudorange rejected on any clean mission. ``python -m benchmarks.dev_fault_cascade range2``
and ``rangeekf2`` write ``benchmarks/results/dev-range-jumps-2.json`` and ``dev-range-jumps-ekf-2.json``.

Seventh part, baro jumps (``GraphBuilder._baro_jump``, ``Updates._baro_jump``; the same session,
committed before its run): a +20 m step of the baro from 300 s (sgps, tuning seed 1001, 600 s) gave
EKF 6.4, batch 6.7, iSAM2 8.3 m RMS (clean 2.9); the baro residual's change against its last sample
taken (the graph against the IMU's prediction from the previous estimate, the EKF against its
post-fit residual), beyond 5 sigmas of that change (white noise twice, the Gauss-Markov change),
held out at a first failure and let into the baro error at a second. On tuning seeds 1001-1002
(U-2 1,200 s and the fighter, every receiver, batch and iSAM2) the statistic's largest value was
3.90, the EKF's 3.87 (a first version against the batch's EKF guess reached 9.0: the EKF's height steps at its
updates). Missions: the U-2 (1,200 s) and the fighter, seeds 7411-7415 (fresh), every receiver;
the EKF, the batch's build and iSAM2 online. Figures: baro samples held out, jumps confirmed, the
largest statistic. Reading, fixed before the runs: fit for the default if no sample is held out
and no jump confirmed on any clean mission. ``python -m benchmarks.dev_fault_cascade baro`` writes
``benchmarks/results/dev-baro-jumps.json``.

Eighth part, the baro jumps again after a change (committed before its run): the probe's IMU burst
(ten increments +0.5 m/s) made the EKF confirm false baro jumps (4.90 -> 6.75 m RMS): its reference
was the baro's post-fit residual before the same epoch's GNSS update, which moved the height by
metres while the prediction was off. The EKF's reference is now the sample against the epoch's
final solution, and both estimators confirm a step only if its second failure has the first's size
(a pulled prediction's error grows). Missions: as the seventh part's, seeds 7416-7420 (fresh).
Reading, fixed before the runs: as the seventh's. ``python -m benchmarks.dev_fault_cascade baro2``
writes ``benchmarks/results/dev-baro-jumps-2.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import write

REPO = Path(__file__).resolve().parents[1]
SEEDS = (7301, 7302, 7303)
CASES = (("u2_racetrack.toml", 1200.0), ("fighter_targeting.toml", None))
RECEIVERS = ("sgps", "dgps", "cpgps")
LIMIT = 1e-4


def _counters():
    """Count the EKF's GNSS updates and the runs its minority rule fires in, and the graph screen's
    epochs with a majority failing (wrapping the two; the estimators are not changed)."""
    from fgsar.estimators.ekf import updates
    from fgsar.models import noise

    c = {"ekf_gnss_updates": 0, "ekf_minority_fired": 0, "graph_screened_epochs": 0, "graph_majority_failed": 0}
    cls = next(v for v in vars(updates).values() if isinstance(v, type) and hasattr(v, "_inflated"))
    update, inflated, minority = cls._update, cls._inflated, noise.minority

    def _update(self, x, P, y, H, Rm, minority=False):
        c["ekf_gnss_updates"] += int(minority) * x.shape[0]
        return update(self, x, P, y, H, Rm, minority)

    def _inflated(self, P, y, H, Rm, runs):
        c["ekf_minority_fired"] += int(np.count_nonzero(runs))
        return inflated(self, P, y, H, Rm, runs)

    def _minority(bad):
        bad = np.asarray(bad, bool)
        c["graph_screened_epochs"] += 1
        c["graph_majority_failed"] += int(2 * np.count_nonzero(bad) >= bad.size and bad.any())
        return minority(bad)

    cls._update, cls._inflated, noise.minority = _update, _inflated, _minority
    return c


def main():
    from fgsar.estimators import ekf, graph
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    c = _counters()
    t_start = time.perf_counter()
    cases, summary = [], []
    for name, duration in CASES:
        scen = load_scenario(REPO / "scenarios" / name)
        if duration is not None:
            scen = scen.truncated(duration)
        before = dict(c)
        for rx in RECEIVERS:
            for seed in SEEDS:
                c0 = dict(c)
                m, _, _ = simulate(scen, rx, seed)
                e = ekf.run(m)
                b = graph.build(m, e).builder
                row = {"case": f"{name} {rx} seed {seed}", **{key: c[key] - c0[key] for key in c},
                       "ekf_rejected": int(e.rejected_measurements), "graph_rejected": len(b.rejected)}
                cases.append(row)
                print(row, flush=True)
        d = {key: c[key] - before[key] for key in c}
        fired = d["ekf_minority_fired"] + d["graph_majority_failed"]
        updates = d["ekf_gnss_updates"] + d["graph_screened_epochs"]
        summary.append({"case": f"{name}: the minority rule on clean missions (EKF and the batch's screen)", **d,
                        "rate": fired / max(updates, 1), "limit": LIMIT, "fit_for_default": bool(fired / max(updates, 1) <= LIMIT)})
        print(summary[-1], flush=True)
    summary.append({"case": "wall time", "median_s": round(time.perf_counter() - t_start, 1)})
    print(write("dev-fault-cascade", summary + cases, __doc__))


IMU_SEEDS = (7311, 7312, 7313)


def main_imu():
    import importlib

    from fgsar.estimators import ekf, graph
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    batch_mod = importlib.import_module("fgsar.estimators.graph.batch")
    largest = []
    screen = batch_mod._imu_fault

    def _imu_fault(mg, values, options):  # record the largest chi-square the screen sees
        b = mg.builder
        largest.append(max(2.0 * mg.graph.at(int(b.imu_index[k])).error(values) for k in range(1, mg.n_epochs)))
        return screen(mg, values, options)

    batch_mod._imu_fault = _imu_fault
    t_start = time.perf_counter()
    cases, summary = [], []
    for name, duration in CASES:
        scen = load_scenario(REPO / "scenarios" / name)
        if duration is not None:
            scen = scen.truncated(duration)
        rows = []
        for rx in RECEIVERS:
            for seed in IMU_SEEDS:
                m, _, _ = simulate(scen, rx, seed)
                n0 = len(largest)
                est = graph.batch(m, init=ekf.run(m))
                row = {"case": f"{name} {rx} seed {seed}", "largest_imu_chi2": round(float(largest[n0]), 4),
                       "solves": len(largest) - n0, "rejected": int(est.rejected_measurements)}
                rows.append(row)
                print(row, flush=True)
        cases += rows
        left_out = sum(r["solves"] - 1 for r in rows)
        summary.append({"case": f"{name}: IMU intervals left out by the batch's screen on clean missions",
                        "missions": len(rows), "intervals_left_out": left_out,
                        "largest_imu_chi2": max(r["largest_imu_chi2"] for r in rows), "gate": 46.1,
                        "fit_for_default": left_out == 0})
        print(summary[-1], flush=True)
    summary.append({"case": "wall time", "median_s": round(time.perf_counter() - t_start, 1)})
    print(write("dev-imu-screen", summary + cases, __doc__))


CLOCK_SEEDS = (7321, 7322, 7323)


def _clean_check(receivers, seeds, row_of, summarize, out):
    """The clean-data checks' loop: every scenario of ``CASES``, receiver and seed simulated,
    ``row_of(mission)`` (a dict of figures) per mission, ``summarize(name, rows)`` per scenario
    (first in the file), and the wall time; writes ``benchmarks/results/{out}.json``."""
    from fgsar.scenario import load_scenario
    from fgsar.simulation.simulate import simulate

    t_start = time.perf_counter()
    cases, summary = [], []
    for name, duration in CASES:
        scen = load_scenario(REPO / "scenarios" / name)
        if duration is not None:
            scen = scen.truncated(duration)
        rows = []
        for rx in receivers:
            for seed in seeds:
                m, _, _ = simulate(scen, rx, seed)
                rows.append({"case": f"{name} {rx} seed {seed}", "epochs": int(m.gnss.time_s.size), **row_of(m)})
                print(rows[-1], flush=True)
        cases += rows
        figures = summarize(name, rows)
        summary.append({"case": figures.pop("case"), "missions": len(rows), "epochs": sum(r["epochs"] for r in rows),
                        **figures})
        print(summary[-1], flush=True)
    summary.append({"case": "wall time", "median_s": round(time.perf_counter() - t_start, 1)})
    print(write(out, summary + cases, __doc__))


def _ekf_statistic(attribute):
    """Record the EKF's largest ``attribute`` (a per-run array) after each run; returns the list."""
    from fgsar.estimators.ekf.filter import _Filter

    stats, run0 = [], _Filter.run

    def run(self):  # one run per call in these checks
        out = run0(self)
        stats.append(float(getattr(self, attribute).max()))
        return out

    _Filter.run = run
    return stats


def main_clock():
    from benchmarks.dev_sar_screen import _isam2_builder
    from fgsar.estimators import ekf, graph
    from fgsar.estimators.graph import GraphOptions

    def row_of(m):
        e = ekf.run(m)
        return {"ekf_jumps": int("clock jumps repaired" in e.rejected_by_kind),
                "batch_jumps": len(graph.build(m, e).builder.clock_jumps),
                "isam2_jumps": len(_isam2_builder(m, GraphOptions()).clock_jumps)}

    def summarize(name, rows):
        found = sum(r["ekf_jumps"] + r["batch_jumps"] + r["isam2_jumps"] for r in rows)
        return {"case": f"{name}: receiver clock jumps found on clean missions (EKF, batch, iSAM2)",
                "jumps_found": found, "fit_for_default": found == 0}

    _clean_check(("sgps", "dgps"), CLOCK_SEEDS, row_of, summarize, "dev-clock-jumps")


RANGE_SEEDS = range(7391, 7396)


def _gnss_rejected(kinds):
    """The "gnss N" count of a ``rejected_by_kind`` line."""
    for part in kinds.split(", "):
        if part.startswith("gnss "):
            return int(part.split()[1])
    return 0


def main_range(seeds=RANGE_SEEDS, out="dev-range-jumps"):
    from benchmarks.dev_sar_screen import _isam2_builder
    from fgsar.estimators import ekf, graph
    from fgsar.estimators.graph import GraphOptions

    def row_of(m):
        bb = graph.build(m, ekf.run(m)).builder
        ib = _isam2_builder(m, GraphOptions())
        return {"batch_jumps": len(bb.range_jumps), "isam2_jumps": len(ib.range_jumps),
                "batch_gnss_rejected": sum(r[1] == "gnss" for r in bb.rejected),
                "isam2_gnss_rejected": sum(r[1] == "gnss" for r in ib.rejected),
                "batch_largest_statistic": round(bb.range_jump_stat, 3),
                "isam2_largest_statistic": round(ib.range_jump_stat, 3)}

    def summarize(name, rows):
        found = sum(r["batch_jumps"] + r["isam2_jumps"] for r in rows)
        rejected = sum(r["batch_gnss_rejected"] + r["isam2_gnss_rejected"] for r in rows)
        return {"case": f"{name}: range-error jumps found on clean missions (batch, iSAM2)", "jumps_found": found,
                "gnss_rejected": rejected,
                "largest_statistic": max(max(r["batch_largest_statistic"], r["isam2_largest_statistic"]) for r in rows),
                "threshold": 5.0, "fit_for_default": found == 0 and rejected == 0}

    _clean_check(("sgps", "dgps"), seeds, row_of, summarize, out)


def main_range_ekf(seeds=range(7396, 7401), out="dev-range-jumps-ekf"):
    from fgsar.estimators import ekf

    stats = _ekf_statistic("range_jump_stat")

    def row_of(m):
        e = ekf.run(m)
        return {"ekf_jumps": int("range-error jumps" in e.rejected_by_kind), "ekf_rejected_by_kind": e.rejected_by_kind,
                "ekf_gnss_rejected": _gnss_rejected(e.rejected_by_kind), "ekf_largest_statistic": round(stats[-1], 3)}

    def summarize(name, rows):
        found = sum(r["ekf_jumps"] for r in rows)
        rejected = sum(r["ekf_gnss_rejected"] for r in rows)
        return {"case": f"{name}: range-error jumps found on clean missions (EKF)", "missions_with_jumps": found,
                "gnss_rejected": rejected, "largest_statistic": max(r["ekf_largest_statistic"] for r in rows),
                "threshold": 5.0, "fit_for_default": found == 0 and rejected == 0}

    _clean_check(("sgps", "dgps"), seeds, row_of, summarize, out)


def main_baro(seeds=range(7411, 7416), out="dev-baro-jumps"):
    from benchmarks.dev_sar_screen import _isam2_builder
    from fgsar.estimators import ekf, graph
    from fgsar.estimators.graph import GraphOptions

    stats = _ekf_statistic("baro_jump_stat")

    def row_of(m):
        e = ekf.run(m)
        bb = graph.build(m, e).builder
        ib = _isam2_builder(m, GraphOptions())
        return {"ekf_rejected_by_kind": e.rejected_by_kind, "ekf_largest_statistic": round(stats[-1], 3),
                "batch_held": len(bb.baro_held), "batch_jumps": len(bb.baro_jumps),
                "batch_largest_statistic": round(bb.baro_jump_stat, 3),
                "isam2_held": len(ib.baro_held), "isam2_jumps": len(ib.baro_jumps),
                "isam2_largest_statistic": round(ib.baro_jump_stat, 3)}

    def summarize(name, rows):
        found = sum(r["batch_held"] + r["batch_jumps"] + r["isam2_held"] + r["isam2_jumps"]
                    + ("baro" in r["ekf_rejected_by_kind"]) for r in rows)
        return {"case": f"{name}: baro samples held out or jumps confirmed on clean missions (EKF, batch, iSAM2)",
                "found": found,
                "largest_statistic": max(max(r["ekf_largest_statistic"], r["batch_largest_statistic"],
                                             r["isam2_largest_statistic"]) for r in rows),
                "threshold": 5.0, "fit_for_default": found == 0}

    _clean_check(("sgps", "dgps", "cpgps"), seeds, row_of, summarize, out)


if __name__ == "__main__":
    {"imu": main_imu, "clock": main_clock, "range": main_range, "rangeekf": main_range_ekf,
     "range2": lambda: main_range(range(7401, 7406), "dev-range-jumps-2"),
     "rangeekf2": lambda: main_range_ekf(range(7406, 7411), "dev-range-jumps-ekf-2"), "baro": main_baro,
     "baro2": lambda: main_baro(range(7416, 7421), "dev-baro-jumps-2")}.get(sys.argv[1] if sys.argv[1:] else "", main)()
