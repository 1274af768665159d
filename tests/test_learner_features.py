"""The observation's learner features on hand-computed cases and in the env's observations."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cinema_env.camera import BEBOP2_INTRINSICS as CAMERA
from cinema_env.env import CinemaParallelEnv
from cinema_env.learner_features import learner_features


def own_state(position, yaw=0.0, gimbal_pitch=0.0, gimbal_yaw=0.0) -> np.ndarray:
    """The observation's own fields: position, velocity, attitude, gimbal (pitch, yaw)."""
    return np.array([*position, 0, 0, 0, 0, 0, yaw, gimbal_pitch, gimbal_yaw], dtype=float)


def features(own, subjects, targets, others=None, zoom=1.0,
             point=(0.0, 0.0, 2.0), tangent=(1.0, 0.0, 0.0)):
    """`learner_features` with the BEBOP 2 camera; no other drones unless given."""
    others = np.zeros((3, 0)) if others is None else np.asarray(others, float)
    return learner_features(own, np.asarray(subjects, float), np.asarray(targets, float),
                            np.array(point), np.array(tangent), others, zoom, CAMERA)


def test_a_subject_straight_ahead_sits_at_the_principal_point() -> None:
    """Camera at the origin looking along +x (yaw 0, level gimbal), subject 5 m ahead: pixel
    (cx, cy), depth 5, distance error 5 - 4; the target (100, 50) gives the pixel errors."""
    image, _, _ = features(own_state((0, 0, 2)), [[5.0], [0.0], [2.0]],
                           [[100.0], [50.0], [4.0], [1.0], [1.0]])
    np.testing.assert_allclose(
        np.ravel(image), [CAMERA.cx, CAMERA.cy, CAMERA.cx - 100, CAMERA.cy - 50, 5.0, 1.0],
        atol=1e-9)


@pytest.mark.parametrize("zoom", [1.0, 2.0])
def test_the_live_zoom_scales_the_offset_from_the_principal_point(zoom: float) -> None:
    """A subject 1 m to the left at 5 m: u = cx - zoom fx / 5 (left is -u); 1 m up: v = cy -
    zoom fy / 5."""
    image, _, _ = features(own_state((0, 0, 2)), [[5.0], [1.0], [3.0]],
                           [[0.0], [0.0], [1.0], [1.0], [1.0]], zoom=zoom)
    u, v = np.ravel(image)[0:2]
    assert u == pytest.approx(CAMERA.cx - zoom * CAMERA.fx / 5)
    assert v == pytest.approx(CAMERA.cy - zoom * CAMERA.fy / 5)


def test_a_subject_behind_the_camera_saturates_on_its_side() -> None:
    """Subject 3 m behind and 1 m to the left: negative depth; u held at -width (left edge's
    side), v in bounds, everything finite."""
    image, _, _ = features(own_state((0, 0, 2)), [[-3.0], [1.0], [2.0]],
                           [[428.0], [240.0], [3.0], [1.0], [1.0]])
    u, v, _, _, depth, distance_error = np.ravel(image)
    assert depth == pytest.approx(-3.0)
    assert u == pytest.approx(-CAMERA.width_px)
    assert -CAMERA.height_px <= v <= 2 * CAMERA.height_px
    assert distance_error == pytest.approx(math.sqrt(10.0) - 3.0)


def test_rail_errors_in_the_rail_frame() -> None:
    """Rail along +y through (0, 0, 2); drone at (0.5, -1, 1.5): the rail point (0, 0, 2) lies
    1 m ahead (lag 1), and r - lag n = (-0.5, 0, 0.5): the horizontal normal z x y = -x, so
    the rail lies 0.5 m to the left, and 0.5 m above."""
    _, rail, _ = features(own_state((0.5, -1.0, 1.5)), np.zeros((3, 0)), np.zeros((5, 0)),
                          point=(0.0, 0.0, 2.0), tangent=(0.0, 2.0, 0.0))
    np.testing.assert_allclose(np.ravel(rail), [1.0, 0.5, 0.5], atol=1e-12)


def test_bearings_of_other_drones_in_the_optical_frame() -> None:
    """Camera yawed to +y (yaw pi/2): a drone 4 m along +y is straight ahead (0, 0, 1), one
    along +x is to the right (1, 0, 0), one above is up (0, -1, 0)."""
    _, _, bearings = features(own_state((0, 0, 2), yaw=math.pi / 2), np.zeros((3, 0)),
                              np.zeros((5, 0)),
                              others=[[0.0, 4.0, 0.0], [4.0, 0.0, 0.0], [2.0, 2.0, 5.0]])
    np.testing.assert_allclose(np.asarray(bearings).T, [[0, 0, 1], [1, 0, 0], [0, -1, 0]],
                               atol=1e-12)


def test_env_observations_carry_the_features_of_the_true_geometry() -> None:
    """In two_drone_visibility after 20 hover steps (no sensor noise on the drones), each
    drone's subject pixel error matches the metric the reward reports from the true subject
    position to within the Kalman estimate's error (a few px), and the distance errors agree
    to within a few cm."""
    env = CinemaParallelEnv("two_drone_visibility")
    observations, _ = env.reset(seed=3)
    for _ in range(20):
        observations, _, _, _, infos = env.step(
            {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})
    for agent in env.agents:
        fields = env.agent_layouts[agent].split(observations[agent])
        image = fields["subject_image"][0]
        metrics = infos[agent]["metrics"]
        assert math.hypot(image[2], image[3]) == pytest.approx(
            metrics["framing_error_px"][0], abs=5.0)
        assert image[5] == pytest.approx(metrics["distance_error_m"][0], abs=0.05)
    env.close()


def test_a_zooming_drone_sees_its_subject_through_the_live_zoom() -> None:
    """zoom_coverage's front drone zooms in at full rate for 20 steps: its observation's subject
    pixel is the projection of its subject estimate through the camera at the zoom factor the
    env reports (`metrics.framing_geometry` with `Intrinsics.at_zoom`), not at the widest."""
    from cinema_env.metrics import framing_geometry

    study = Path(__file__).resolve().parents[1] / "scenarios" / "studies" / "zoom_coverage.yaml"
    env = CinemaParallelEnv(study)
    env.reset(seed=0)
    zooming = next(a for a in env.agents if env.agent_layouts[a].zoom)
    layout = env.agent_layouts[zooming]
    for _ in range(20):
        actions = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
        actions[zooming][-1] = 1.0
        observations, _, _, _, infos = env.step(actions)
    zoom = infos[zooming]["zoom"]
    fields = layout.split(observations[zooming])
    assert zoom > 1.3 and fields["zoom"][0] == pytest.approx(zoom)
    state = np.concatenate([fields["position"], fields["velocity"][:2], fields["attitude"],
                            fields["gimbal"]])
    estimate = (fields["position"] + fields["subjects"][0, :3]).reshape(3, 1)
    pixel = np.ravel(framing_geometry(state, estimate, np.zeros((3, 0)), CAMERA.at_zoom(zoom))[0])
    wide = np.ravel(framing_geometry(state, estimate, np.zeros((3, 0)), CAMERA)[0])
    np.testing.assert_allclose(fields["subject_image"][0][0:2], pixel, atol=0.05)
    assert np.linalg.norm(pixel - wide) > 1.0
    env.close()
