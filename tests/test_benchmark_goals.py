"""The benchmarks' judgement of issue 20's goals (``benchmarks.goals``): a figure is met only at or
under its limit, a missing figure is not met, a miss names its next lever, and the profile's
shares follow cProfile's per-caller times."""

import cProfile
import pstats

import gtsam
import numpy as np

from benchmarks import goals


def test_goals_are_met_only_at_or_under_the_limit():
    cases = [{"case": "sgps, 1200 s (1201 epochs, 4 channels)", "batch_s": 1.5, "fixed_lag_s": 1.6,
              "isam2_epoch_ms": {"median": 3.01, "p99": 12.0}},
             {"case": "sgps, 3700 s (3701 epochs, 4 channels)", "batch_s": 5.2, "batch_peak_rss_mib": 600.0,
              "peak_rss_mib": 1100.0}]
    got = {g["goal"]: g for g in goals.assess_graph(cases)}
    assert got["batch, sgps 1,200 s"]["met"] and "next_lever" not in got["batch, sgps 1,200 s"]
    assert not got["batch, sgps 3,700 s"]["met"] and got["batch, sgps 3,700 s"]["next_lever"]
    # 600 MiB through the batch is under 0.6 GiB; the whole process's peak (with iSAM2) is not the batch's
    assert got["batch peak memory, sgps 3,700 s"]["met"]
    assert not got["batch peak memory, sgps 14,800 s"]["met"]  # no 14,800 s case: no figure
    assert not got["iSAM2 epoch, sgps 1,200 s, median"]["met"] and got["iSAM2 epoch, sgps 1,200 s, p99"]["met"]
    assert not got["fixed-lag total over batch total, sgps 1,200 s"]["met"]  # 1.6 / 1.5
    absent = got["iSAM2 epoch, cpgps 1,200 s, median"]  # no cpgps case: no figure, not met
    assert absent["figure"] is None and not absent["met"]
    study = {g["goal"]: g for g in goals.assess_study([{"case": "3 runs (...)", "runs_per_minute": 12.0}])}
    assert study["four-estimator 1,200 s run, one core"]["figure"] == 5.0
    assert study["four-estimator 1,200 s run, one core"]["met"]


def _leaf(n):
    return sum(i * i for i in range(n))


def _outer():
    _leaf(200_000)
    _leaf(20_000)


def test_profile_shares_follow_the_callers_time():
    prof = cProfile.Profile()
    prof.runcall(_outer)
    st = pstats.Stats(prof)
    key = next(k for k in st.stats if k[2] == "_outer")
    rows = goals._children(st, key, st.stats[key][3], 2, 0.0)
    leaf = next(r for r in rows if r["function"].endswith(":_leaf") or "_leaf" in r["function"])
    assert 0.5 < leaf["share"] <= 1.0


def _gtsam_and_python():
    for _ in range(3000):
        gtsam.Rot3.Expmap(np.array([0.1, 0.2, 0.3]))
    _leaf(100_000)


def test_compiled_time_counts_gtsam_calls_and_only_them():
    """GTSAM's C++ time is the built-ins named ``gtsam.``: 3,000 ``Rot3.Expmap`` calls count, a
    pure-Python loop does not (a profile without GTSAM calls has none), and the part is never
    more than the profile's total."""
    for fn, has_gtsam in ((_gtsam_and_python, True), (_outer, False)):
        prof = cProfile.Profile()
        prof.runcall(fn)
        st = pstats.Stats(prof)
        total = st.stats[next(k for k in st.stats if k[2] == fn.__name__)][3]
        gtsam_s, other_s = goals.compiled_time(st)
        assert (gtsam_s > 0.0) is has_gtsam
        assert 0.0 <= gtsam_s + other_s <= total


def test_machine_block_names_the_commit_and_the_machine_speed():
    """Every benchmark file's machine block carries the checkout's commit and the machine's speed
    on three fixed workloads (positive milliseconds), so figures of different days can be told
    apart from the VM's own speed."""
    import re

    from benchmarks.harness import calibration, machine

    cal = calibration(repeat=1)
    assert set(cal) == {"gtsam_calls_ms", "numpy_small_ms", "python_ms"}
    assert all(v > 0 for v in cal.values())
    m = machine()
    assert m["commit"] is None or re.fullmatch(r"[0-9a-f]{7,}(\+dirty)?", m["commit"])
    assert set(m["calibration"]) == set(cal)
