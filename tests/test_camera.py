"""Pinhole camera on the stabilised gimbal."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from cinema_env import camera
from cinema_env.camera import BEBOP2_INTRINSICS as K
from cinema_env.model import hover_state
from tests import reference


def random_camera_state(rng: np.random.Generator) -> np.ndarray:
    x = hover_state(rng.normal(size=3), yaw=rng.uniform(-3, 3), gimbal_pitch=rng.uniform(-0.3, 1.4))
    x[9] = rng.uniform(-0.6, 0.6)
    x[5:7] = rng.uniform(-0.3, 0.3, size=2)
    return x


def test_default_intrinsics_are_bebop2_like() -> None:
    assert (K.width_px, K.height_px) == (856, 480)
    assert math.degrees(K.horizontal_fov_rad) == pytest.approx(80.0)
    assert K.fx == K.fy and (K.cx, K.cy) == (428.0, 240.0)
    half = K.scaled(428)
    assert (half.width_px, half.height_px, half.fx) == (428, 240, K.fx / 2)


def test_rotation_matches_axis_construction_and_ignores_body_tilt(
    rng: np.random.Generator,
) -> None:
    for _ in range(20):
        x = random_camera_state(rng)
        rc = camera.camera_rotation(x)
        np.testing.assert_allclose(rc, reference.camera_rotation(x), atol=1e-12)
        np.testing.assert_allclose(rc @ rc.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rc) == pytest.approx(1.0)
        tilted = x.copy()
        tilted[5:7] += 0.2
        np.testing.assert_array_equal(camera.camera_rotation(tilted), rc)


def test_level_camera_looking_north_sees_east_on_the_right() -> None:
    x = hover_state(np.zeros(3), yaw=math.pi / 2)
    rc = camera.camera_rotation(x)
    pixel, depth = camera.project(rc, np.zeros(3), np.array([1.0, 10.0, 0.0]), K)
    assert depth == pytest.approx(10.0)
    assert pixel[0] > K.cx and pixel[1] == pytest.approx(K.cy)
    below, _ = camera.project(rc, np.zeros(3), np.array([0.0, 10.0, -1.0]), K)
    assert below[1] > K.cy


def test_gimbal_pitch_down_centres_a_point_below() -> None:
    pitch = 0.4
    x = hover_state(np.array([0.0, 0.0, 3.0]), gimbal_pitch=pitch)
    target = np.array([5.0, 0.0, 3.0 - 5.0 * math.tan(pitch)])
    pixel, depth = camera.project(camera.camera_rotation(x), x[:3], target, K)
    np.testing.assert_allclose(pixel, [K.cx, K.cy], atol=1e-9)
    assert depth > 0


def test_projection_round_trips_and_flags_points_behind(rng: np.random.Generator) -> None:
    for _ in range(20):
        x = random_camera_state(rng)
        rc = camera.camera_rotation(x)
        pixel = rng.uniform([0, 0], [K.width_px, K.height_px])
        depth = rng.uniform(0.5, 20.0)
        point = camera.back_project(rc, x[:3], pixel, depth, K)
        again, d = camera.project(rc, x[:3], point, K)
        np.testing.assert_allclose(again, pixel, atol=1e-8)
        assert d == pytest.approx(depth)
        assert camera.in_image(again, d, K)
        behind = 2 * x[:3] - point
        _, d_behind = camera.project(rc, x[:3], behind, K)
        assert d_behind < 0 and not camera.in_image(again, d_behind, K)


def test_projection_numeric_and_symbolic_agree(rng: np.random.Generator) -> None:
    xs, ps = ca.SX.sym("x", 10), ca.SX.sym("p", 3)
    rc_sym = camera.camera_rotation(xs)
    pix_sym, depth_sym = camera.project(rc_sym, xs[:3], ps, K)
    f = ca.Function("f", [xs, ps], [pix_sym, depth_sym])
    for _ in range(10):
        x, p = random_camera_state(rng), rng.normal(size=3) * 5
        pix, depth = camera.project(camera.camera_rotation(x), x[:3], p, K)
        pix_s, depth_s = f(x, p)
        np.testing.assert_allclose(np.array(pix_s).ravel(), pix, atol=1e-9)
        assert float(depth_s) == pytest.approx(depth, abs=1e-9)


def test_cone_slope_is_half_extent_over_focal() -> None:
    assert camera.cone_slope(K) == pytest.approx(max(K.cx, K.cy) / K.fx)
    assert camera.cone_slope(K) == pytest.approx(math.tan(K.horizontal_fov_rad / 2))
