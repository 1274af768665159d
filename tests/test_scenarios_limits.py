"""Hostile scenario files: alias bombs, deep nesting, huge values and files, odd bytes, YAML 1.2
numbers; each refused by name (file, field path) before any expensive work, or read right.

The property tests feed the loader random documents (within the limits, and random values at
random places of a valid file): the only outcomes are a `Scenario` or a `ScenarioError`.
"""

from __future__ import annotations

import copy
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cinema_env.shotfile import ScenarioError, limits, load, loads
from cinema_env.shotfile.yaml_reader import read_yaml, short_repr
from tests.test_scenarios_loader import MINIMAL, _error, _text, _with

DOCS = Path(__file__).parents[1] / "docs" / "scenarios.md"
PROPERTY_SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def _bomb(levels: int = 9, width: int = 9) -> str:
    """Anchors l0 .. l{levels}: l0 a list of `width` numbers, each next one `width` aliases of
    the one before (width**(levels + 1) values once expanded)."""
    anchors = ["&l0 [" + ", ".join(["1.0"] * width) + "]"]
    anchors += [f"&l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]" for i in range(1, levels + 1)]
    return "defs: [" + ", ".join(anchors) + "]\n"


@pytest.mark.parametrize("where", ["name", "rail"])
def test_an_alias_bomb_is_refused_before_it_is_expanded(where: str) -> None:
    drones = "drones:\n  - name: d\n    shot: {rail: [[0, 0, 2], [5, 0, 2]]}\n"
    if where == "name":
        text = _bomb() + "name: *l9\n" + drones
    else:
        text = _bomb() + "name: x\ndrones:\n  - name: d\n    shot: {rail: *l9}\n"
    message = _error(text)
    assert f"more than {limits.MAX_VALUES} values" in message
    assert message.startswith("case.yaml: line 1: ")
    assert len(message) < 300


def test_aliases_within_the_limit_still_work() -> None:
    text = (
        "name: x\nrail: &main [[0, 0, 2], [5, 0, 2]]\ndrones:\n"
        "  - {name: a, shot: {rail: *main}}\n  - {name: b, shot: {rail: *main}, "
        "start_position: [0, 1, 2]}\n"
    )
    error = pytest.raises(ScenarioError, loads, text).value
    assert [path for path, _ in error.problems] == ["rail"], "an unknown top-level key only"
    data = read_yaml(text)
    assert data["drones"][0]["shot"]["rail"] == [[0, 0, 2], [5, 0, 2]]


def test_a_recursive_alias_is_refused() -> None:
    assert "recursive alias" in _error("name: x\nloop: &a [1, *a]\n")


@pytest.mark.parametrize("depth", [limits.MAX_DEPTH + 1, 100_000])
def test_deep_nesting_is_refused_without_recursion_errors(depth: int) -> None:
    message = _error("name: " + "[" * depth + "]" * depth + "\n")
    assert "case.yaml: line 1: " in message and "nest" in message


def test_block_nesting_is_refused_too() -> None:
    lines = [" " * (2 * k) + f"k{k}:" for k in range(limits.MAX_DEPTH + 2)]
    assert "nested deeper than" in _error("\n".join(lines) + " 1\n")


def test_a_file_over_the_size_limit_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "huge.yaml"
    with path.open("wb") as stream:
        stream.truncate(limits.MAX_FILE_BYTES + 1)  # sparse: nothing is written
    with pytest.raises(ScenarioError, match=f"^{re.escape(str(path))}: the file has"):
        load(path)
    big_text = "name: x\n#" + "x" * limits.MAX_FILE_BYTES
    assert "more than the limit" in _error(big_text)


@pytest.mark.parametrize("kind", ["folder", "fifo", "device"])
def test_a_path_that_is_not_a_regular_file_is_refused_without_blocking(
    kind: str, tmp_path: Path
) -> None:
    if kind == "folder":
        path = tmp_path / "shot.yaml"
        path.mkdir()
    elif kind == "fifo":
        path = tmp_path / "pipe.yaml"
        os.mkfifo(path)
    else:
        path = Path("/dev/zero")
    with pytest.raises(ScenarioError, match="not a regular file"):
        load(path)


def test_rail_points_over_the_limit_name_the_rail() -> None:
    n = limits.MAX_RAIL_POINTS + 1
    rail = [[-10 + 20 * k / n, 0.0, 2.0] for k in range(n)]
    error = pytest.raises(ScenarioError, loads, _with("drones.0.shot.rail", rail)).value
    assert [path for path, _ in error.problems] == ["drones[0].shot.rail"]
    assert f"at most {limits.MAX_RAIL_POINTS} items" in str(error)
    assert len(str(error)) < 300, "the message shows a bounded part of the value"


def test_rail_lengths_are_bounded_before_any_rail_is_built() -> None:
    far = limits.MAX_RAIL_LENGTH_M + 1
    volume = {"min_corner": [-1e4, -1e4, 0], "max_corner": [1e4, 1e4, 10]}
    data = copy.deepcopy(MINIMAL) | {"flight_volume": volume}
    data["drones"][0]["shot"]["rail"] = [[0, 0, 2], [far, 0, 2]]
    error = pytest.raises(ScenarioError, loads, _text(data)).value
    assert error.problems == (("drones[0].shot.rail", f"a rail {far:g} m long (at most "
                                                      f"{limits.MAX_RAIL_LENGTH_M:g} m)"),)
    step = limits.MAX_RAIL_LENGTH_M - 1
    data["drones"][0]["shot"]["rail"] = [[0, 0, 2], [step, 0, 2]]
    data["events"] = [{"type": "rail_change", "time_s": 1.0, "drone": 0,
                       "rail": [[0, 0, 2], [step, 0, 2]]}] * int(
        limits.MAX_TOTAL_RAIL_LENGTH_M / step)
    assert "long together" in _error(_text(data))


def test_a_random_walk_region_covered_by_obstacles_is_named() -> None:
    data = copy.deepcopy(MINIMAL)
    data["obstacles"] = [{"type": "box", "center": [0, 10, 1], "half_extents": [3, 3, 1]}]
    data["actors"] = [{"name": "walker", "motion": {
        "type": "random", "region_min_xy": [-1, 9], "region_max_xy": [1, 11]}}]
    for drone in data["drones"]:
        drone["shot"].pop("framing", None)
    error = pytest.raises(ScenarioError, loads, _text(data)).value
    assert [p for p, _ in error.problems] == ["actors[0].motion"]
    assert "no point clear of the obstacles" in str(error)
    data["obstacles"][0]["center"] = [2.5, 10, 1]  # half the region is free now
    assert len(loads(_text(data)).actors) == 1


@pytest.mark.parametrize(("path", "value", "field"), [
    ("control_hz", 1e-6, "control_hz"),
    ("control_hz", 1e6, "control_hz"),
    ("physics_hz", 1e9, "physics_hz"),
    ("duration_s", 1e308, "duration_s"),
    ("duration_s", 1e5, "duration_s"),
    ("drones.0.shot.beta", 1e300, "drones[0].shot.beta"),
    ("drones.0.yaw_deg", -1e12, "drones[0].yaw_deg"),
    ("drones.0.name", "d" * (limits.MAX_NAME_CHARS + 1), "drones[0].name"),
    ("obstacles", [{"type": "box", "center": [0, 0, 0], "half_extents": [1, 1, 1]}]
     * (limits.MAX_OBSTACLES + 1), "obstacles"),
    ("actors", [{"name": "a", "motion": {"type": "random", "region_min_xy": [0, 0],
                                         "region_max_xy": [1, 1], "speed_m_s": 51.0}}],
     "actors[0].motion.speed_m_s"),
])
def test_rates_durations_magnitudes_and_counts_are_bounded(
    path: str, value: Any, field: str
) -> None:
    error = pytest.raises(ScenarioError, loads, _with(path, value)).value
    assert field in [p for p, _ in error.problems]
    assert len(str(error)) < 400


def test_non_utf8_bytes_name_the_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(_text(MINIMAL).encode() + b"description: caf\xe9\n")
    with pytest.raises(ScenarioError) as info:
        load(path)
    line = _text(MINIMAL).count("\n") + 1
    assert str(info.value).startswith(f"{path}: line {line}: not UTF-8 text: byte 0xe9")


def test_a_byte_order_mark_is_allowed() -> None:
    path_text = "\ufeff" + _text(MINIMAL)
    assert loads(path_text.encode("utf-8").decode("utf-8-sig")).name == MINIMAL["name"]


def test_yaml_1_2_numbers_booleans_and_strings() -> None:
    data = read_yaml(
        "a: 2e1\nb: 1e-6\nc: -3E+2\nd: 012\ne: 0o12\nf: 0x1f\ng: yes\nh: off\ni: True\n"
        "j: 2001-12-14\nk: .inf\nl: 1_000\nm: .5\n"
    )
    assert data == {
        "a": 20.0, "b": 1e-6, "c": -300.0, "d": 12, "e": 10, "f": 31, "g": "yes", "h": "off",
        "i": True, "j": "2001-12-14", "k": float("inf"), "l": "1_000", "m": 0.5,
    }
    assert isinstance(data["a"], float) and isinstance(data["d"], int)
    assert loads(_with("duration_s", 1.0).replace("duration_s: 1.0", "duration_s: 2e1")
                 ).duration_s == 20.0


def test_an_integer_with_too_many_digits_is_refused() -> None:
    text = _text(MINIMAL) + "duration_s: " + "9" * 100_000 + "\n"
    assert f"at most {limits.MAX_INTEGER_DIGITS}" in _error(text)


def test_python_tags_are_refused() -> None:
    message = _error("name: !!python/object/apply:os.system [echo hi]\n")
    assert "could not determine a constructor" in message


def test_short_repr_is_bounded_for_shared_and_huge_values() -> None:
    shared: list[Any] = [1.0] * 10
    for _ in range(30):
        shared = [shared] * 10  # 10**31 values once expanded
    assert len(short_repr(shared)) <= 60
    assert len(short_repr("x" * 10**6)) <= 60


def test_every_limit_is_documented() -> None:
    docs = DOCS.read_text()
    section = docs[docs.index("## Limits"):]
    for name in dir(limits):
        if name.startswith(("MAX_", "MIN_")):
            value = getattr(limits, name)
            shown = f"{value:,}" if isinstance(value, int) else f"{value:g}"
            assert f"`{name}`" in section and shown in section, name


# --- properties -------------------------------------------------------------------------------

_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
)
_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=5),
                            st.dictionaries(st.text(max_size=8), inner, max_size=5)),
    max_leaves=30,
)


def _paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    found = [prefix] if prefix else []
    items = data.items() if isinstance(data, dict) else (
        enumerate(data) if isinstance(data, list) else ()
    )
    for key, value in items:
        found += _paths(value, (*prefix, key))
    return found


MINIMAL_PATHS = _paths(MINIMAL)


def _loads_or_scenario_error(text: str) -> None:
    try:
        loads(text, source="prop.yaml")
    except ScenarioError as error:
        assert str(error).startswith("prop.yaml: ")
        assert all(isinstance(p, str) and isinstance(w, str) for p, w in error.problems)


@PROPERTY_SETTINGS
@given(st.sampled_from(MINIMAL_PATHS), _values)
def test_any_value_anywhere_gives_a_scenario_or_a_scenario_error(
    path: tuple[Any, ...], value: Any
) -> None:
    data = copy.deepcopy(MINIMAL)
    node: Any = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    _loads_or_scenario_error(yaml.safe_dump(data, sort_keys=False))


@PROPERTY_SETTINGS
@given(st.text(max_size=300))
def test_any_text_gives_a_scenario_or_a_scenario_error(text: str) -> None:
    _loads_or_scenario_error(text)


@PROPERTY_SETTINGS
@given(st.binary(max_size=300))
def test_any_bytes_in_a_file_give_a_scenario_or_a_scenario_error(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "shot.yaml"
        path.write_bytes(data)
        try:
            load(path)
        except ScenarioError as error:
            assert str(error).startswith(f"{path}: ")


@PROPERTY_SETTINGS
@given(st.lists(st.tuples(st.floats(-15, 15), st.floats(-15, 15), st.floats(0.5, 7.5)),
                min_size=2, max_size=limits.MAX_RAIL_POINTS // 10))
def test_random_rails_within_the_limits_load_or_are_named(
    rail: list[tuple[float, float, float]]
) -> None:
    text = _with("drones.0.shot.rail", [list(p) for p in rail])
    try:
        scenario = loads(text)
    except ScenarioError as error:
        assert all(p.startswith("drones[0]") for p, _ in error.problems), str(error)
    else:
        assert len(scenario.drones[0].shot.rail_points) == len(rail)
