"""Digital zoom (`cinema_env.zoom`): live intrinsics against hand-computed projections, the rate
limit, the shot syntax and its bad input, the env's action and observation, the MPCC's model,
and a closed loop in which the zooming drone zooms where it must and not elsewhere."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import scenarios
from cinema_env.camera import BEBOP2_INTRINSICS, camera_rotation, project
from cinema_env.costs import DEFAULT_WEIGHTS, stage_cost_terms, targets_array
from cinema_env.env import CinemaParallelEnv
from cinema_env.model import DEFAULT_PARAMS, hover_state
from cinema_env.observation import ObservationLayout
from cinema_env.rails import RAIL_PARAM_SIZE
from cinema_env.scene import FramingTarget
from cinema_env.shotfile.loader import ScenarioError, load, loads
from cinema_env.visibility import sphere_in_image
from cinema_env.zoom import BEBOP2_ZOOM, ZoomBank, ZoomSpec, crop_zoom_limit, field_of_view_deg
from controllers.mpcc_problem import ZOOM, ZOOM_RATE, MPCCProblem, ProblemConfig, augmented_step

STUDY = Path(scenarios.__file__).parent / "studies" / "zoom_coverage.yaml"
F_WIDE = 428.0 / math.tan(math.radians(40.0))
"""The Bebop 2 stream's focal length at the widest crop (px): 428 px over 40 degrees."""


def test_projection_at_a_changed_focal_length_matches_the_hand_computed_pixel() -> None:
    # Camera at the origin looking along world x (yaw 0, level): optical x = -world y
    # (right), optical y = -world z (down), optical z = world x. The point (4, -1, 0.5) is
    # at optical (1, -0.5, 4): u = z f 1 / 4 + 428, v = z f (-0.5) / 4 + 240.
    rotation = np.asarray(camera_rotation(hover_state(np.zeros(3))))
    point = np.array([4.0, -1.0, 0.5])
    for zoom in (1.0, 1.7, 2.5):
        pixel, depth = project(rotation, np.zeros(3), point, BEBOP2_INTRINSICS.at_zoom(zoom))
        f = zoom * F_WIDE
        assert depth == pytest.approx(4.0)
        assert pixel == pytest.approx([428.0 + f * 1.0 / 4.0, 240.0 - f * 0.5 / 4.0])
    assert field_of_view_deg(1.0) == pytest.approx(80.0)
    assert field_of_view_deg(2.0) == pytest.approx(2 * math.degrees(math.atan(428 / (2 * F_WIDE))))


def test_the_crop_zoom_limit_is_the_sensor_resolution_over_the_stream_focal_length() -> None:
    # 180 degrees over 4096 px (equidistant): 4096 / pi px per radian at the centre.
    assert crop_zoom_limit() == pytest.approx((4096 / math.pi) / F_WIDE)
    assert BEBOP2_ZOOM.max_factor == pytest.approx(2.556, abs=1e-3)


def test_a_zoomed_view_leaves_out_a_drone_the_wide_view_sees() -> None:
    # Another drone 30 degrees to the right at 5 m: inside 40 degrees (zoom 1), outside
    # atan(428 / (2 F_WIDE)) = 22.8 degrees less its angular radius (zoom 2).
    rotation = np.asarray(camera_rotation(hover_state(np.zeros(3))))
    angle = math.radians(30.0)
    other = 5.0 * np.array([math.cos(angle), -math.sin(angle), 0.0])
    radius = DEFAULT_PARAMS.bounding_radius_m
    wide = sphere_in_image(rotation, np.zeros(3), other, BEBOP2_INTRINSICS, radius)
    zoomed = sphere_in_image(rotation, np.zeros(3), other, BEBOP2_INTRINSICS.at_zoom(2.0), radius)
    assert (wide, zoomed) == (1.0, 0.0)


def test_the_zoom_rate_is_limited_and_the_range_held() -> None:
    spec = ZoomSpec(min_factor=1.0, max_factor=2.0, rate_per_s=0.8, start_factor=1.2)
    bank = ZoomBank([spec, None], ["drone_0", "drone_1"])
    bank.reset()
    dt = 1.0 / 30.0
    taken = bank.take({"drone_0": np.array([0, 0, 0, 0, 0, 0, 5.0]), "drone_1": np.zeros(6)})
    assert taken["drone_0"].shape == (6,) and bank.actions[0] == 1.0  # clipped to the limit
    for _ in range(15):  # 0.5 s at the full rate: 1.2 + 0.8 * 0.5
        bank.advance(dt)
    assert bank.factors == pytest.approx([1.6, 1.0])
    for _ in range(30):  # another second would reach 2.4: held at the range's top
        bank.advance(dt)
    assert bank.factors[0] == pytest.approx(2.0)
    bank.take({"drone_0": np.array([0, 0, 0, 0, 0, 0, -0.25])})
    for _ in range(30):  # 1 s at a quarter of the rate
        bank.advance(dt)
    assert bank.factors[0] == pytest.approx(2.0 - 0.25 * 0.8)
    with pytest.raises(ValueError, match="drone_0.*7 numbers"):
        bank.take({"drone_0": np.zeros(6)})
    with pytest.raises(ValueError, match="drone_0.*not finite"):
        bank.take({"drone_0": np.array([0, 0, 0, 0, 0, 0, np.nan])})


def test_the_mpcc_model_integrates_the_same_rate_limit() -> None:
    spec = ZoomSpec(rate_per_s=0.8)
    z = np.concatenate([hover_state(np.array([0.0, 0.0, 2.0])), [1.0, 1.5]])
    v = np.zeros(8)
    v[ZOOM_RATE] = -0.5
    z_next = augmented_step(z, v, 0.1, DEFAULT_PARAMS, spec)
    assert z_next[ZOOM] == pytest.approx(1.5 - 0.1 * 0.5 * 0.8)
    problem = MPCCProblem(ProblemConfig(1, 0, horizon=3, zoom=spec))
    rail = np.zeros(RAIL_PARAM_SIZE)
    rail[:3] = [1.0, 1.0, 4.0]  # window centre, half-width and rail length (m)
    lbw, ubw = problem.bounds(z[:10], rail, (-1.0, 1.0), 1.5)
    zooms = problem.state_index[1:, ZOOM]
    assert np.all(lbw[zooms] == 1.0) and np.all(ubw[zooms] == spec.max_factor)
    rates = problem.input_index[:, ZOOM_RATE]
    assert np.all(lbw[rates] == -1.0) and np.all(ubw[rates] == 1.0)


def test_the_cost_sees_the_other_drone_only_through_the_wide_lens() -> None:
    # The same state, subject and other drone: the visibility term is positive at zoom 1
    # and zero at zoom 2 (the other drone 30 degrees off the axis, as above).
    x = hover_state(np.zeros(3))
    angle = math.radians(30.0)
    other = 5.0 * np.array([math.cos(angle), -math.sin(angle), 0.0])
    others = np.array([[*other, math.pi, 0.0, 0.0, 1.0]]).T  # looking away: no reverse term
    subjects = np.array([[4.0, 0.0, 0.0]]).T
    targets = targets_array((FramingTarget(0, (428.0, 240.0), 4.0),), 1)
    weights = DEFAULT_WEIGHTS.vector()
    visibility = [
        stage_cost_terms(x, np.zeros(7), 0.0, subjects, targets, np.zeros(3),
                         np.array([1.0, 0.0, 0.0]), others, weights, 0.0,
                         BEBOP2_INTRINSICS.at_zoom(zoom), DEFAULT_PARAMS)[3]
        for zoom in (1.0, 2.0)
    ]
    assert visibility[0] > 1.0 and visibility[1] == 0.0


def _shot(zoom: str) -> str:
    return f"""
name: zoom_syntax
actors:
  - name: a
    motion: {{type: waypoints, waypoints: [[0.0, 0.0], [1.0, 0.0]], speeds_m_s: 0.5}}
drones:
  - name: cam
    {zoom}
    shot:
      rail: [[-2.0, -3.0, 1.5], [2.0, -3.0, 1.5]]
      framing: [{{subject: 0, pixel: [428.0, 240.0], distance_m: 3.0}}]
"""


def test_a_zoom_entry_becomes_the_drones_zoom_spec() -> None:
    scenario = loads(_shot("zoom: {range: [1.0, 2.0], rate_per_s: 0.5, start: 1.5}"))
    assert scenario.drones[0].zoom == ZoomSpec(1.0, 2.0, 0.5, 1.5)
    assert loads(_shot("")).drones[0].zoom is None


@pytest.mark.parametrize(("entry", "path", "words"), [
    ("zoom: {range: [1.0, 3.0]}", "drones[0].zoom.range", "outside the camera's zoom range"),
    ("zoom: {range: [0.5, 2.0]}", "drones[0].zoom.range", "outside the camera's zoom range"),
    ("zoom: {range: [2.0, 1.5], start: 1.8}", "drones[0].zoom.range", "not increasing"),
    ("zoom: {rate_per_s: 3.0}", "drones[0].zoom.rate_per_s", "outside the camera's"),
    ("zoom: {range: [1.0, 2.0], start: 2.2}", "drones[0].zoom.start", "outside the range"),
    ("zoom: {range: [1.0, 2.0], speed: 1.0}", "drones[0].zoom.speed", ""),
])
def test_a_zoom_outside_the_cameras_is_refused_by_field_path(
    entry: str, path: str, words: str
) -> None:
    with pytest.raises(ScenarioError) as error:
        loads(_shot(entry))
    problems = dict(error.value.problems)
    assert path in problems, problems
    assert words in problems[path]


def test_only_a_zooming_drone_gets_the_seventh_action_entry_and_the_zoom_observation() -> None:
    scenario = dataclasses.replace(load(STUDY), duration_s=0.5)
    env = CinemaParallelEnv(scenario)
    observations, _ = env.reset(seed=0)
    base = ObservationLayout(2, 3)
    assert [env.action_space(a).shape for a in env.possible_agents] == [(7,), (6,), (6,)]
    sizes = [env.observation_space(a).shape[0] for a in env.possible_agents]
    assert sizes == [base.size + 1, base.size, base.size]
    layout = env.agent_layouts["drone_0"]
    assert layout.split(observations["drone_0"])["zoom"] == pytest.approx([1.0])
    with pytest.raises(ValueError, match="drone_0"):
        env.step({"drone_0": np.zeros(6), "drone_1": np.zeros(6), "drone_2": np.zeros(6)})
    rate = 0.6
    for _ in range(6):
        observations, _, _, _, infos = env.step({
            "drone_0": np.array([0, 0, 0, 0, 0, 0, rate], np.float32),
            "drone_1": np.zeros(6, np.float32), "drone_2": np.zeros(6, np.float32),
        })
    expected = 1.0 + 6 * rate * BEBOP2_ZOOM.max_rate_per_s / scenario.control_hz
    assert infos["drone_0"]["zoom"] == pytest.approx(expected)
    assert layout.split(observations["drone_0"])["zoom"] == pytest.approx([expected], rel=1e-6)
    assert infos["drone_0"]["truth"]["zoom_action"] == pytest.approx(rate)
    assert infos["drone_1"]["zoom"] == 1.0
    env.close()


def test_the_reward_uses_the_live_intrinsics() -> None:
    # The subject's framing error grows with the zoom in proportion to the focal length
    # where the subject is off the target pixel (the pixel offset is f tan(angle)).
    scenario = dataclasses.replace(load(STUDY), duration_s=0.5)
    errors = []
    for rate in (0.0, 1.0):
        env = CinemaParallelEnv(scenario)
        env.reset(seed=0)
        for _ in range(10):
            _, _, _, _, infos = env.step({
                "drone_0": np.array([0, 0, 0, 0.3, 0, 0, rate], np.float32),
                "drone_1": np.zeros(6, np.float32), "drone_2": np.zeros(6, np.float32),
            })
        errors.append((infos["drone_0"]["metrics"]["framing_error_px"][0],
                       infos["drone_0"]["zoom"]))
        env.close()
    (wide, z_wide), (zoomed, z_zoomed) = errors
    assert z_wide == 1.0 and z_zoomed > 1.2
    assert zoomed / wide == pytest.approx(z_zoomed / z_wide, rel=1e-3)


def test_the_zooming_mpcc_zooms_in_when_the_wide_view_holds_other_drones() -> None:
    from scenarios.policies import make_policy

    scenario = dataclasses.replace(load(STUDY), duration_s=4.0)
    results = {}
    for name in ("mpcc", "mpcc-fixedlens"):
        env = CinemaParallelEnv(scenario)
        policy = make_policy(name, scenario, 0)
        observations, _ = env.reset(seed=0)
        policy.reset(0)
        zooms, in_view = [], []
        while env.agents:
            observations, _, _, _, infos = env.step(policy.act(observations))
            zooms.append(infos["drone_0"]["zoom"])
            in_view.append(bool(infos["drone_0"]["metrics"]["drones_in_view"]))
        results[name] = (zooms, in_view)
        env.close()
    zooms, in_view = results["mpcc"]
    assert max(zooms) > 1.5  # the wide view holds both back drones: it zooms past them
    assert not any(in_view[-30:])
    fixed_zooms, _ = results["mpcc-fixedlens"]
    assert fixed_zooms == [1.0] * len(fixed_zooms)



def test_cinema_check_finds_the_study_feasible_only_through_the_zoom() -> None:
    from cinema_env.feasibility import check_feasibility
    from scenarios.policies import without_zoom

    scenario = dataclasses.replace(load(STUDY), duration_s=4.0)
    zooming = check_feasibility(scenario, step_s=1.0)
    fixed = check_feasibility(without_zoom(scenario), step_s=1.0)
    assert zooming.feasible
    assert {c.drone for c in fixed.conflicts} == {"front"}
    # By hand: from the front drone's start the left drone is atan(2.8 / 5) = 29.25 degrees off
    # the actor's direction, its 0.25 m sphere 2.49 degrees wide at 5.75 m, the cost's margin
    # 1.72 degrees: the half field of view must be under 25.04 degrees, a zoom over
    # 428 / (510.1 tan 25.04 deg) = 1.80 (the search samples the range in steps of 0.25).
    needed = 428.0 / (F_WIDE * math.tan(math.radians(29.25 - 2.49 - 1.72)))
    assert min(zooming.drones[0].zoom) >= needed
    assert fixed.drones[0].zoom == [1.0] * len(fixed.drones[0].zoom)
