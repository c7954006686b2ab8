"""Figure of a flight profile: ground track, altitude and speed."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fgsar.units import FT_M  # noqa: E402


def plot_profile(kin, title, path, window_s=None):
    """Write a three-panel PNG of ``kin`` (a :class:`fgsar.scenario.profile.Kinematics`).

    Parameters
    ----------
    kin : Kinematics
        Truth sampled along the profile.
    title : str
    path : path-like
        Output PNG file (written as given; the caller makes it atomic).
    window_s : (float, float), optional
        The analysed window, shaded on the time plots and drawn on the track.
    """
    lat0, lon0 = kin.lla[0, 0], kin.lla[0, 1]
    from fgsar.models import earth

    r_n, r_e = earth.radii_of_curvature(lat0)
    north_km = (kin.lla[:, 0] - lat0) * (r_n + kin.lla[0, 2]) / 1e3
    east_km = (kin.lla[:, 1] - lon0) * (r_e + kin.lla[0, 2]) * np.cos(lat0) / 1e3
    speed_mps = np.linalg.norm(kin.v_n, axis=1)
    fig = plt.figure(figsize=(11, 6.5), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.1, 1])
    ax = fig.add_subplot(gs[:, 0])
    ax.plot(east_km, north_km, lw=1.2, label="track")
    if window_s is not None:
        m = (kin.t_s >= window_s[0]) & (kin.t_s <= window_s[1])
        ax.plot(east_km[m], north_km[m], lw=3, alpha=0.4, label=f"analysed {window_s[0]:g}-{window_s[1]:g} s")
    ax.plot(east_km[0], north_km[0], "go", label="start")
    ax.plot(east_km[-1], north_km[-1], "rs", label="end")
    ax.set_xlabel("east of start (km)")
    ax.set_ylabel("north of start (km)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("ground track")
    ax1 = fig.add_subplot(gs[0, 1])
    ax1.plot(kin.t_s, kin.lla[:, 2] / FT_M)
    ax1.set_ylabel("altitude (ft, ellipsoid)")
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    ax2.plot(kin.t_s, speed_mps / 0.44704)
    ax2.set_ylabel("ground speed (mph)")
    ax2.set_xlabel("time (s)")
    for a in (ax1, ax2):
        a.grid(True, alpha=0.3)
        if window_s is not None:
            a.axvspan(*window_s, alpha=0.1, color="C1")
    ax1.ticklabel_format(useOffset=False, axis="y")
    fig.suptitle(title)
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
