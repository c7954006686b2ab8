"""Hostile input, property-based (Hypothesis): malformed and extreme scenario files, Mission
files and Missions either work or raise the project's own error, never anything else.

Every property runs derandomized (the same examples on every machine) with the example
count given in its settings.
"""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fgsar.data.mission import read_mission, validate_mission, write_mission
from fgsar.errors import FgsarError
from fgsar.estimators import ekf, graph
from fgsar.scenario import load_scenario
from fgsar.simulation.simulate import simulate

from .conftest import SCENARIOS

U2 = SCENARIOS / "u2_racetrack.toml"
def hostile(n):
    """Settings of these properties: ``n`` derandomized examples, no deadline."""
    return settings(max_examples=n, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def small():
    """A 20 s sgps and a 20 s cpgps Mission (seed 7), with a SAR look moved inside them."""
    scen = load_scenario(U2).truncated(20.0)
    out = {}
    for rcv in ("sgps", "cpgps"):
        m, _, _ = simulate(scen, rcv, 7)
        out[rcv] = m
    return out


@pytest.fixture(scope="module")
def mission_file(small, tmp_path_factory):
    path = tmp_path_factory.mktemp("hostile") / "m.h5"
    write_mission(path, small["cpgps"])
    return path


# ------------------------------------------------------------- scenario files
def _leaves(d, prefix=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, prefix + (k,))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, item in enumerate(v):
                yield from _leaves(item, prefix + (k, i))
        else:
            yield prefix + (k,)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v) if np.isfinite(v) else ("nan" if np.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def _dump(d, prefix=""):
    """A minimal TOML writer for the scenario's shapes (tables, arrays of tables, scalars, lists)."""
    lines, subs = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            subs.append((f"[{prefix}{k}]", v, f"{prefix}{k}."))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                subs.append((f"[[{prefix}{k}]]", item, f"{prefix}{k}."))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for head, v, p in subs:
        lines.append("")
        lines.append(head)
        lines.append(_dump(v, p))
    return "\n".join(lines)


BASE_TOML = tomllib.loads(U2.read_text())
LEAVES = list(_leaves(BASE_TOML))
HOSTILE_VALUES = st.one_of(
    st.sampled_from([0, -1, 1, 10**12, -(10**12), 0.0, -0.0, 1e308, -1e308, 5e-324, "", "x", "nan", True, False, [], [1.0],
                     [1.0, 2.0, 3.0, 4.0], float("nan"), float("inf"), -float("inf")]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.text(max_size=5),
)


@hostile(150)
@given(edits=st.lists(st.tuples(st.sampled_from(LEAVES), HOSTILE_VALUES), min_size=1, max_size=3),
       extra=st.booleans())
def test_scenario_files_with_hostile_values_load_or_fail_cleanly(tmp_path_factory, edits, extra):
    """150 scenario files, each with 1-3 leaves replaced by hostile values (and sometimes an
    unknown key): load_scenario returns a scenario or raises FgsarError naming the file."""
    doc = copy.deepcopy(BASE_TOML)
    for path, value in edits:
        node = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    if extra:
        doc["gps"]["not_a_field"] = 1
    f = tmp_path_factory.mktemp("toml") / "s.toml"
    f.write_text(_dump(doc))
    try:
        load_scenario(f)
    except FgsarError as exc:
        assert str(f) in str(exc)
    else:
        assert not extra, "an unknown key was accepted"


# ------------------------------------------------------------- Mission files
@hostile(60)
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=8))
def test_damaged_mission_files_read_or_fail_cleanly(mission_file, tmp_path_factory, cut, flips):
    """60 copies of a Mission file, truncated at a random point or with random bytes
    overwritten: read_mission returns a validated Mission or raises FgsarError."""
    data = bytearray(mission_file.read_bytes())
    if flips:
        for where, byte in flips:
            data[int(where * (len(data) - 1))] = byte
    else:
        data = data[: int(cut * len(data))]
    f = tmp_path_factory.mktemp("h5") / "bad.h5"
    f.write_bytes(bytes(data))
    try:
        m = read_mission(f)
    except FgsarError as exc:
        assert str(f) in str(exc)
    else:
        validate_mission(m)


# ------------------------------------------------------------- Missions
FIELDS = [
    ("imu", "time_s"), ("imu", "dtheta_b_rad"), ("imu", "dv_b_mps"), ("baro", "time_s"), ("baro", "altitude_m"),
    ("gnss", "time_s"), ("gnss", "sv_id"), ("gnss.rover", "pseudorange_m"), ("gnss.rover", "carrier_phase_m"),
    ("gnss.rover", "sv_position_e_m"), ("gnss.base", "pseudorange_m"), ("gnss", "base_position_e_m"),
    ("sar", "time_s"), ("sar", "target_id"), ("sar", "range_m"), ("targets", "position_e_m"),
    ("targets", "covariance_e_m2"), ("alignment", "position_sigma_m"),
]
MUTATIONS = ["nan", "inf", "huge", "negative", "zero", "repeat_previous", "swap", "drop", "bad_id"]


def _mutate(m, field, how, where):
    group = m
    for part in field[0].split("."):
        group = getattr(group, part)
    arr = np.array(getattr(group, field[1]), copy=True)
    if arr.size == 0:
        return m
    flat = arr.reshape(-1)
    i = int(where * (flat.size - 1))
    if how == "drop":
        arr = np.delete(arr, int(where * (arr.shape[0] - 1)), axis=0) if arr.ndim else arr
    elif how == "swap" and flat.size > 1:
        j = max(i - 1, 0) if i else 1
        flat[i], flat[j] = flat[j], flat[i]
    elif how == "repeat_previous" and i > 0:
        flat[i] = flat[i - 1]
    elif how == "bad_id":
        flat[i] = 99 if arr.dtype.kind in "iu" else -1.0
    elif arr.dtype.kind == "f":
        flat[i] = {"nan": np.nan, "inf": np.inf, "huge": 1e300, "negative": -abs(flat[i]) - 1.0, "zero": 0.0}.get(how, flat[i])
    elif arr.dtype.kind in "iu":
        flat[i] = {"negative": -1, "zero": 0, "huge": np.iinfo(arr.dtype).max}.get(how, flat[i])
    setattr(group, field[1], arr)
    return m


@hostile(80)
@given(rcv=st.sampled_from(["sgps", "cpgps"]), edits=st.lists(
    st.tuples(st.sampled_from(FIELDS), st.sampled_from(MUTATIONS), st.floats(0.0, 1.0)), min_size=1, max_size=2),
       run_graph=st.booleans())
def test_malformed_missions_are_refused_or_estimated(small, rcv, edits, run_graph):
    """80 Missions with 1-2 hostile edits (NaN, inf, huge, negative, repeated or swapped times,
    dropped records, unknown ids): validation raises FgsarError, or the EKF (and on half the
    examples the batch smoother) returns finite estimates or raises FgsarError."""
    m = copy.deepcopy(small[rcv])
    if m.gnss.base is None:
        edits = [e for e in edits if e[0][0] != "gnss.base"] or [(("imu", "time_s"), "nan", 0.5)]
    for field, how, where in edits:
        m = _mutate(m, field, how, where)
    try:
        validate_mission(m)
        event("valid")
        est = ekf.run(m)
        assert np.all(np.isfinite(est.position_e_m))
        if run_graph:
            est = graph.batch(m, init=est)
            assert np.all(np.isfinite(est.position_e_m))
            event("batch ran")
    except FgsarError as exc:
        event("refused: " + str(exc).split(":")[1].strip())


# ------------------------------------------- the probe's corrupt records, one line each
def _edit(m, case):
    import dataclasses

    g = m.gnss
    if case == "satellite-twice":
        ids = g.sv_id.copy()
        ids[5, 1] = ids[5, 0]
        return dataclasses.replace(m, gnss=dataclasses.replace(g, sv_id=ids)), "/gnss/sv_id"
    if case == "gnss-after-imu":
        return dataclasses.replace(m, gnss=dataclasses.replace(g, time_s=g.time_s + 1e4)), "/gnss/time_s"
    if case == "baro-before-imu":
        return dataclasses.replace(m, baro=dataclasses.replace(m.baro, time_s=m.baro.time_s - 1e3)), "/baro/time_s"
    if case == "negative-spec-sigma":
        return dataclasses.replace(m, spec=dataclasses.replace(m.spec, gyro_bias_sigma_rps=-1e-6)), \
            "/spec/gyro_bias_sigma_rps"
    if case == "zero-pseudorange-sigma":
        return dataclasses.replace(m, spec=dataclasses.replace(m.spec, pseudorange_sigma_m=0.0)), \
            "/spec/pseudorange_sigma_m"
    if case == "lever-arm-shape":
        return dataclasses.replace(m, spec=dataclasses.replace(m.spec, gps_lever_arm_b_m=np.zeros(2))), \
            "/spec/gps_lever_arm_b_m"
    raise AssertionError(case)


@pytest.mark.parametrize("case", ["satellite-twice", "gnss-after-imu", "baro-before-imu", "negative-spec-sigma",
                                  "zero-pseudorange-sigma", "lever-arm-shape"])
def test_corrupt_records_that_crashed_or_misled_are_refused_naming_the_item(small, case):
    """Each of these once gave a traceback or a confident wrong answer (issue 21's probe); the
    validation now refuses it with one line naming the dataset."""
    bad, item = _edit(small["cpgps"], case)
    with pytest.raises(FgsarError, match=f"^mission: {item}: ") as err:
        validate_mission(bad)
    assert "\n" not in str(err.value)


def test_array_valued_format_attribute_is_refused(mission_file, tmp_path):
    import shutil

    import h5py

    path = tmp_path / "m.h5"
    shutil.copy(mission_file, path)
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = np.array([1, 1])
    with pytest.raises(FgsarError, match="format_version"):
        read_mission(path)
