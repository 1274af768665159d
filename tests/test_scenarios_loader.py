"""Scenario files: the library loads into sensible shots; every malformed file names its field."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from cinema_env.actors import WaypointWalker
from cinema_env.camera import BEBOP2_INTRINSICS, camera_rotation, in_image, project
from cinema_env.model import DEFAULT_PARAMS, hover_state
from cinema_env.rails import VirtualRail
from cinema_env.scene import (
    Box,
    Cylinder,
    FramingChange,
    House,
    RailChange,
    RandomMotion,
    Scenario,
    WaypointMotion,
    primitive_obstacles,
)
from cinema_env.shotfile import ScenarioError, load, loads, names
from scenarios import cli

EXPECTED_COUNTS = {  # name: (drones, actors)
    "dolly": (1, 1),
    "dolly_subject_driven": (1, 1),
    "rail_warp": (1, 1),
    "two_drone_visibility": (2, 1),
    "crossing_rails": (2, 1),
    "house": (2, 2),
    "four_drones": (4, 2),
    "clutter": (2, 2),
    "six_drones": (6, 2),
    "eight_drones": (8, 4),
}
RAIL_CLEARANCE_M = 1.5
LIBRARY_DIR = Path(__file__).resolve().parents[1] / "cinema_env" / "shotfile" / "library"
LIBRARY = sorted(EXPECTED_COUNTS)


def _rail_samples(points: tuple[tuple[float, float, float], ...], n: int = 400) -> np.ndarray:
    rail = VirtualRail(np.asarray(points))
    return np.array([rail.point(t) for t in np.linspace(0.0, rail.length, n)])


def _rails(scenario: Scenario) -> list[tuple[tuple[float, float, float], ...]]:
    rails = [d.shot.rail_points for d in scenario.drones]
    return rails + [e.rail_points for e in scenario.events if isinstance(e, RailChange)]


# --- the library --------------------------------------------------------------------------


def test_library_names_are_sorted_and_complete() -> None:
    assert names() == sorted(names())
    assert set(EXPECTED_COUNTS) <= set(names())
    assert names() == sorted(path.stem for path in LIBRARY_DIR.glob("*.yaml"))


@pytest.mark.parametrize("name", LIBRARY)
def test_library_scenario_loads_with_expected_counts(name: str) -> None:
    scenario = load(name)
    assert scenario.name == name
    assert (len(scenario.drones), len(scenario.actors)) == EXPECTED_COUNTS[name]
    assert scenario.physics_hz / scenario.control_hz == scenario.substeps


@pytest.mark.parametrize("name", LIBRARY)
def test_library_rails_build_and_starts_are_free_and_on_the_rail(name: str) -> None:
    scenario = load(name)
    obstacles = primitive_obstacles(scenario.obstacles)
    for rail_points in _rails(scenario):
        assert VirtualRail(np.asarray(rail_points)).length >= 3.0
    for drone in scenario.drones:
        start = np.asarray(drone.start_position)
        assert scenario.flight_volume.contains(start)
        assert not any(o.contains(start, DEFAULT_PARAMS.bounding_radius_m) for o in obstacles)
        rail = VirtualRail(np.asarray(drone.shot.rail_points))
        assert np.linalg.norm(rail.point(rail.closest_theta(start)) - start) < 0.1
        assert 1.5 <= start[2] <= 6.5, "from eye level to a high-angle crane"


@pytest.mark.parametrize("name", LIBRARY)
def test_library_rails_keep_clear_of_obstacles(name: str) -> None:
    scenario = load(name)
    obstacles = primitive_obstacles(scenario.obstacles)
    for rail_points in _rails(scenario):
        for p in _rail_samples(rail_points):
            assert not any(o.contains(p, RAIL_CLEARANCE_M) for o in obstacles), p


@pytest.mark.parametrize("name", LIBRARY)
def test_library_walkers_walk_at_human_speed_around_obstacles(name: str) -> None:
    scenario = load(name)
    obstacles = primitive_obstacles(scenario.obstacles)
    for actor in scenario.actors:
        motion = actor.motion
        speeds = (motion.speed_m_s,) if isinstance(motion, RandomMotion) else motion.speeds_m_s
        assert all(0.8 <= v <= 1.4 for v in speeds)
        if not isinstance(motion, WaypointMotion):
            continue
        walker = WaypointWalker(
            motion.waypoints, motion.speeds_m_s, motion.pauses_s, motion.loop,
            motion.start_time_s,
        )
        assert motion.start_time_s + walker.period_s <= scenario.duration_s
        for t in np.arange(0.0, scenario.duration_s, 0.05):
            p = walker.position_at(t)
            assert not any(o.contains(p, actor.radius_m) for o in obstacles), (actor.name, t)


def test_dolly_rewards_progress_and_its_subject_driven_twin_does_not() -> None:
    dolly, twin = load("dolly"), load("dolly_subject_driven")
    assert dolly.drones[0].shot.beta > 0
    assert twin.drones[0].shot.beta == 0
    assert twin.drones[0].shot.rail_points == dolly.drones[0].shot.rail_points
    assert twin.actors == dolly.actors


def test_rail_warp_replaces_the_rail_mid_shot() -> None:
    scenario = load("rail_warp")
    (change,) = [e for e in scenario.events if isinstance(e, RailChange)]
    assert 0 < change.time_s < scenario.duration_s
    old, new = _rail_samples(scenario.drones[0].shot.rail_points), _rail_samples(change.rail_points)
    assert np.max(np.min(np.linalg.norm(new[:, None] - old[None], axis=2), axis=1)) > 1.5


def test_two_drone_visibility_close_up_rail_runs_through_the_wide_image() -> None:
    """Fig. 6 A: the close-up drone's rail crosses the wide drone's image (it starts beside
    it), so only the visibility cost keeps it out of the wide shot."""
    close_up, wide = load("two_drone_visibility").drones
    x = hover_state(np.asarray(wide.start_position), wide.start_yaw_rad,
                    wide.start_gimbal_pitch_rad)
    seen = []
    for point in _rail_samples(close_up.shot.rail_points, 60):
        pixel, depth = project(camera_rotation(x), np.asarray(wide.start_position), point,
                               BEBOP2_INTRINSICS)
        seen.append(in_image(np.asarray(pixel), depth, BEBOP2_INTRINSICS))
    assert any(seen) and not all(seen)


@pytest.mark.parametrize(("name", "pairs"), [
    ("crossing_rails", [(0, 1)]),
    ("four_drones", [(0, 1), (2, 3)]),
    ("six_drones", [(0, 1), (2, 3)]),
    ("eight_drones", [(0, 1), (2, 3), (4, 5), (6, 7)]),
])
def test_rails_cross(name: str, pairs: list[tuple[int, int]]) -> None:
    drones = load(name).drones
    for i, j in pairs:
        a, b = (_rail_samples(drones[k].shot.rail_points) for k in (i, j))
        gap = np.min(np.linalg.norm(a[:, None] - b[None], axis=2))
        assert gap < 2 * DEFAULT_PARAMS.bounding_radius_m


def test_house_actors_go_through_the_door_and_the_focus_changes() -> None:
    scenario = load("house")
    (house,) = [o for o in scenario.obstacles if isinstance(o, House)]
    ox, oy = house.origin
    half_x, half_y = house.size[0] / 2, house.size[1] / 2
    for actor in scenario.actors:
        assert isinstance(actor.motion, WaypointMotion)
        inside = [abs(p[0] - ox) < half_x and abs(p[1] - oy) < half_y
                  for p in actor.motion.waypoints]
        assert not inside[0] and any(inside) and not inside[-1]
    refocus = [e for e in scenario.events if isinstance(e, FramingChange)]
    assert any(
        {f.subject for f in e.framing} != {f.subject for f in scenario.drones[e.drone].shot.framing}
        for e in refocus
    )


def test_clutter_has_random_walkers_among_pillars() -> None:
    scenario = load("clutter")
    assert all(isinstance(a.motion, RandomMotion) for a in scenario.actors)
    assert sum(isinstance(o, Cylinder) for o in scenario.obstacles) >= 4


@pytest.mark.parametrize("path", sorted((LIBRARY_DIR).glob("*.yaml")), ids=lambda p: p.stem)
def test_every_library_shot_passes_cinema_check(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`cinema check` on each file of the library directory: exit 0, every drone framing
    within tolerance with the others out of view at every sample."""
    assert cli.main(["check", path.stem, "--json", "--no-progress", "--step-s", "1.0"]) == 0
    (report,) = json.loads(capsys.readouterr().out)["reports"]
    assert report["feasible"] and not report["conflicts"]
    for drone in report["drones"].values():
        assert drone["clear_fraction"] == 1.0
        assert drone["clear_error_px_max"] <= 10.0


# --- the format ---------------------------------------------------------------------------

MINIMAL: dict[str, Any] = {
    "name": "minimal",
    "duration_s": 10.0,
    "obstacles": [
        {"type": "box", "center": [5.0, 5.0, 1.0], "half_extents": [1.0, 1.0, 1.0]},
        {"type": "cylinder", "base_center": [-5.0, 5.0, 0.0], "radius_m": 0.5, "height_m": 3.0},
        {"type": "house", "origin": [0.0, 10.0], "size": [6.0, 5.0]},
    ],
    "actors": [
        {"name": "walker",
         "motion": {"type": "waypoints", "waypoints": [[0.0, 0.0], [5.0, 0.0]], "speeds_m_s": 1.0}},
        {"name": "wanderer",
         "motion": {"type": "random", "region_min_xy": [-3.0, -3.0],
                    "region_max_xy": [3.0, 3.0], "speed_m_s": 1.0}},
    ],
    "drones": [
        {"name": "a", "shot": {"rail": [[0.0, -4.0, 2.0], [5.0, -4.0, 2.0]],
                               "framing": [{"subject": 0, "pixel": [428, 240], "distance_m": 4}]}},
        {"name": "b", "shot": {"rail": [[0.0, 4.0, 2.0], [5.0, 4.0, 2.0]], "beta": 0.1}},
    ],
    "events": [
        {"type": "beta_change", "time_s": 5.0, "drone": 1, "beta": 0.0},
    ],
}


def _text(data: dict[str, Any]) -> str:
    return yaml.safe_dump(data, sort_keys=False)


def _with(path: str, value: Any) -> str:
    """MINIMAL as YAML with the value at a dotted path ('drones.0.shot.rail') replaced."""
    data = copy.deepcopy(MINIMAL)
    *parents, last = [int(k) if k.isdigit() else k for k in path.split(".")]
    node: Any = data
    for key in parents:
        node = node[key]
    node[last] = value
    return _text(data)


def _error(text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        loads(text, source="case.yaml")
    return str(info.value)


def test_minimal_file_loads_with_defaults() -> None:
    scenario = loads(_text(MINIMAL))
    assert scenario.control_hz == 30.0 and scenario.physics_hz == 240.0
    assert scenario.drones[0].start_position == (0.0, -4.0, 2.0)
    assert scenario.actors[0].motion.waypoints == ((0.0, 0.0, 0.9), (5.0, 0.0, 0.9))
    assert isinstance(scenario.obstacles[0], Box) and isinstance(scenario.obstacles[2], House)


def test_degrees_in_the_file_become_radians() -> None:
    data = copy.deepcopy(MINIMAL)
    data["drones"][0].update(yaw_deg=90.0, gimbal_pitch_deg=15.0)
    data["obstacles"][0]["yaw_deg"] = -45.0
    scenario = loads(_text(data))
    assert scenario.drones[0].start_yaw_rad == pytest.approx(math.pi / 2)
    assert scenario.drones[0].start_gimbal_pitch_rad == pytest.approx(math.pi / 12)
    assert scenario.obstacles[0].yaw_rad == pytest.approx(-math.pi / 4)


MALFORMED = [
    # (dotted path to change, new value, field path in the message, words in the message)
    ("drones.0.shot.rial", [[0, 0, 2]], "drones[0].shot.rial", "unknown key"),
    ("colour", 1, "colour", "unknown key"),
    ("obstacles.1.colr", [1, 0, 0, 1], "obstacles[1].colr", "unknown key"),
    ("duration_s", "long", "duration_s", "valid number"),
    ("actors.0.motion.loop", "sometimes", "actors[0].motion.loop", "valid boolean"),
    ("drones.0.shot.rail", "x", "drones[0].shot.rail", "valid list"),
    ("obstacles.0.half_extents", [1.0, -1.0, 1.0], "obstacles[0].half_extents[1]",
     "greater than 0"),
    ("obstacles.1.radius_m", 0.0, "obstacles[1].radius_m", "greater than 0"),
    ("obstacles.1.height_m", -2.0, "obstacles[1].height_m", "greater than 0"),
    ("obstacles.2.height_m", 0.0, "obstacles[2].height_m", "greater than 0"),
    ("actors.0.height_m", 0.0, "actors[0].height_m", "greater than 0"),
    ("duration_s", 0.0, "duration_s", "greater than 0"),
    ("actors.0.motion.pauses_s", [-1.0], "actors[0].motion.pauses_s[0]", "greater than or equal"),
    ("actors.1.motion.speed_m_s", -1.0, "actors[1].motion.speed_m_s", "greater than 0"),
    ("actors.0.motion.speeds_m_s", 0.0, "actors[0].motion.speeds_m_s[0]", "greater than 0"),
    ("obstacles.0.type", "wall", "obstacles[0]", "'wall'"),
    ("drones.1.shot.rail", [[1.0, 4.0, 2.0], [1.0, 4.0, 2.0]], "drones[1].shot.rail",
     ">= 2 distinct points"),
    ("drones.1.shot.rail", [[1.0, 4.0, 2.0]], "drones[1].shot.rail", "at least 2 items"),
    ("drones.0.start_position", [5.0, 5.0, 2.2], "drones[0].start_position",
     "inside obstacle 'box'"),
    ("drones.0.start_position", [-5.3, 5.0, 2.0], "drones[0].start_position",
     "inside obstacle 'cylinder'"),
    ("drones.0.start_position", [0.0, 12.45, 1.0], "drones[0].start_position",
     "inside obstacle 'house_north'"),
    ("drones.0.start_position", [0.0, -4.0, 9.0], "drones[0].start_position",
     "outside the flight volume"),
    ("drones.0.shot.rail", [[0.0, -4.0, 2.0], [30.0, -4.0, 2.0]], "drones[0].shot.rail[1]",
     "outside the flight volume"),
    ("control_hz", 70.0, "control_hz", "whole number"),
    ("drones.0.shot.framing.0.subject", 2, "drones[0].shot.framing[0].subject",
     "subject index 2 does not exist"),
    ("drones.0.shot.framing.0.pixel", [900, 240], "drones[0].shot.framing[0].pixel",
     "outside the 856 x 480 px image"),
    ("events.0.time_s", 10.5, "events[0].time_s", "outside the shot"),
    ("events.0.time_s", -1.0, "events[0].time_s", "outside the shot"),
    ("events.0.drone", 2, "events[0].drone", "drone index 2 does not exist"),
    ("events", [{"type": "framing_change", "time_s": 1.0, "drone": 0,
                 "framing": [{"subject": 5, "pixel": [428, 240], "distance_m": 4}]}],
     "events[0].framing[0].subject", "subject index 5 does not exist"),
    ("events", [{"type": "rail_change", "time_s": 1.0, "drone": 0,
                 "rail": [[0, 0, 2], [0, 0, 2], [0, 0, 2]]}], "events[0].rail", "distinct"),
    ("drones.0.gimbal_pitch_deg", 90.0, "drones[0].gimbal_pitch_deg", "gimbal's range"),
    ("obstacles.2.door_width_m", 7.0, "obstacles[2]", "door_width_m"),
    ("actors.0.motion.waypoints", [[0.0, 0.0], [0.0, 0.0]], "actors[0].motion.waypoints[1]",
     "zero length"),
    ("actors.0.motion.speeds_m_s", [1.0, 1.0], "actors[0].motion.speeds_m_s", "1 value or 1"),
    ("actors.1.motion.region_max_xy", [-4.0, 3.0], "actors[1].motion", "must lie below"),
    ("drones", [], "drones", "at least 1 item"),
]


@pytest.mark.parametrize(("path", "value", "field", "words"), MALFORMED)
def test_malformed_file_names_the_field(path: str, value: Any, field: str, words: str) -> None:
    message = _error(_with(path, value))
    assert f"case.yaml: {field}: " in message
    assert words in message


def test_missing_key_is_named() -> None:
    data = copy.deepcopy(MINIMAL)
    del data["drones"][0]["shot"]
    assert "case.yaml: drones[0].shot: missing required key" in _error(_text(data))


def test_unknown_key_lists_the_allowed_ones() -> None:
    message = _error(_with("actors.1.motion.sped_m_s", 1.0))
    assert "actors[1].motion.sped_m_s: unknown key; allowed keys:" in message
    assert "speed_m_s" in message


def test_every_problem_is_reported_at_once() -> None:
    data = copy.deepcopy(MINIMAL)
    data["events"][0].update(time_s=99.0, drone=7)
    error = pytest.raises(ScenarioError, loads, _text(data)).value
    assert [path for path, _ in error.problems] == ["events[0].time_s", "events[0].drone"]


def test_yaml_syntax_error_names_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("name: broken\ndrones:\n  - name: a\n    shot: {rail: [[0, 0, 2]\n")
    with pytest.raises(ScenarioError) as info:
        load(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line ")
    assert "YAML syntax error" in message


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    path = tmp_path / "shot.yaml"
    path.write_text(_with("obstacles.1.radius_m", -1.0))
    with pytest.raises(ScenarioError, match=f"^{path}: obstacles\\[1\\].radius_m: "):
        load(path)


def test_duplicate_key_is_a_syntax_error() -> None:
    message = _error("name: a\nname: b\ndrones: []\n")
    assert "case.yaml: line 2: " in message and "duplicate key 'name'" in message


@pytest.mark.parametrize("text", ["", "- just\n- a list\n"])
def test_top_level_must_be_a_mapping(text: str) -> None:
    assert "expected a mapping" in _error(text)


def test_unknown_library_name_lists_the_known_ones() -> None:
    with pytest.raises(ScenarioError, match="no such library scenario; known: .*clutter, cross"):
        load("no_such_shot")


def test_a_path_loads_like_its_library_name(tmp_path: Path) -> None:
    path = tmp_path / "dolly.yaml"
    path.write_text(Path(__file__).parents[1].joinpath("cinema_env/shotfile/library/dolly.yaml").read_text())
    assert load(path) == load("dolly") == load(str(path))


def test_the_documented_example_loads() -> None:
    doc = Path(__file__).parents[1].joinpath("docs/scenarios.md").read_text()
    example = doc.split("## An annotated example")[1].split("```yaml")[1].split("```")[0]
    scenario = loads(example, source="docs/scenarios.md")
    assert scenario.drones[0].start_position == (-1.0, -4.0, 2.0)
    assert isinstance(scenario.events[0], RailChange)
