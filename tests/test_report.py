"""The report page, opened as a reader would: headless Chromium loads it and the page's own
check counts figures that did not load and tables without rows (issue 7)."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from analysis.metrics import mean_interval, nees, nees_band, paired_rms_ratio, run_errors
from analysis.report import summarize, write_report
from analysis.verdict import PAIRED_KEYS
from fgsar.study import montecarlo

from .conftest import SCENARIOS

pytestmark = pytest.mark.xdist_group("report")  # one worker computes the module's study

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NEEDS = "headless Chromium is needed (Debian: apt-get install chromium; .ci/run installs it)"


def _dom(html_path):
    """The page as the browser has it once loaded (its scripts run)."""
    assert CHROMIUM is not None, NEEDS
    out = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000",
                          "--dump-dom", html_path.as_uri()], capture_output=True, text=True, timeout=120, check=True)
    return out.stdout


def _page_check(html_path):
    tag = re.search(r'<p id="page-check"([^>]*)>', _dom(html_path))
    assert tag, "the page's self-check did not run"
    return dict(re.findall(r'data-([a-z-]+)="([^"]*)"', tag.group(1)))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    st = montecarlo.Study(scenario=str(SCENARIOS / "u2_racetrack.toml"), out_dir=str(out), receivers=("sgps", "cpgps"),
                          estimators=("ekf", "ekf-white-bias", "ekf-paper", "batch"), seeds=(1, 2, 3), duration_s=20.0)
    montecarlo.run_study(st, score=run_errors, workers=1)
    write_report(out)
    return out


def test_every_figure_loads_and_every_table_has_rows(study):
    html = (study / "report.html").read_text()
    n_img = len(re.findall(r"<img ", html))
    assert n_img >= 1 + 2 * 4  # the ground track, and per receiver position, target, NEES, compute time
    check = _page_check(study / "report.html")
    assert check["broken"] == ""
    assert int(check["images"]) == n_img
    # The verdict, model sizes, aircraft, target (the paper's rows only: no SAR set in 20 s), consistency.
    assert int(check["tables"]) == 5 and int(check["empty-tables"]) == 0


def test_the_page_check_reports_a_missing_figure(study, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(study, copy)
    (copy / "figures" / "nees_sgps.png").unlink()
    check = _page_check(copy / "report.html")
    assert check["broken"] == "figures/nees_sgps.png"


def test_the_paired_table_pairs_each_estimator_with_the_ekf_on_the_same_runs(study):
    rows, *_ = summarize(study)
    for receiver in ("sgps", "cpgps"):
        paired = rows[receiver]["batch"]["paired"]
        assert paired["runs"] == 3
        assert "target_set1" not in paired  # no SAR set in 20 s
        assert np.all(np.isfinite(paired["position"]))
        assert "paired" not in rows[receiver]["ekf"] and "paired_paper" in rows[receiver]["batch"]


def test_the_report_leads_with_the_verdict(study):
    """The page's first heading is the answer and its first table the verdict; as the browser shows
    it, each row's ratios and words are those of verdict.json, which are the paired statistics of
    the stored runs (summarize)."""
    import json

    dom = _dom(study / "report.html")
    assert re.search(r"<h2>(.*?)</h2>", dom).group(1) == "The answer"
    first = re.search(r"<table>(.*?)</table>", dom, re.S).group(1)
    cells = [re.findall(r"<t[dh]>(.*?)</t[dh]>", r, re.S) for r in re.findall(r"<tr>(.*?)</tr>", first, re.S)]
    assert cells[0][:4] == ["receiver", "graph", "against", "runs"]
    saved = json.loads((study / "verdict.json").read_text())
    rows, *_ = summarize(study)
    assert len(cells) - 1 == len(saved["rows"]) == 6  # batch against the three EKFs, two receivers
    assert {r["against"] for r in saved["rows"]} == {"ekf", "ekf-white-bias", "ekf-paper"}
    for shown, rec in zip(cells[1:], saved["rows"]):
        key = PAIRED_KEYS[rec["against"]]
        ratio, lo, hi = rows[rec["receiver"]][rec["estimator"]][key]["position"]
        assert rec["aircraft"] == pytest.approx([ratio, lo, hi], rel=1e-12)
        assert shown[:4] == [rec["receiver"], rec["estimator"], rec["against"], "3"]
        assert shown[4] == f"{ratio:.3f} ({lo:.3f} – {hi:.3f})"
        assert shown[5] == ("better" if hi < 1 else "worse" if lo > 1 else "tie") == rec["aircraft_verdict"]
    assert saved["sentences"] and all(s in dom for s in saved["sentences"][:1])


def test_the_verdict_says_how_far_the_reduced_order_baseline_is_from_the_papers():
    """The verdict sets our reduced-order filter's aircraft RMS beside the paper's, and says that
    part of the graph's aircraft gain against it is the baseline's where ours is well above the
    paper's (more than WEAKER_THAN_PAPER_RATIO), and only there."""
    from analysis.verdict import WEAKER_THAN_PAPER_RATIO, is_paper_mission, verdict

    def rows(paper_filter_ft):
        return {rc: {"batch": {"rms_position_ft": 2.0, "paired_paper": {"runs": 50, "position": (0.5, 0.4, 0.6)}},
                     "ekf-paper": {"rms_position_ft": v, "improvement_pct": 30.0}}
                for rc, v in paper_filter_ft.items()}

    ok = verdict(rows({"dgps": 5.2, "cpgps": 3.3}), paper_mission=True)[1]
    line = next(t for t in ok if t.startswith("Our reduced-order filter's aircraft"))
    assert "dgps 5.2 ft (5.0)" in line and "cpgps 3.3 ft (3.3)" in line and "weaker" not in line
    cut = WEAKER_THAN_PAPER_RATIO * 3.26
    weak = next(t for t in verdict(rows({"dgps": 5.2, "cpgps": cut + 0.1}), paper_mission=True)[1]
                if t.startswith("Our reduced"))
    assert "weaker than the paper's" in weak and "(cpgps)" in weak
    # Too few runs: the figures, no judgement.
    few = rows({"cpgps": cut + 0.1})
    few["cpgps"]["batch"]["paired_paper"]["runs"] = 3
    line = next(t for t in verdict(few, paper_mission=True)[1] if t.startswith("Our reduced"))
    assert "3 runs are too few to judge" in line and "weaker" not in line
    # The filter's own figure is over its own runs, not over a pairing's (the demo pairs iSAM2 with
    # it on one run): judged on its 50 runs although one pairing has a single run; and one run of
    # its own is said in the singular.
    own = rows({"cpgps": cut + 0.1})
    own["cpgps"]["ekf-paper"]["runs"] = 50
    own["cpgps"]["isam2"] = {"rms_position_ft": 2.0, "paired_paper": {"runs": 1, "position": (np.nan,) * 3}}
    line = next(t for t in verdict(own, paper_mission=True)[1] if t.startswith("Our reduced"))
    assert "weaker than the paper's" in line and "too few" not in line
    own["cpgps"]["ekf-paper"]["runs"] = 1
    line = next(t for t in verdict(own, paper_mission=True)[1] if t.startswith("Our reduced"))
    assert "; 1 run is too few to judge the baseline by" in line
    # Another mission (a fighter): the paper's racetrack figures are not set beside it.
    assert not any(t.startswith("Our reduced") for t in verdict(rows({"cpgps": 9.0}), False)[1])
    assert is_paper_mission("u2_racetrack") and is_paper_mission("u2_racetrack_rtk")
    assert not is_paper_mission("fighter_targeting") and not is_paper_mission(None)


def test_the_papers_figures_appear_on_the_papers_mission_only(study):
    """On the paper's racetrack the tables and the verdict carry the paper's figures; on another
    mission (a fighter, a user's own) they would compare with nothing and are left out."""
    from analysis.report import _tables, summarize
    from analysis.verdict import verdict

    html = (study / "report.html").read_text()  # the fixture flies the paper's racetrack
    assert "AFIT/GE/ENG/99M-32" in html and "left out of this study" not in html
    rows = summarize(study)[0]
    for paper_mission in (True, False):
        labels = [row[1] for _title, _header, body in _tables(rows, paper_mission) for row in body if len(row) > 1]
        assert ("paper (EKF, 1999)" in labels) == paper_mission
        records, sentences = verdict(rows, paper_mission)
        assert all((x["paper_rms_position_ft"] is not None) == paper_mission for x in records)
        assert any(t.startswith("The paper's EKF improved") for t in sentences) == paper_mission


def test_paired_rms_ratio_sees_a_small_gain_that_the_shared_noise_hides():
    """Seed 11, 200 runs: errors share a large common part (as the SAR noise is shared by two
    estimators of one target) and differ by a small one. B = c + 1.0 x, A = c + 0.5 x with
    |c| >> |x|: the true RMS ratio is sqrt((1 + 0.25 r) / (1 + r)), r = var x / var c = 0.04,
    0.985. Unpaired the two RMS overlap; paired, the interval must exclude 1 and hold the truth."""
    rng = np.random.default_rng(11)
    c = rng.normal(0.0, 10.0, (200, 3))
    x = rng.normal(0.0, 2.0, (200, 3))
    a = np.sum((c + 0.5 * x) ** 2, axis=1)
    b = np.sum((c + x) ** 2, axis=1)
    ratio, lo, hi = paired_rms_ratio(a, b)
    truth = np.sqrt((1 + 0.25 * 0.04) / (1 + 0.04))
    assert lo < truth < hi and hi < 1.0
    assert lo < ratio < hi


def test_paired_rms_ratio_calls_a_tie_a_tie():
    """Seed 12, 200 runs: A and B are the same estimator up to independent small noise; the
    interval holds 1. Identical inputs give exactly 1 with no width; 2 runs give NaN."""
    rng = np.random.default_rng(12)
    c = rng.normal(0.0, 10.0, (200, 3))
    a = np.sum((c + rng.normal(0.0, 1.0, (200, 3))) ** 2, axis=1)
    b = np.sum((c + rng.normal(0.0, 1.0, (200, 3))) ** 2, axis=1)
    ratio, lo, hi = paired_rms_ratio(a, b)
    assert lo < 1.0 < hi
    assert paired_rms_ratio(b, b) == (1.0, 1.0, 1.0)
    assert np.all(np.isnan(paired_rms_ratio(a[:2], b[:2])))


def test_mean_interval_of_nees_follows_the_runs_spread():
    """Seed 13, 100 runs of a 3-D error. Consistent (Gaussian with its covariance): the mean NEES
    interval holds 3 and is about as wide as the chi-square band (ratio 0.7-1.4). Each run's
    covariance off by a random factor of mean 1 (chi-square(2) / 2; the run's NEES then has
    variance 21, not 6): the interval still holds 3 but is wider than the band (ratio > 1.4, about
    sqrt(21 / 6) = 1.9 expected), which the band cannot show. Fewer than 3 runs: NaN."""
    rng = np.random.default_rng(13)
    cov = np.broadcast_to(np.diag([4.0, 9.0, 1.0]), (100, 1, 3, 3))
    err = rng.multivariate_normal(np.zeros(3), cov[0, 0], 100)[:, None]
    lo_b, hi_b = nees_band(100, 3)
    for scale, (w_lo, w_hi) in ((np.ones(100), (0.7, 1.4)), (rng.chisquare(2, 100) / 2.0, (1.4, np.inf))):
        x = nees(err * np.sqrt(scale)[:, None, None], cov)[:, 0]
        mean, lo, hi = mean_interval(x)
        assert lo < 3.0 < hi and lo < mean < hi
        assert w_lo < (hi - lo) / (hi_b - lo_b) < w_hi
    assert np.all(np.isnan(mean_interval(np.ones(2))))


def test_lengths_are_drawn_in_feet_with_metres_on_the_secondary_axis():
    """Figures mirror the paper's unit (feet); the secondary axis reads the same data in metres."""
    import matplotlib.pyplot as plt

    from analysis.report import with_metres
    from fgsar.units import FT_M

    fig, ax = plt.subplots()
    ax.plot([0.0, 100.0], [0.0, 100.0])
    ax.set_xlabel("east error (ft)")
    ax.set_ylabel("north error (ft)")
    with_metres(ax, x=True)
    fig.canvas.draw()
    sec = [c for c in ax.child_axes]
    assert len(sec) == 2
    labels = sorted(s.get_ylabel() or s.get_xlabel() for s in sec)
    assert labels == ["east error (m)", "north error (m)"]
    ylim_m = next(s for s in sec if s.get_ylabel()).get_ylim()
    assert ylim_m == pytest.approx(tuple(v * FT_M for v in ax.get_ylim()), rel=1e-12)
    plt.close(fig)


def _synthetic_run(rng, t, targets):
    """One run's "ekf" arrays as the report's figures read them: random errors at times ``t``
    for ``targets`` targets (synthetic: the figures' inputs, not an estimator's output)."""
    cov = np.broadcast_to(np.eye(3) * 4.0, (t.size, 3, 3)).copy()
    return {"ekf": {"time_s": t, "position_n_m": rng.normal(size=(t.size, 3)),
                    "position_sigma_m": np.ones((t.size, 3)), "position_cov_n_m2": cov,
                    "target_n_m": rng.normal(size=(t.size, targets, 3)),
                    "target_cov_n_m2": np.broadcast_to(np.eye(3), (t.size, targets, 3, 3)).copy(),
                    "epoch_compute_time_s": np.full(t.size, 1e-3)}}


def test_each_target_gets_its_ellipses_after_its_own_collections(tmp_path):
    """Two targets (as in the fighter scenario): each gets an ellipse figure at the end times of
    its own collections, and the target figure draws both (synthetic runs: the figures' inputs)."""
    from analysis.report import _figures, _target_looks

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 101.0)
    meta = {"look_times_s": [20.0, 40.0, 60.0, 80.0], "target_ids": [1, 2], "look_target_ids": [1, 2, 1, 2]}
    assert _target_looks(meta) == [(0, 1, [20.0, 60.0]), (1, 2, [40.0, 80.0])]

    out = _figures({"dgps": [(_synthetic_run(rng, t, 2), meta) for _ in range(4)]}, tmp_path)
    names = {p.name for _, p in out}
    assert {"ellipses_dgps.png", "ellipses_dgps_target2.png", "target_dgps.png"} <= names
    assert [title for title, _ in out if "ellipses" in title] == [
        "dgps: target 1 error ellipses after each of its SAR sets", "dgps: target 2 error ellipses after each of its SAR sets"]


def test_figures_drawn_in_parallel_are_the_ones_drawn_one_by_one(tmp_path, capfd):
    """The report's figures on two forked workers (``parallel_outputs``): the same titles, in the
    same order, and byte-identical files as drawn one by one, and no temporary file left; under
    the command line's SIGTERM handler the workers end without a traceback."""
    import signal

    from analysis.report import _figures
    from fgsar.cli import _sigterm_as_interrupt

    rng = np.random.default_rng(7)
    t = np.arange(0.0, 61.0)
    meta = {"look_times_s": [20.0, 50.0], "target_ids": [1], "look_target_ids": [1, 1]}

    runs = {rx: [(_synthetic_run(rng, t, 1), meta) for _ in range(3)] for rx in ("sgps", "dgps")}
    one, two = tmp_path / "one", tmp_path / "two"
    serial = _figures(runs, one, workers=1)
    previous = _sigterm_as_interrupt()
    try:
        parallel = _figures(runs, two, workers=2)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert "Traceback" not in capfd.readouterr().err
    assert len(serial) == 10
    assert [(title, p.name) for title, p in parallel] == [(title, p.name) for title, p in serial]
    for (_, a), (_, b) in zip(serial, parallel):
        assert a.parent == one and b.parent == two and a.read_bytes() == b.read_bytes()
    assert sorted(p.name for p in two.iterdir()) == sorted(p.name for _, p in serial)


def test_the_consistency_table_says_how_many_target_nees_figures_miss_their_band():
    """The caption counts the target NEES figures outside their bands and gives the chance that a
    consistent system puts at least one of that many outside (1 - 0.95^n): 12 figures, 46 %."""
    from analysis.verdict import nees_outside_sentence

    band = nees_band(100, 3)
    rows = {rx: {name: {"target_nees": 3.0, "nees_band": band} for name in ("ekf", "ekf-paper", "batch", "isam2")}
            for rx in ("sgps", "dgps", "cpgps")}
    rows["dgps"]["ekf-paper"]["target_nees"] = band[0] - 0.05
    rows["sgps"]["batch"]["target_nees"] = float("nan")  # no figure: not counted
    assert nees_outside_sentence(rows).startswith("1 of the 11 target NEES figures lies outside their band")
    assert "at least one of 11 independent figures 43 % of the time" in nees_outside_sentence(rows)
    rows["sgps"]["batch"]["target_nees"] = band[1] + 0.01
    assert nees_outside_sentence(rows).startswith("2 of the 12 target NEES figures lie outside") and "46 % of the time" in nees_outside_sentence(rows)
    assert nees_outside_sentence({}) == ""
