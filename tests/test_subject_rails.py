"""Subject-relative rails: the frame, the paths by hand, the heading rule, the loader's checks,
and closed loops in which the MPCC flies an orbit and a follow against the moving rail."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import cinema_env
from cinema_env.hardware.runner import measured_tracker
from cinema_env.rails import VirtualRail
from cinema_env.scene import FollowPath, FramePath, OrbitPath, SubjectRail
from cinema_env.shotfile import ScenarioError, load, loads
from cinema_env.subject_rails import (
    CATCH_UP_TIME_S,
    HEADING_TIME_CONSTANT_S,
    MIN_RAIL_SPEED_M_S,
    SubjectHeading,
    path_points,
    progress_weight,
    reference_sigma,
    world_rail,
)
from scenarios.policies import make_policy

LIBRARY_DIR = Path(__file__).resolve().parents[1] / "cinema_env" / "shotfile" / "library"


def test_orbit_point_is_the_hand_computed_circle_point() -> None:
    """r = 4, bearing 180 deg, counter-clockwise: a quarter turn of arc (2 pi m) later the
    drone is at bearing 270 deg, (0, -4, h); clockwise at bearing 90 deg, (0, 4, h)."""
    ccw = OrbitPath(radius_m=4.0, height_m=1.5, angular_speed_rad_s=0.2, direction="ccw",
                    start_bearing_rad=math.pi)
    cw = OrbitPath(radius_m=4.0, height_m=1.5, angular_speed_rad_s=0.2, direction="cw",
                   start_bearing_rad=math.pi)
    quarter = np.array([0.0, 4.0 * math.pi / 2])
    np.testing.assert_allclose(path_points(ccw, quarter), [[-4, 0, 1.5], [0, -4, 1.5]],
                               atol=1e-12)
    np.testing.assert_allclose(path_points(cw, quarter)[1], [0, 4, 1.5], atol=1e-12)
    # sigma_ref = r omega t: after 2.5 s at 0.2 rad/s the bearing has turned 0.5 rad.
    assert reference_sigma(ccw, 2.5) == pytest.approx(4.0 * 0.5)


def test_timed_rail_is_the_reference_s_predicted_path_in_the_world() -> None:
    """A subject at (2, 1, 0.9) walking north at 1 m/s with heading 90 deg; orbit r = 3,
    h = 2, 0.25 rad/s ccw from bearing 0 (ahead: north). At the rail's sample of time
    tau = t + 1 s the point is p + v (1 s) + R(90 deg) (3 cos a, 3 sin a, 2), a = 0.25 (t + 1)."""
    orbit = SubjectRail(0, OrbitPath(3.0, 2.0, 0.25, "ccw", 0.0))
    position, velocity, t = np.array([2.0, 1.0, 0.9]), np.array([0.0, 1.0, 0.0]), 2.0
    points, theta_ref, speed = world_rail(orbit, t, position, velocity, math.pi / 2)
    a = 0.25 * (t + 1.0)
    local = np.array([3 * math.cos(a), 3 * math.sin(a), 2.0])
    expected = position + velocity * 1.0 + np.array([-local[1], local[0], local[2]])
    assert np.min(np.linalg.norm(points - expected, axis=1)) < 1e-9
    # The reference's world velocity: v + r omega times the rotated tangent (-sin a, cos a).
    a_now = 0.25 * t
    tangent = np.array([-math.cos(a_now), -math.sin(a_now), 0.0])  # R(90) (-sin a, cos a, 0)
    assert speed == pytest.approx(np.linalg.norm(velocity + 0.75 * tangent), rel=1e-6)
    # theta_ref is where the reference point lies along the built rail.
    rail = VirtualRail(points)
    a_t = 0.25 * t
    now = position + np.array([-3 * math.sin(a_t), 3 * math.cos(a_t), 2.0])
    assert theta_ref is not None
    np.testing.assert_allclose(rail.point(theta_ref), now, atol=0.02)


def test_follow_behind_a_subject_at_rest_is_a_line_through_the_offset_point() -> None:
    """4 m behind, 1 m to the right, 1.5 m above a subject at rest facing 90 deg: the offset
    point is p + (1, -4, 1.5); the rail runs through it along the heading, MIN_RAIL_SPEED_M_S
    per second of its window."""
    follow = SubjectRail(0, FollowPath(behind_m=4.0, beside_m=-1.0, above_m=1.5))
    position = np.array([5.0, 5.0, 0.9])
    points, theta_ref, speed = world_rail(follow, 3.0, position, np.zeros(3), math.pi / 2)
    offset = position + np.array([1.0, -4.0, 1.5])
    assert speed == 0.0
    np.testing.assert_allclose(points[:, [0, 2]], np.tile(offset[[0, 2]], (len(points), 1)),
                               atol=1e-12)
    assert theta_ref is not None
    np.testing.assert_allclose(VirtualRail(points).point(theta_ref), offset, atol=1e-6)
    spacing = np.diff(points[:, 1])
    np.testing.assert_allclose(spacing, MIN_RAIL_SPEED_M_S * 0.1, atol=1e-12)


def test_untimed_polyline_is_moved_rigidly_with_the_subject() -> None:
    path = FramePath(points=((-3.0, 0.0, 1.0), (0.0, -3.0, 2.0)))
    rail = SubjectRail(0, path)
    points, theta_ref, _ = world_rail(rail, 7.0, np.array([1.0, 2.0, 0.0]), np.ones(3),
                                      math.pi)
    np.testing.assert_allclose(points, [[4.0, 2.0, 1.0], [1.0, 5.0, 2.0]], atol=1e-12)
    assert theta_ref is None


def test_heading_follows_the_walk_and_holds_while_the_subject_stands() -> None:
    heading = SubjectHeading(initial_heading_rad=0.3)
    for _ in range(30):
        assert heading.update(np.zeros(3), 0.1) == 0.3  # at rest: the initial heading
    for _ in range(round(10 * HEADING_TIME_CONSTANT_S / 0.1)):  # 10 time constants walking north
        heading.update(np.array([0.0, 1.2, 0.0]), 0.1)
    assert heading.heading_rad == pytest.approx(math.pi / 2, abs=1e-3)
    for _ in range(100):  # stops: the smoothed speed decays below the threshold, heading held
        heading.update(np.zeros(3), 0.1)
    assert heading.heading_rad == pytest.approx(math.pi / 2, abs=1e-3)


def test_progress_weight_asks_for_the_reference_speed_plus_a_catch_up() -> None:
    q = 0.05
    # 0.5 m behind at 1.2 m/s: asked 1.2 + 0.5 / T m/s; beta = 2 q asked.
    assert progress_weight(2.0, 1.5, 1.2, q) == pytest.approx(2 * q * (1.2 + 0.5 / CATCH_UP_TIME_S))
    assert progress_weight(2.0, 9.0, 1.2, q) == 0.0  # far ahead: stop, never push back


# --- the shot file ------------------------------------------------------------------------


def _orbit_file(**rail: Any) -> dict[str, Any]:
    data = yaml.safe_load((LIBRARY_DIR / "orbit.yaml").read_text())
    data["drones"][0]["shot"]["subject_rail"].update(rail)
    return data


def _problems(data: dict[str, Any]) -> list[tuple[str, str]]:
    with pytest.raises(ScenarioError) as info:
        loads(yaml.safe_dump(data), source="shot.yaml")
    return list(info.value.problems)


def test_a_rail_naming_a_missing_subject_is_refused_by_field_path() -> None:
    problems = _problems(_orbit_file(subject=2))
    assert problems == [("drones[0].shot.subject_rail.subject",
                         "subject index 2 does not exist (actors: 1)")]


def test_a_shot_needs_exactly_one_rail_and_an_orbit_exactly_one_rate() -> None:
    both = _orbit_file()
    both["drones"][0]["shot"]["rail"] = [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0]]
    assert [p for p, _ in _problems(both)] == ["drones[0].shot"]
    rates = _orbit_file(period_s=20.0)
    assert _problems(rates) == [("drones[0].shot.subject_rail",
                                 "give exactly one of angular_speed_deg_s and period_s")]
    unknown = _orbit_file(radius=3.0)
    assert [p for p, _ in _problems(unknown)] == ["drones[0].shot.subject_rail.radius"]


def test_a_random_walker_without_a_start_cannot_carry_a_rail() -> None:
    data = _orbit_file()
    data["actors"][0]["motion"] = {"type": "random", "region_min_xy": [-2.0, -2.0],
                                   "region_max_xy": [2.0, 2.0]}
    [(path, message)] = _problems(data)
    assert path == "drones[0].shot.subject_rail.subject" and "start_xy" in message


def test_the_period_gives_the_angular_speed_and_the_drone_starts_at_the_reference() -> None:
    data = _orbit_file()
    del data["drones"][0]["shot"]["subject_rail"]["angular_speed_deg_s"]
    data["drones"][0]["shot"]["subject_rail"]["period_s"] = 24.0
    scenario = loads(yaml.safe_dump(data))
    rail = scenario.drones[0].shot.subject_rail
    assert rail is not None and isinstance(rail.path, OrbitPath)
    assert rail.path.angular_speed_rad_s == pytest.approx(2 * math.pi / 24.0)
    # Bearing 180 deg at r = 4, h = 1.5 from the walker's start (0, 0, 0.9).
    np.testing.assert_allclose(scenario.drones[0].start_position, (-4.0, 0.0, 2.4), atol=1e-9)


# --- closed loops -------------------------------------------------------------------------


def _fly(name: str, steps: int) -> list[dict[str, dict[str, Any]]]:
    scenario = load(name)
    env = cinema_env.parallel_env(scenario)
    policy = make_policy("mpcc", scenario, 0)
    observations, _ = env.reset(seed=0)
    policy.reset(0)
    history = []
    for _ in range(steps):
        observations, _, terminations, _, infos = env.step(policy.act(observations))
        assert not any(terminations.values())
        history.append(infos)
    env.close()
    return history


def test_mpcc_orbits_the_walking_actor_against_the_moving_rail() -> None:
    """3 s of the orbit shot: the rail point at theta* keeps the orbit's radius (4 m
    horizontally) and height (1.5 m) from the true actor, the drone stays near it, frames it,
    and its bearing around the actor turns counter-clockwise."""
    history = _fly("orbit", 90)
    infos = [h["drone_0"] for h in history[30:]]
    subjects = np.array([i["truth"]["subjects_m"][0] for i in infos])
    rail_points = np.array([i["truth"]["rail_point_m"] for i in infos])
    drones = np.array([i["true_state"][:3] for i in infos])
    horizontal = np.linalg.norm((rail_points - subjects)[:, :2], axis=1)
    assert np.all(np.abs(horizontal - 4.0) < 0.3)
    np.testing.assert_allclose(rail_points[:, 2] - subjects[:, 2], 1.5, atol=0.1)
    contour = np.array([i["metrics"]["contour_error_m"] for i in infos])
    assert math.sqrt(np.mean(contour**2)) < 0.3
    assert np.median([i["metrics"]["framing_error_px"][0] for i in infos]) < 10.0
    bearings = np.unwrap(np.arctan2(drones[:, 1] - subjects[:, 1], drones[:, 0] - subjects[:, 0]))
    assert bearings[-1] - bearings[0] > math.radians(15.0)  # 2 s at 15 deg/s: about 30 deg


def test_mpcc_follows_behind_the_walking_actor() -> None:
    """4 s of the follow shot: the drone keeps about 4 m behind and 1 m right of the actor
    (who walks east: the drone is west and south of it)."""
    history = _fly("follow", 120)
    last = history[-1]["drone_0"]
    offset = np.asarray(last["true_state"][:3]) - np.asarray(last["truth"]["subjects_m"][0])
    np.testing.assert_allclose(offset, [-4.0, -1.0, 1.5], atol=0.6)
    contour = [h["drone_0"]["metrics"]["contour_error_m"] for h in history[30:]]
    assert math.sqrt(np.mean(np.square(contour))) < 0.3


def test_hardware_tracker_moves_the_rail_with_the_measured_subject() -> None:
    """The hardware runner's shot tracker fed a subject measured walking east at 1 m/s (and a
    drone standing still):
    after 4 s the follow rail's point nearest the drone lies on the line 1 m right of and
    1.5 m above the subject's track, about 4 m behind it (the filter's lag aside)."""
    scenario = load("follow")
    tracker = measured_tracker(scenario)
    position = np.array([-4.0, -1.0, 2.4])
    state = np.concatenate([position, np.zeros(7)])[None]
    start = np.array([0.0, 0.0, 0.9])
    tracker.reset_measured(state, np.zeros((1, 3)), [start])
    dt = 1.0 / scenario.control_hz
    steps = 120
    for k in range(1, steps + 1):
        t = k * dt
        subject = start + np.array([max(t - 1.0, 0.0), 0.0, 0.0])
        observations = tracker.update_measured(t, state, np.zeros((1, 3)), [subject])
    fields = tracker.layout.split(observations["drone_0"])
    lookahead = fields["rail_lookahead"] + position  # rail points ahead of theta*
    np.testing.assert_allclose(lookahead[:, 1:], np.tile([-1.0, 2.4], (3, 1)), atol=0.1)
    # The reference (4 m behind the subject, now at x = 3) is ahead of the still drone.
    rail = tracker.shots[0].rail
    reference_x = 3.0 - 4.0
    assert np.min(np.abs(np.array([rail.point(t)[0] for t in np.linspace(0, rail.length, 200)])
                         - reference_x)) < 0.1
