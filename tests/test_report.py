"""The report page, opened as a reader would: headless Chromium loads it and the page's own
check counts figures that did not load and tables without rows (issue 7)."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from analysis.report import write_report
from fgsar import montecarlo

from .conftest import SCENARIOS

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NEEDS = "headless Chromium is needed (Debian: apt-get install chromium; .ci/run installs it)"


def _page_check(html_path):
    assert CHROMIUM is not None, NEEDS
    out = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000",
                          "--dump-dom", html_path.as_uri()], capture_output=True, text=True, timeout=120, check=True)
    tag = re.search(r'<p id="page-check"([^>]*)>', out.stdout)
    assert tag, "the page's self-check did not run"
    return dict(re.findall(r'data-([a-z-]+)="([^"]*)"', tag.group(1)))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    st = montecarlo.Study(scenario=str(SCENARIOS / "u2_racetrack.toml"), out_dir=str(out), receivers=("sgps", "cpgps"),
                          estimators=("ekf", "batch"), seeds=(1, 2), duration_s=20.0)
    montecarlo.run_study(st, workers=1)
    write_report(out)
    return out


def test_every_figure_loads_and_every_table_has_rows(study):
    html = (study / "report.html").read_text()
    n_img = len(re.findall(r"<img ", html))
    assert n_img >= 1 + 2 * 4  # the ground track, and per receiver position, target, NEES, compute time
    check = _page_check(study / "report.html")
    assert check["broken"] == ""
    assert int(check["images"]) == n_img
    assert int(check["tables"]) == 4 and int(check["empty-tables"]) == 0


def test_the_page_check_reports_a_missing_figure(study, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(study, copy)
    (copy / "figures" / "nees_sgps.png").unlink()
    check = _page_check(copy / "report.html")
    assert check["broken"] == "figures/nees_sgps.png"
