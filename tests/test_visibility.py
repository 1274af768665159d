"""The image-rectangle visibility cost and test (cinema_env.visibility), against a reference
built from the image corners, brute-force sphere sampling and finite differences."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from cinema_env import costs
from cinema_env.camera import BEBOP2_INTRINSICS as K
from cinema_env.camera import back_project, camera_rotation, camera_rotation_from_angles, project
from cinema_env.model import DEFAULT_PARAMS, hover_state
from cinema_env.visibility import (
    MARGIN_RAD,
    SOFTMIN_SHARPNESS,
    edge_intrusions,
    image_visibility_residual,
    sphere_in_image,
)
from tests import reference

RADIUS = DEFAULT_PARAMS.bounding_radius_m
CAMERA = (K.width_px, K.height_px, K.fx, K.fy, K.cx, K.cy)


def _numeric(fn, *args):
    symbols = [ca.SX.sym(f"a{i}", np.size(a)) for i, a in enumerate(args)]
    rotation = ca.reshape(symbols[0], 3, 3)
    out = fn(rotation, *symbols[1:], K, RADIUS)
    values = out if isinstance(out, list) else [out]
    f = ca.Function("f", symbols, [ca.vertcat(*values)])
    return np.array(f(np.ravel(args[0], order="F"), *args[1:])).ravel()


def _random_view(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = hover_state(rng.normal(size=3) + [0, 0, 2], yaw=rng.uniform(-3, 3),
                    gimbal_pitch=rng.uniform(-0.2, 0.8))
    return camera_rotation(x), x[:3], x[:3] + rng.normal(size=3) * 4


def test_intrusions_and_residual_match_the_corner_built_reference(
    rng: np.random.Generator,
) -> None:
    for _ in range(200):
        rc, pc, pj = _random_view(rng)
        np.testing.assert_allclose(
            _numeric(edge_intrusions, rc, pc, pj),
            reference.image_intrusions(rc, pc, pj, RADIUS, *CAMERA), atol=1e-6)
        (h,) = _numeric(image_visibility_residual, rc, pc, pj)
        assert h == pytest.approx(reference.image_visibility(
            rc, pc, pj, RADIUS, *CAMERA, SOFTMIN_SHARPNESS, MARGIN_RAD), abs=1e-6)


def test_a_drone_on_the_optical_axis_by_hand() -> None:
    """Centred at depth D: s_e = rho / D + sin(half-angle of edge e)."""
    rc = camera_rotation_from_angles(0.0, 0.0)
    depth = 6.0
    intrusions = _numeric(edge_intrusions, np.array(rc), np.zeros(3), np.array([depth, 0, 0]))
    half_u, half_v = math.atan(K.cx / K.fx), math.atan(K.cy / K.fy)
    expected = np.array([math.sin(half_u), math.sin(half_u), math.sin(half_v), math.sin(half_v)])
    np.testing.assert_allclose(intrusions, RADIUS / depth + expected, atol=1e-6)


def test_scale_free_and_zero_clear_of_the_image() -> None:
    rc = np.array(camera_rotation_from_angles(0.0, 0.0))
    near = _numeric(image_visibility_residual, rc, np.zeros(3), np.array([3.0, 1.0, 0.5]))
    # Twice as far, on the same ray: same angles to the edges, a smaller sphere in the image.
    far = _numeric(image_visibility_residual, rc, np.zeros(3), np.array([6.0, 2.0, 1.0]))
    assert 0 < far[0] < near[0]
    # Just outside the right edge by more than the sphere and the margin: nothing to pay.
    depth = 8.0
    angle = math.atan((K.width_px - K.cx) / K.fx) + RADIUS / depth + MARGIN_RAD + 0.05
    clear = np.array([depth * math.cos(angle), -depth * math.sin(angle), 0.0])
    assert _numeric(image_visibility_residual, rc, np.zeros(3), clear)[0] == 0.0
    assert _numeric(sphere_in_image, rc, np.zeros(3), clear)[0] == 0.0
    assert _numeric(sphere_in_image, rc, np.zeros(3), np.array([-5.0, 0.0, 0.0]))[0] == 0.0


def test_sphere_test_against_brute_force_sampling(rng: np.random.Generator) -> None:
    """A sphere with a surface point projected inside the image is always reported; a
    reported sphere whose centre is in the image is seen by sampling too."""
    directions = rng.normal(size=(600, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    both = only_planes = 0
    for _ in range(300):
        rc, pc, pj = _random_view(rng)
        flag = _numeric(sphere_in_image, rc, pc, pj)[0] == 1.0
        seen = False
        for point in np.vstack([pj, pj + RADIUS * directions]):
            pixel, depth = project(rc, pc, point, K)
            if depth > 0 and 0 <= pixel[0] < K.width_px and 0 <= pixel[1] < K.height_px:
                seen = True
                break
        assert flag or not seen
        both += flag and seen
        only_planes += flag and not seen
    assert both > 20 and only_planes <= 3


def test_residual_gradient_matches_finite_differences(rng: np.random.Generator) -> None:
    p = ca.SX.sym("p", 3)
    rc = np.array(camera_rotation_from_angles(0.4, 0.2))
    h = image_visibility_residual(ca.DM(rc), ca.DM.zeros(3), p, K, RADIUS)
    f = ca.Function("f", [p], [h**2, ca.gradient(h**2, p)])
    tested = 0
    for _ in range(200):
        point = back_project(rc, np.zeros(3), rng.uniform([0, 0], [K.width_px, K.height_px]),
                             rng.uniform(2, 10), K)
        value, grad = (np.array(v).ravel() for v in f(point))
        if value[0] == 0:
            continue
        step = 1e-6
        fd = [(float(f(point + step * e)[0]) - float(f(point - step * e)[0])) / (2 * step)
              for e in np.eye(3)]
        np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-8)
        tested += 1
    assert tested > 100


def test_stage_cost_charges_viewer_and_viewed(rng: np.random.Generator) -> None:
    """Image form: Q (h(mine, j)^2 + c_j h(j's camera, me)^2) per other drone."""
    x = hover_state(np.array([0.0, 0.0, 2.0]), yaw=0.0, gimbal_pitch=0.1)
    weights = costs.DEFAULT_WEIGHTS.replace(visibility_image=40.0)
    other = np.array([5.0, 0.3, 2.2])
    other_yaw, other_pitch = math.pi, 0.05  # looking back at this drone
    rc = camera_rotation(x)
    mine = reference.image_visibility(rc, x[:3], other, RADIUS, *CAMERA, SOFTMIN_SHARPNESS,
                                      MARGIN_RAD)
    theirs = reference.image_visibility(
        np.array(camera_rotation_from_angles(other_yaw, other_pitch)), other, x[:3], RADIUS,
        *CAMERA, SOFTMIN_SHARPNESS, MARGIN_RAD)
    assert mine > 0 and theirs > 0
    targets = costs.targets_array((), 1)
    for factor in (0.0, 1.0, 0.5):
        others = np.array([[*other, other_yaw, other_pitch, factor, 1.0]]).T
        terms = costs.stage_cost_terms(
            x, np.zeros(6), 0.0, np.array([[3.0, 3.0, 1.0]]).T, targets, np.zeros(3),
            np.array([1.0, 0, 0]), others, weights.vector(), 0.0, K)
        assert terms[3] == pytest.approx(40.0 * (mine**2 + factor * theirs**2), rel=1e-6)
    paper = weights.with_visibility("paper")
    terms = costs.stage_cost_terms(
        x, np.zeros(6), 0.0, np.array([[3.0, 3.0, 1.0]]).T, targets, np.zeros(3),
        np.array([1.0, 0, 0]), np.array([[*other, other_yaw, other_pitch, 1.0, 1.0]]).T,
        paper.vector(), 0.0, K)
    assert terms[3] == pytest.approx(reference.visibility_cost(
        rc, x[:3], other, paper.visibility_per_m2, K.cx / K.fx, RADIUS), rel=1e-6)
    with pytest.raises(ValueError, match="visibility"):
        weights.with_visibility("cone")
