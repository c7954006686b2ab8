"""One mission, several estimators: the comparison page of ``fgsar compare``.

For a Mission, simulated or recorded, the page shows what needs no truth: each estimator's
trajectory against the first one's (the reference) with its own 2-sigma envelope, the target
estimates with their 95 % error ellipses, the truth-free consistency figure (the EKF's
normalized innovations against their chi-square band, a graph's reduced chi-square), the
rejected measurements and the compute time. With a Truth file it adds the errors, their
3-sigma envelopes and the NEES. The layout is the template ``templates/compare.html.j2``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from analysis.metrics import nees, run_errors  # noqa: E402
from analysis.report import CHI2_2DOF_95, _ellipse, _save_png, _time_axes, render, with_metres  # noqa: E402
from fgsar.data.estimate import chi2_band  # noqa: E402
from fgsar.models import earth  # noqa: E402
from fgsar.units import FT_M as M_PER_FT  # noqa: E402  (lengths in feet first, as in the study report)

FIGURES = ("trajectory", "targets", "nis", "compute")  # figures/<name>.png, each when it has data
NIS_WINDOW = 100  # standardized innovations per point of the NIS figure (a CHOICE: about 20 s of sgps updates)


def truth_mismatch(mission, truth):
    """What makes ``truth`` not the Truth of ``mission`` (its epochs, its targets), or None."""
    from analysis.metrics import _truth_index

    try:
        _truth_index(truth, mission.gnss.time_s)
    except ValueError:
        return "/nav_time_s does not hold the mission's GNSS epochs"
    missing = sorted(set(int(x) for x in mission.targets.target_id) - set(int(x) for x in truth.target_id))
    return f"/target_id lacks target(s) {missing} of the mission" if missing else None


def _ned(ref_e_m):
    """(n, 3, 3) ECEF-to-NED rotations at the reference positions."""
    lla = earth.ecef_to_geodetic(ref_e_m)
    return np.swapaxes(earth.ned_to_ecef_matrix(lla[:, 0], lla[:, 1]), -1, -2)


def _sigma(cov):
    return np.sqrt(np.maximum(np.diagonal(cov, axis1=-2, axis2=-1), 0.0))


def _trajectory_figure(ests, truth, fig_dir):
    """North, east, down of each estimator against the reference (or the truth), with each
    estimator's 2-sigma (3-sigma against the truth) envelope."""
    ref_name, ref = next(iter(ests.items()))
    k_sig = 3.0 if truth is not None else 2.0
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    for c, (name, est) in enumerate(ests.items()):
        if truth is not None:
            r = run_errors(est, truth)
            d, sig = r.position_n_m / M_PER_FT, r.position_sigma_m / M_PER_FT
        else:
            d = np.einsum("nij,nj->ni", _ned(ref.position_e_m), est.position_e_m - ref.position_e_m) / M_PER_FT
            sig = _sigma(est.position_cov_n_m2) / M_PER_FT
        t = est.time_s
        for i, ax in enumerate(axes):
            if truth is not None or name != ref_name:
                ax.plot(t, d[:, i], lw=0.8, color=f"C{c}", label=name)
            ax.fill_between(t, -k_sig * sig[:, i], k_sig * sig[:, i], color=f"C{c}", alpha=0.12, lw=0,
                            label=f"{name} +-{k_sig:g} sigma" if i == 0 else None)
    what = "error against the truth" if truth is not None else f"difference from {ref_name}"
    for i, (ax, axis) in enumerate(zip(axes, ("north", "east", "down"))):
        ax.set_ylabel(f"{axis} (ft)")
        with_metres(ax)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("mission time (s)")
    fig.suptitle(f"aircraft position: {what}", fontsize=10)
    path = fig_dir / f"{FIGURES[0]}.png"
    _save_png(fig, path, bbox_inches="tight")
    return (f"Aircraft position, {what}, with each estimator's {k_sig:g}-sigma envelope", path)


def _target_figure(ests, truth, fig_dir):
    """Each estimator's final horizontal target estimate with its 95 % ellipse, about the
    reference estimate (or the truth)."""
    ref_name, ref = next(iter(ests.items()))
    tids = [int(t) for t in ref.target_id]
    if not tids:
        return None
    fig, axes = plt.subplots(1, len(tids), figsize=(5.2 * len(tids), 5.0), squeeze=False, layout="constrained")
    for ax, (j, tid) in zip(axes[0], enumerate(tids)):
        if truth is not None:
            centre = truth.target_position_e_m[int(np.flatnonzero(truth.target_id == tid)[0])]
            label0 = "truth"
        else:
            centre = ref.target_position_e_m[-1, j]
            label0 = f"{ref_name} (reference)"
        c_ne = _ned(centre[None])[0]
        for c, (name, est) in enumerate(ests.items()):
            d = c_ne @ (est.target_position_e_m[-1, j] - centre) / M_PER_FT
            cov = (c_ne @ est.target_cov_e_m2[-1, j] @ c_ne.T)[:2, :2][::-1, ::-1] / M_PER_FT**2  # (E, N)
            ax.plot(d[1], d[0], "o", ms=4, color=f"C{c}")
            before = len(ax.patches)
            _ellipse(ax, cov, CHI2_2DOF_95, color=f"C{c}", lw=1.2, label=name)
            for p in ax.patches[before:]:
                p.set_center((d[1], d[0]))
        ax.plot(0.0, 0.0, "k+", ms=10, label=label0)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.set_xlabel("east (ft)")
        ax.set_ylabel("north (ft)")
        with_metres(ax, x=True)
        ax.set_title(f"target {tid}, final estimates")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("target: final horizontal estimates with 95 % ellipses", fontsize=10)
    path = fig_dir / f"{FIGURES[1]}.png"
    _save_png(fig, path, bbox_inches="tight")
    return ("Target estimates with their 95 % error ellipses", path)


def _nis_figure(ests, fig_dir):
    """Mean squared standardized innovation over consecutive windows, against the chi-square
    95 % band of a window."""
    have = {n: e for n, e in ests.items() if e.innovations_standardized.size >= NIS_WINDOW}
    if not have:
        return None
    fig, ax = plt.subplots(figsize=(9, 3.5))
    lo, hi = chi2_band(NIS_WINDOW)
    for c, (name, est) in enumerate(have.items()):
        w = est.innovations_standardized
        m = w[: w.size // NIS_WINDOW * NIS_WINDOW].reshape(-1, NIS_WINDOW)
        ax.plot(np.arange(m.shape[0]) * NIS_WINDOW, np.mean(m**2, axis=1), lw=0.9, color=f"C{c}", label=name)
    ax.axhspan(lo, hi, color="0.5", alpha=0.15, label=f"95 % band for {NIS_WINDOW} innovations")
    ax.axhline(1.0, color="0.4", lw=0.6)
    ax.set_xlabel("innovation number")
    ax.set_ylabel(f"mean squared standardized innovation ({NIS_WINDOW} a point)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("normalized innovations (a check that needs no truth)")
    path = fig_dir / f"{FIGURES[2]}.png"
    _save_png(fig, path, bbox_inches="tight")
    return ("Normalized innovations against their chi-square band", path)


def _compute_figure(ests, fig_dir):
    online = {n: e for n, e in ests.items() if not e.smoothed and e.epoch_compute_time_s.any()}
    if not online:
        return None
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for c, (name, est) in enumerate(online.items()):
        ax.plot(est.time_s, np.maximum(est.epoch_compute_time_s, 1e-6) * 1e3, lw=0.7, color=f"C{c}", label=name)
    ax.set_yscale("log")
    _time_axes(ax, "compute time per epoch (ms)", "per-epoch compute time of the online estimators", which="both")
    path = fig_dir / f"{FIGURES[3]}.png"
    _save_png(fig, path, bbox_inches="tight")
    return ("Per-epoch compute time", path)


def _row(name, est, truth):
    band = chi2_band(est.chi2_dof) if est.chi2_dof > 0 else (np.nan, np.nan)
    row = {
        "name": name, "kind": "smoothed" if est.smoothed else "online", "states": est.state_count,
        "time_s": f"{est.compute_time_s:.2f}",
        "chi2": "-" if est.chi2_dof <= 0 else f"{est.chi2_per_dof:.3f}",
        "band": "-" if est.chi2_dof <= 0 else f"{band[0]:.3f}-{band[1]:.3f} ({est.chi2_dof} dof)",
        "rejected": est.rejected_measurements,
        "rejected_kinds": est.rejected_by_kind,
    }
    if est.target_id.size:
        lla = earth.ecef_to_geodetic(est.target_position_e_m[-1, 0])
        row["target"] = f"{np.degrees(lla[0]):.6f}, {np.degrees(lla[1]):.6f}, {lla[2] / M_PER_FT:.0f} ft ({lla[2]:.1f} m)"
        sig = float(np.sqrt(np.trace(est.target_cov_e_m2[-1, 0])))
        row["target_sigma"] = f"{sig / M_PER_FT:.1f} ft ({sig:.2f} m)"
    else:
        row["target"], row["target_sigma"] = "-", "-"
    if truth is not None:
        r = run_errors(est, truth)
        rms = float(np.sqrt(np.mean(np.sum(r.position_n_m**2, axis=1))))
        row["rms"] = f"{rms / M_PER_FT:.2f} ft ({rms:.2f} m)"
        row["nees"] = f"{float(np.mean(nees(r.position_n_m, r.position_cov_n_m2))):.2f}"
        if est.target_id.size:
            te = float(np.linalg.norm(r.target_n_m[-1, 0]))
            row["target_error"] = f"{te / M_PER_FT:.2f} ft ({te:.2f} m)"
            row["target_nees"] = f"{float(nees(r.target_n_m[-1, :1], r.target_cov_n_m2[-1, :1])[0]):.2f}"
        else:
            row["target_error"] = row["target_nees"] = "-"
    return row


def write_compare(out_dir, mission_label, mission, ests, truth=None):
    """Write ``compare.html`` and its figures into ``out_dir`` (created); ``ests`` maps a name
    to an Estimate of ``mission``, the first the reference. Returns the page's path."""
    from fgsar.data.io import output_set

    with output_set():  # the page and its figures together, or nothing
        return _write_compare(out_dir, mission_label, mission, ests, truth)


def _write_compare(out_dir, mission_label, mission, ests, truth):
    from fgsar.data.io import atomic_path

    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs = [f for f in (_trajectory_figure(ests, truth, fig_dir), _target_figure(ests, truth, fig_dir),
                        _nis_figure(ests, fig_dir), _compute_figure(ests, fig_dir)) if f is not None]
    rows = [_row(n, e, truth) for n, e in ests.items()]
    flagged = [r["name"] for r in rows if r["rejected"]]
    above = [n for n, e in ests.items() if e.chi2_dof > 0 and e.chi2_per_dof > chi2_band(e.chi2_dof)[1]]
    page = render(
        "compare.html.j2", title=f"fgsar compare: {mission_label}, {len(rows)} estimators", mission=mission_label, receiver=mission.receiver, epochs=mission.gnss.time_s.size,
        duration_s=float(mission.gnss.time_s[-1] - mission.gnss.time_s[0]), reference=next(iter(ests)),
        truth=truth is not None, rows=rows, flagged=flagged, above=above,
        figures=[(title, path.relative_to(out).as_posix()) for title, path in figs],
    )
    path = out / "compare.html"
    with atomic_path(path) as tmp:
        Path(tmp).write_text(page)
    return path
