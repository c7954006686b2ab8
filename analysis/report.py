"""The comparison report of a Monte Carlo study (HTML, Markdown and CSV tables, PNG figures).

Everything is computed from the stored run files (``fgsar.study.montecarlo``), so
``fgsar report DIR`` re-renders it without recomputing. Statistics as the
paper computes them (``analysis.paper_tables``), plus consistency: the mean
NEES of the aircraft position (3 dof) and of the target (3 dof) over the runs
with the two-sided 95 % chi-square band for the run count.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from analysis.metrics import RunErrors, nees, nees_band, paired_rms_ratio  # noqa: E402
from analysis.paper_tables import (  # noqa: E402
    PAPER_AIRCRAFT,
    PAPER_CPGPS_TARGET_FT,
    PAPER_TARGET_IMPROVEMENT_PCT,
    aircraft_table,
    targeting_table,
)
from analysis.verdict import PAIRED_KEYS, is_paper_mission, nees_outside_sentence, verdict  # noqa: E402
from fgsar.data.io import atomic_path, parallel_outputs  # noqa: E402
from fgsar.study.montecarlo import as_current_format, load_study  # noqa: E402
from fgsar.units import FT_M  # noqa: E402

ORDER = ("ekf", "ekf-white-bias", "ekf-paper", "batch", "batch-fixed", "isam2", "isam2-smoothed", "fixed-lag")
SMOOTHED = ("batch", "batch-fixed", "isam2-smoothed")  # one answer for the whole mission: no "after the first look"


def _errors(arrays):
    return RunErrors(
        time_s=arrays["time_s"], position_n_m=arrays["position_n_m"], velocity_n_mps=arrays["velocity_n_mps"],
        attitude_n_rad=arrays["attitude_n_rad"], position_sigma_m=arrays["position_sigma_m"],
        velocity_sigma_mps=arrays["velocity_sigma_mps"], attitude_sigma_rad=arrays["attitude_sigma_rad"],
        position_cov_n_m2=arrays["position_cov_n_m2"], target_n_m=arrays["target_n_m"],
        target_cov_n_m2=arrays["target_cov_n_m2"],
    )


def summarize(out_dir):
    """Tables of a study: {receiver: {estimator: row}} and the study's meta."""
    runs, failures = load_study(out_dir)
    rows = {}
    meta0 = None
    for receiver, items in runs.items():
        meta0 = items[0][1]
        window = meta0["analysis_window_s"]
        all_looks = meta0["look_times_s"]
        tids = meta0.get("target_ids", [None])
        look_tids = meta0.get("look_target_ids")

        def looks_of(j, all_looks=all_looks, tids=tids, look_tids=look_tids):
            """End times of target j's collections (every collection, for older run files)."""
            if look_tids is None:
                return list(all_looks)
            return [t for t, i in zip(all_looks, look_tids) if i == tids[j]]

        looks = looks_of(0)
        names = [n for n in ORDER if n in items[0][0]]
        rows[receiver] = {}
        for name in names:
            errs = [_errors(res[name]) for res, _ in items if name in res]
            air = aircraft_table(errs, window)
            n_runs = len(errs)
            row = {"runs": n_runs, **{k: np.asarray(v) for k, v in air.items()}}
            if len(looks) >= 2 and errs[0].target_n_m.shape[1]:
                tgt = targeting_table(errs, looks[0], looks[1])
                row.update({k: np.asarray(v) for k, v in tgt.items()})
                k2 = int(np.searchsorted(errs[0].time_s, looks[1]))
                te = np.stack([r.target_n_m[k2, 0] for r in errs])
                tc = np.stack([r.target_cov_n_m2[k2, 0] for r in errs])
                row["target_nees_runs"] = nees(te[:, None], tc[:, None])[:, 0]  # per run, after set 2
                # per NED axis: mean squared error over mean variance (1 where the sigmas are right)
                row["target_sq_over_var_ned"] = np.mean(te**2, axis=0) / np.mean(np.diagonal(tc, axis1=1, axis2=2), axis=0)
                row["target_nees"] = float(row["target_nees_runs"].mean())
            row["more_targets"] = {}
            for j in range(1, len(tids)):  # further targets: their own collections
                lj = looks_of(j)
                if len(lj) >= 2 and errs[0].target_n_m.shape[1] > j:
                    tj = {k: np.asarray(v) for k, v in targeting_table(errs, lj[0], lj[1], target=j).items()}
                    k2 = int(np.searchsorted(errs[0].time_s, lj[1]))
                    te = np.stack([r.target_n_m[k2, j] for r in errs])
                    tc = np.stack([r.target_cov_n_m2[k2, j] for r in errs])
                    tj["target_nees"] = float(nees(te[:, None], tc[:, None]).mean())
                    row["more_targets"][int(tids[j])] = tj
            t = errs[0].time_s
            w = np.flatnonzero((t >= window[0]) & (t <= window[1]))
            sample = w[:: max(1, w.size // 20)]  # 20 epochs across the window (the epochs are correlated)
            pe = np.stack([r.position_n_m[sample] for r in errs])
            pc = np.stack([r.position_cov_n_m2[sample] for r in errs])
            row["position_nees"] = float(nees(pe, pc).mean()) if np.all(np.isfinite(pc)) else float("nan")
            row["nees_band"] = nees_band(n_runs, 3)
            row["compute_time_s"] = float(np.median([res[name]["compute_time_s"] for res, _ in items if name in res]))
            ept = np.concatenate([res[name]["epoch_compute_time_s"] for res, _ in items if name in res])
            row["epoch_ms_median"] = float(np.median(ept) * 1e3) if ept.size and ept.any() else float("nan")
            row["epoch_ms_p99"] = float(np.percentile(ept, 99) * 1e3) if ept.size and ept.any() else float("nan")
            row["state_count"] = int(items[0][0][name]["state_count"])
            fixed = [res[name]["ambiguity_fixed"] for res, _ in items if name in res and "ambiguity_fixed" in res[name]]
            if fixed:
                row["fixed_pct"] = float(100.0 * np.mean(np.concatenate(fixed)))
            rows[receiver][name] = row
        for base, key in PAIRED_KEYS.items():
            if base in names:
                for name in names:
                    if name not in PAIRED_KEYS:
                        rows[receiver][name][key] = _paired_with_ekf(items, name, window, looks, base)
    return rows, meta0, runs, failures


def _paired_with_ekf(items, name, window, looks, base="ekf"):
    """RMS of ``name`` over the EKF's on the runs that have both, with paired 95 % intervals:
    aircraft 3-D position over the analysed window, 3-D target after each of the first two SAR
    sets (a smoother after the second only, when there are two)."""
    both = [res for res, _ in items if name in res and base in res]
    out = {"runs": len(both)}
    if not both:
        return out
    t = both[0][base]["time_s"]
    w = (t >= window[0]) & (t <= window[1])

    def per_run(est, f):
        return np.array([f(res[est]) for res in both])

    def air(r):
        return float(np.mean(np.sum(r["position_n_m"][w] ** 2, axis=-1)))

    out["position"] = paired_rms_ratio(per_run(name, air), per_run(base, air))
    if both[0][base]["target_n_m"].shape[1]:
        for i, key in list(enumerate(("target_set1", "target_set2")))[: len(looks)]:
            k = int(np.searchsorted(t, looks[i]))
            if (name in SMOOTHED and i == 0 and len(looks) > 1) or k >= t.size:
                continue  # a smoother's one answer is shown after the second set, as in the target table

            def tgt(r, k=k):
                return float(np.sum(r["target_n_m"][k, 0] ** 2))

            out[key] = paired_rms_ratio(per_run(name, tgt), per_run(base, tgt))
    return out


def _ratio(x):
    """'0.97 (0.95 – 0.99)' for a (ratio, low, high) triple."""
    if x is None or not np.isfinite(x[0]):
        return "—"
    return f"{x[0]:.3f} ({x[1]:.3f} – {x[2]:.3f})"


def _f(x, fmt="{:.2f}"):
    if x is None:
        return "—"
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        return "—" if not np.isfinite(x) else fmt.format(float(x))
    return " / ".join("—" if not np.isfinite(v) else fmt.format(v) for v in x)


PAPER_FILTER_STATES = {"sgps": 18, "dgps": 18, "cpgps": 20}  # paper.md
def _verdict_table(records):
    body = []
    for x in records:
        body.append([x["receiver"], x["estimator"], x["against"], str(x["runs"]), _ratio(x["aircraft"]),
                     x["aircraft_verdict"], _ratio(x["target_set1"]), _ratio(x["target_set2"]), x["target_verdict"],
                     f"{x['rms_position_ft']:.2f} / {x['rms_position_ft_against']:.2f}",
                     _f(x["paper_rms_position_ft"]), _f(x["improvement_pct_against"], "{:.1f}"),
                     _f(x["paper_improvement_pct"], "{:.1f}")])
    return ("Each graph estimator against each EKF on the same runs: RMS error over the EKF's with "
            "the paired 95 % bootstrap interval (below 1: the graph is better; an interval that holds 1 is a tie); "
            "aircraft 3-D position over the window, 3-D target after each SAR set (a smoother's one answer after "
            "the last); the paper's figures beside ours (feet)",
            ["receiver", "graph", "against", "runs", "aircraft RMS ratio", "aircraft", "target ratio, set 1",
             "target ratio, set 2", "target", "RMS position ft (graph / EKF)", "paper EKF RMS position ft",
             "EKF target improvement set 1 to 2 (%)", "paper improvement (%)"], body)


def _state_table(rows):
    from fgsar.simulation.sensors import PAPER_TRUTH_STATES, truth_state_counts

    body = []
    for receiver, ests in rows.items():
        ours = truth_state_counts(receiver)
        paper = PAPER_TRUTH_STATES.get(receiver, (None,) * 4)
        n_ekf = ests["ekf"]["state_count"] if "ekf" in ests else None
        if n_ekf is not None and "ekf-white-bias" in ests:
            n_ekf = f"{n_ekf} (ekf-white-bias {ests['ekf-white-bias']['state_count']})"
        graph = next((r["state_count"] for n, r in ests.items() if not n.startswith("ekf")), None)
        body.append([receiver, f"{ours[3]} ({ours[0]} / {ours[1]} / {ours[2]})",
                     f"{paper[3]} ({paper[0]} / {paper[1]} / {paper[2]})" if paper[3] else "—",
                     str(PAPER_FILTER_STATES.get(receiver, "—")), str(n_ekf) if n_ekf is not None else "—",
                     str(graph) if graph is not None else "—"])
    return ("Model sizes: truth-model states (INS / GPS / SAR), the paper's filter, our EKF, and the "
            "graph's variable dimension for the whole mission", ["receiver", "truth model (ours)", "truth model (paper)",
                                                               "paper EKF states", "our EKF states",
                                                               "graph dimension"], body)


def _tables(rows, paper_mission):
    """(title, header, body rows) of each table; the paper's rows only on the paper's mission
    (``analysis.verdict.is_paper_mission``)."""
    air = []
    tgt = []
    cons = []
    for receiver, ests in rows.items():
        p = PAPER_AIRCRAFT.get(receiver) if paper_mission else None
        if p:
            air.append([receiver, "paper (EKF, 1999)", "", _f(p[0]), _f(p[1]), _f(p[2]), _f(p[3], "{:.2e}")])
        for name, r in ests.items():
            label = f"{name} ({r['fixed_pct']:.0f} % of epochs fixed)" if "fixed_pct" in r else name
            air.append([receiver, label, str(r["runs"]), _f(r["position_ft"]), _f(r["rms_position_ft"]),
                        _f(r["velocity_fps"]), _f(r["attitude_rad"], "{:.2e}")])
        pct = PAPER_TARGET_IMPROVEMENT_PCT.get(receiver) if paper_mission else None
        if pct is not None:
            ini = PAPER_CPGPS_TARGET_FT["initial"] if receiver == "cpgps" else None
            fin = PAPER_CPGPS_TARGET_FT["final"] if receiver == "cpgps" else None
            tgt.append([receiver, "paper (EKF, 1999)", _f(ini), _f(fin), "—", _f(pct)])
        for name, r in ests.items():
            if "final_ft" in r:
                smoothed = name in SMOOTHED
                tgt.append([receiver, name, "—" if smoothed else _f(r["initial_ft"]), _f(r["final_ft"]),
                            _f(r["rms_final_ft"]), "—" if smoothed else _f(r["improvement_pct"])])
            for tid, tj in r.get("more_targets", {}).items():
                smoothed = name in SMOOTHED
                tgt.append([receiver, f"{name}, target {tid} (NEES {tj['target_nees']:.2f})",
                            "—" if smoothed else _f(tj["initial_ft"]), _f(tj["final_ft"]), _f(tj["rms_final_ft"]),
                            "—" if smoothed else _f(tj["improvement_pct"])])
            lo, hi = r["nees_band"]
            cons.append([receiver, name, str(r["runs"]), _f(r["position_nees"]), _f(r.get("target_nees")),
                         f"{lo:.2f} – {hi:.2f}", _f(r["compute_time_s"], "{:.1f}"), _f(r["epoch_ms_median"], "{:.1f}"),
                         _f(r["epoch_ms_p99"], "{:.1f}"), str(r["state_count"])])
    return [
        _verdict_table(verdict(rows, paper_mission)[0]),
        _state_table(rows),
        ("Aircraft errors over the analysed window (time average of the ensemble RMS, as the paper)",
         ["receiver", "estimator", "runs", "position lat/lon/alt (ft)", "RMS position (ft)", "velocity N/E/D (ft/s)",
          "attitude N/E/D (rad)"], air),
        ("Target errors: RMS per axis N/E/D after the first and the second SAR set (ft), each set scored after "
         "its collection's last sample; smoothers have one whole-mission answer. With several targets, the "
         "first target's rows carry the estimator's name alone, the others name the target and its NEES", ["receiver", "estimator", "after set 1 (ft)", "after set 2 (ft)",
                                  "RMS 3-D after set 2 (ft)", "improvement (%)"], tgt),
        ("Consistency and cost: mean NEES (3 dof) of the aircraft position (20 epochs of the window) and of the "
         "target after set 2, against the 95 % band; median compute time per run and per epoch (iSAM2 and the "
         "fixed-lag smoother of one run share the factors' building, which each one's time counts in full). "
         + nees_outside_sentence(rows),
         ["receiver", "estimator", "runs", "position NEES", "target NEES", "95 % band", "run (s)", "epoch median (ms)",
          "epoch p99 (ms)", "states"], cons),
    ]


def _save_png(fig, path, **kw):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png", **kw)
    plt.close(fig)


def _time_axes(ax, ylabel, title, which="major"):
    """Label, grid, legend and title of a plot against mission time."""
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which=which)
    ax.legend(fontsize=7)
    ax.set_title(title)


def with_metres(ax, x=False, y=True):
    """Metres as the secondary axis of a plot drawn in feet (the paper's unit: every length in
    the reports' tables and figures is in feet first, issue 22): right for y, top for x."""
    to_m = (lambda ft: ft * FT_M, lambda m: m / FT_M)
    if y:
        sec = ax.secondary_yaxis("right", functions=to_m)
        sec.set_ylabel(ax.get_ylabel().replace("(ft)", "(m)"))
    if x:
        sec = ax.secondary_xaxis("top", functions=to_m)
        sec.set_xlabel(ax.get_xlabel().replace("(ft)", "(m)"))


CHI2_2DOF_95 = 5.991464547107979  # chi-square 95 % point, 2 degrees of freedom


def _ellipse(ax, cov2, k2, **kw):
    """Draw the ellipse ``x' cov^-1 x = k2`` (east on x, north on y) centred at zero."""
    from matplotlib.patches import Ellipse

    vals, vecs = np.linalg.eigh(cov2)
    vals = np.maximum(vals, 0.0)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    ax.add_patch(Ellipse((0.0, 0.0), 2 * np.sqrt(k2 * vals[1]), 2 * np.sqrt(k2 * vals[0]), angle=angle, fill=False, **kw))


def _target_looks(meta):
    """[(target index, target id, end times of its collections)] of a run's meta (older run files
    without target ids: one target, every collection)."""
    looks = list(meta["look_times_s"])
    tids = meta.get("target_ids") or [None]
    look_tids = meta.get("look_target_ids")
    if look_tids is None:
        return [(0, tids[0], looks)]
    return [(j, tid, [t for t, i in zip(looks, look_tids) if i == tid]) for j, tid in enumerate(tids)]


def _ellipse_figure(receiver, items, names, fig_dir, target=0, tid=None, looks=None):
    """Horizontal target errors after each SAR set of one target: per-run errors, the mean
    estimator covariance's 95 % ellipse (solid) and the ensemble's (dashed)."""
    looks = items[0][1]["look_times_s"] if looks is None else looks
    if not looks or items[0][0][names[0]]["target_n_m"].shape[1] <= target:
        return None
    fig, axes = plt.subplots(1, len(looks), figsize=(5.2 * len(looks), 5.0), squeeze=False, layout="constrained")
    for i, (ax, lk) in enumerate(zip(axes[0], looks)):
        for c, name in enumerate(names):
            if name in SMOOTHED and i < len(looks) - 1:
                continue  # a smoother's one answer is shown after the last set
            t = items[0][0][name]["time_s"]
            k = min(int(np.searchsorted(t, lk)), t.size - 1)
            e = np.stack([res[name]["target_n_m"][k, target, :2] for res, _ in items if name in res])[:, ::-1] / FT_M
            cov = np.stack([res[name]["target_cov_n_m2"][k, target, :2, :2] for res, _ in items if name in res])
            cov = cov[:, ::-1, ::-1].mean(axis=0) / FT_M**2
            color = f"C{c}"
            ax.plot(e[:, 0], e[:, 1], ".", ms=3, color=color, alpha=0.6)
            _ellipse(ax, cov, CHI2_2DOF_95, color=color, lw=1.2, label=f"{name} (estimator)")
            if e.shape[0] >= 3:
                _ellipse(ax, np.cov(e.T), CHI2_2DOF_95, color=color, lw=1.0, ls="--")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0, color="0.7", lw=0.5)
        ax.set_xlabel("east error (ft)")
        ax.set_ylabel("north error (ft)")
        with_metres(ax, x=True)
        ax.set_title(f"after SAR set {i + 1} ({lk:g} s)")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=7)
    which = "target" if len(items[0][1].get("target_ids") or [None]) == 1 else f"target {tid}"
    fig.suptitle(f"{receiver}: {which} horizontal error, 95 % ellipses (solid: estimator, dashed: ensemble), "
                 f"{len(items)} runs", fontsize=9)
    path = fig_dir / (f"ellipses_{receiver}.png" if target == 0 else f"ellipses_{receiver}_target{tid}.png")
    _save_png(fig, path, bbox_inches="tight")
    return (f"{receiver}: {which} error ellipses after each of its SAR sets", path)


def _compute_time_figure(receiver, items, names, fig_dir):
    """Median over runs of each estimator's per-epoch compute time."""
    fig, ax = plt.subplots(figsize=(9, 3.5))
    drawn = False
    for name in names:
        if name in SMOOTHED:
            continue  # no per-epoch time of its own (iSAM2's smoothed answer carries the online times)
        ept = np.stack([res[name]["epoch_compute_time_s"] for res, _ in items if name in res])
        if not ept.any():
            continue
        t = items[0][0][name]["time_s"]
        ax.plot(t, np.median(ept, axis=0) * 1e3, lw=0.8, label=f"{name} (median of {ept.shape[0]} runs)")
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.set_yscale("log")
    _time_axes(ax, "compute time per epoch (ms)", f"{receiver}: per-epoch compute time", which="both")
    path = fig_dir / f"compute_{receiver}.png"
    _save_png(fig, path, bbox_inches="tight")
    return (f"{receiver}: per-epoch compute time", path)


def _ground_track_figure(scenario_path, duration_s, fig_dir):
    """The scenario's ground track with each SAR look's line of sight to its target."""
    from fgsar.errors import FgsarError
    from fgsar.models import earth
    from fgsar.scenario import load_scenario

    try:
        scen = load_scenario(scenario_path).truncated(duration_s)
    except (FgsarError, ValueError):
        return None  # the study's scenario file is gone or changed: no track
    kin = scen.profile().kinematics(np.arange(0.0, duration_s + 1e-9, 1.0))
    lat0, lon0, h0 = kin.lla[0]
    r_n, r_e = earth.radii_of_curvature(lat0)

    def ne_km(lla):
        lla = np.atleast_2d(lla)
        return ((lla[:, 1] - lon0) * (r_e + h0) * np.cos(lat0) / 1e3, (lla[:, 0] - lat0) * (r_n + h0) / 1e3)

    fig, ax = plt.subplots(figsize=(7, 7))
    x, y = ne_km(kin.lla)
    ax.plot(x, y, lw=1.2, label=f"aircraft track, 0-{duration_s:g} s")
    ax.plot(x[0], y[0], "go", label="start")
    for tg in scen.sar.targets:
        tx, ty = ne_km(np.array(tg.lla))
        ax.plot(tx, ty, "k^", ms=8)
        ax.annotate(f"target {tg.target_id}", (tx[0], ty[0]), textcoords="offset points", xytext=(5, 5), fontsize=8)
    targets = {tg.target_id: np.array(tg.lla) for tg in scen.sar.targets}
    for i, lk in enumerate(scen.sar.looks):
        j = int(np.argmin(np.abs(kin.t_s - lk.time_s)))
        tx, ty = ne_km(targets[lk.target_id])
        ax.plot([x[j], tx[0]], [y[j], ty[0]], "r-", lw=0.8, label="SAR line of sight" if i == 0 else None)
        ax.annotate(f"{lk.time_s:g} s", (x[j], y[j]), textcoords="offset points", xytext=(5, -10), fontsize=8,
                    color="r")
    bx, by = ne_km(np.array(scen.gps.base_lla))
    ax.plot(bx, by, "bs", label="reference station (dgps, cpgps)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east of start (km)")
    ax.set_ylabel("north of start (km)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{scen.name}: ground track and SAR look geometry")
    path = fig_dir / "ground_track.png"
    _save_png(fig, path, bbox_inches="tight")
    return ("ground track and SAR look geometry", path)


def _position_figure(receiver, items, names, fig_dir):
    """Ensemble RMS position error and estimator sigma per axis against mission time."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    for name in names:
        t = items[0][0][name]["time_s"]
        e = np.stack([res[name]["position_n_m"] for res, _ in items if name in res]) / FT_M
        s = np.stack([res[name]["position_sigma_m"] for res, _ in items if name in res]) / FT_M
        for i, ax in enumerate(axes):
            (line,) = ax.plot(t, np.sqrt(np.mean(e[:, :, i] ** 2, axis=0)), lw=1.0, label=f"{name} RMS error")
            ax.plot(t, np.sqrt(np.mean(s[:, :, i] ** 2, axis=0)), lw=0.8, ls="--", color=line.get_color(),
                    label=f"{name} sigma")
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"{'NED'[i]} position (ft)")
        with_metres(ax)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("mission time (s)")
    fig.suptitle(f"{receiver}: ensemble RMS position error (solid) and estimator sigma (dashed), {len(items)} runs")
    path = fig_dir / f"position_{receiver}.png"
    _save_png(fig, path)
    return (f"{receiver}: aircraft position", path)


def _target_figure(receiver, items, names, fig_dir):
    """Target error norm over time (online estimators) and the smoothed answers, per target."""
    fig, ax = plt.subplots(figsize=(9, 3.5))
    per_target = _target_looks(items[0][1])
    for c, name in enumerate(names):
        t = items[0][0][name]["time_s"]
        for j, tid, _ in per_target:
            e = [res[name]["target_n_m"][:, j] for res, _ in items if name in res and res[name]["target_n_m"].shape[1] > j]
            if e:
                e = np.stack(e) / FT_M
                ax.plot(t, np.sqrt(np.mean(np.sum(e**2, axis=-1), axis=0)), lw=1.0, color=f"C{c}",
                        ls=("-", "--", "-.", ":")[j % 4], label=name if len(per_target) == 1 else f"{name}, target {tid}")
    for lk in items[0][1]["look_times_s"]:
        ax.axvline(lk, color="k", lw=0.6, ls=":")
    _time_axes(ax, "RMS 3-D target error (ft)", f"{receiver}: target error (dotted: SAR looks)")
    with_metres(ax)
    path = fig_dir / f"target_{receiver}.png"
    _save_png(fig, path, bbox_inches="tight")
    return (f"{receiver}: target", path)


def _nees_figure(receiver, items, names, fig_dir):
    """Position NEES over time against the two-sided 95 % band for the run count."""
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for name in names:
        t = items[0][0][name]["time_s"]
        e = np.stack([res[name]["position_n_m"] for res, _ in items if name in res])
        c = np.stack([res[name]["position_cov_n_m2"] for res, _ in items if name in res])
        if np.all(np.isfinite(c)):
            runs_of = "" if e.shape[0] == len(items) else f" ({e.shape[0]} runs: its own band is wider)"
            ax.plot(t, nees(e, c).mean(axis=0), lw=0.8, label=name + runs_of)
    lo, hi = nees_band(len(items), 3)
    ax.axhspan(lo, hi, color="0.85", label="95 % band")
    ax.set_yscale("log")
    _time_axes(ax, "mean position NEES (3 dof)", f"{receiver}: position NEES over {len(items)} runs")
    path = fig_dir / f"nees_{receiver}.png"
    _save_png(fig, path, bbox_inches="tight")
    return (f"{receiver}: position NEES", path)


def _figures(runs, fig_dir, scenario_path=None, workers=None):
    """Every figure of the report, drawn on ``workers`` processes (``parallel_outputs``; None:
    the available cores): [(title, path)] in the page's order."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    if scenario_path is not None:
        meta = next(iter(runs.values()))[0][1]
        jobs.append((_ground_track_figure, (scenario_path, meta["duration_s"], fig_dir)))
    for receiver, items in runs.items():
        names = [n for n in ORDER if n in items[0][0]]
        args = (receiver, items, names, fig_dir)
        jobs += [(_position_figure, args), (_target_figure, args), (_nees_figure, args)]
        jobs += [(_ellipse_figure, (*args, j, tid, lks)) for j, tid, lks in _target_looks(items[0][1])]
        jobs.append((_compute_time_figure, args))
    return [out for out in parallel_outputs(jobs, workers) if out is not None]


#: A check the page runs on itself once loaded: figures that failed to load and tables without
#: rows are counted into #page-check (read by the headless-browser test) and shown in red.
PAGE_CHECK = """<p id="page-check"></p>
<script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var tables = Array.prototype.slice.call(document.querySelectorAll("table"));
  var empty = tables.filter(function (t) { return t.rows.length < 2; });
  var el = document.getElementById("page-check");
  el.setAttribute("data-images", imgs.length);
  el.setAttribute("data-broken", broken.map(function (i) { return i.getAttribute("src"); }).join(" "));
  el.setAttribute("data-tables", tables.length);
  el.setAttribute("data-empty-tables", empty.length);
  if (broken.length || empty.length) {
    el.textContent = "This page is incomplete: " + broken.length + " figure(s) did not load, " +
      empty.length + " table(s) have no rows.";
    el.style.color = "red";
  }
});
</script>"""


def _jsonable(x):
    if isinstance(x, np.ndarray | np.generic | tuple):
        return np.asarray(x).tolist()
    raise TypeError(type(x))


def render(template, **context):
    """A page from ``analysis/templates`` (Jinja2, autoescaped; the page check is its own block)."""
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    env = Environment(loader=FileSystemLoader(Path(__file__).parent / "templates"),
                      autoescape=select_autoescape(["html", "j2"]))
    return env.get_template(template).render(page_check=PAGE_CHECK, **context)


def write_report(out_dir, workers=None):
    """Write report.html, tables.md, tables CSV and figures into ``out_dir``; returns (path, headline).
    All of them or none (``fgsar.data.io.output_set``). The figures are drawn on ``workers``
    processes (None: the available cores)."""
    from fgsar.data.io import output_set

    with output_set():
        return _write_report(out_dir, workers)


def _write_report(out_dir, workers=None):
    out = Path(out_dir)
    rows, meta, runs, failures = summarize(out)
    paper_mission = is_paper_mission(meta.get("scenario"))
    tables = _tables(rows, paper_mission)
    manifest = {}
    if (out / "study.json").exists():
        manifest = as_current_format(json.loads((out / "study.json").read_text()))
    figs = _figures(runs, out / "figures", manifest.get("scenario"), workers)
    md = []
    for title, header, body in tables:
        md.append(f"### {title}\n")
        md.append("| " + " | ".join(header) + " |")
        md.append("|" + "---|" * len(header))
        md.extend("| " + " | ".join(r) + " |" for r in body)
        md.append("")
    with atomic_path(out / "tables.md") as tmp:
        Path(tmp).write_text("\n".join(md))
    for i, (_title, header, body) in enumerate(tables):
        with atomic_path(out / f"table{i + 1}.csv") as tmp:
            with open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                w.writerows(body)
    records, sentences = verdict(rows, paper_mission)
    with atomic_path(out / "verdict.json") as tmp:
        Path(tmp).write_text(json.dumps({"sentences": sentences, "rows": records}, indent=1, default=_jsonable))
    about = [(key, str(manifest[key])) for key in ("scenario", "receivers", "estimators", "seeds", "executor",
                                                     "machine", "versions") if key in manifest]
    about.append(("finished runs per receiver", ", ".join(f"{r} {len(items)}" for r, items in runs.items())))
    about.append(("mission", f"{meta['duration_s']:.0f} s, SAR collections ending at {meta['look_times_s']} s "
                             f"({meta.get('sar_samples', '?')} samples; targets scored after each collection's last "
                             f"sample), analysed window {meta['analysis_window_s']} s"))
    about.append(("terrain-height constraint",
                  "used by every estimator (the default, where the Mission gives terrain heights)"
                  if meta.get("height_constraint") else "not used (the Missions give no terrain height)"))
    if failures:
        about.append(("failed runs (not in the tables)", str(failures)))
    if manifest.get("scenario") and not any(p.name == "ground_track.png" for _, p in figs):
        about.append(("ground track", f"not drawn: the scenario file {manifest['scenario']} could not be read"))
    page = render("report.html.j2", title=f"fgsar: factor graph vs EKF, {meta['scenario']}", sentences=sentences,
                  tables=tables, figures=[(title, f"figures/{path.name}") for title, path in figs], about=about,
                  paper_mission=paper_mission)
    path = out / "report.html"
    with atomic_path(path) as tmp:
        Path(tmp).write_text(page)
    head = [*sentences, "", "receiver   estimator        RMS position (ft)   target after set 2 (ft)   position NEES"]
    for receiver, ests in rows.items():
        for name, r in ests.items():
            head.append(f"{receiver:10s} {name:16s} {float(r['rms_position_ft']):>10.2f}"
                        f"   {float(r.get('rms_final_ft', np.nan)):>18.1f}   {r['position_nees']:>16.2f}")
    return path, "\n".join(head)
