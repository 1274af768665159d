"""Cost terms of eq. 1, 2, 3/9, 6, 7 and 10, numeric against symbolic and against docs/math.md."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from cinema_env import costs
from cinema_env.camera import BEBOP2_INTRINSICS as K
from cinema_env.camera import back_project, camera_rotation, cone_slope
from cinema_env.model import DEFAULT_PARAMS, hover_state
from cinema_env.scene import FramingTarget
from tests import reference

W = costs.DEFAULT_WEIGHTS
Q_M = np.array([W.image_x, W.image_y, W.image_z])


def drone(rng: np.random.Generator) -> np.ndarray:
    x = hover_state(rng.normal(size=3) + [0, 0, 2], yaw=rng.uniform(-3, 3),
                    gimbal_pitch=rng.uniform(0.0, 0.6))
    x[9] = rng.uniform(-0.5, 0.5)
    return x


def symbolic_value(fn, *args):
    """Evaluate fn through CasADi MX symbols (the solver's path) for the same numbers."""
    syms = [ca.MX.sym(f"a{i}", *np.atleast_2d(np.asarray(a, dtype=float).reshape(
        (-1, 1) if np.ndim(a) <= 1 else np.shape(a))).shape) for i, a in enumerate(args)]
    out = fn(*syms)
    outs = list(out) if isinstance(out, tuple) else [out]
    f = ca.Function("f", syms, outs)
    values = f(*[np.asarray(a, dtype=float).reshape((-1, 1)) if np.ndim(a) <= 1 else a
                 for a in args])
    values = values if isinstance(values, tuple) else (values,)
    return [np.array(v).squeeze() for v in values]


def test_image_cost_zero_on_target_and_grows_monotonically(rng: np.random.Generator) -> None:
    for _ in range(10):
        x = drone(rng)
        rc = camera_rotation(x)
        target = rng.uniform([200, 100], [650, 380])
        subject = back_project(rc, x[:3], target, rng.uniform(2, 8), K)
        assert costs.image_position_cost(rc, x[:3], subject, target, Q_M, K) == pytest.approx(
            0.0, abs=1e-20)
        direction = rng.normal(size=2)
        direction /= np.linalg.norm(direction)
        values = []
        for offset in np.linspace(0, 150, 16):
            p = back_project(rc, x[:3], target + offset * direction, 5.0, K)
            values.append(costs.image_position_cost(rc, x[:3], p, target, Q_M, K))
        assert np.all(np.diff(values) > 0)


def test_image_cost_matches_math_and_symbols(rng: np.random.Generator) -> None:
    for _ in range(10):
        x = drone(rng)
        rc = camera_rotation(x)
        ps, pix = rng.normal(size=3) * 4, rng.uniform(0, 800, size=2)
        value = costs.image_position_cost(rc, x[:3], ps, pix, Q_M, K)
        expected = reference.image_cost(rc, x[:3], ps, pix, Q_M, K.fx, K.fy, K.cx, K.cy)
        assert value == pytest.approx(expected, abs=1e-9)
        (sym,) = symbolic_value(
            lambda r, c, s, t, q: costs.image_position_cost(r, c, s, t, q, K),
            rc, x[:3], ps, pix, Q_M)
        assert float(sym) == pytest.approx(value, abs=1e-9)


def test_distance_cost_is_exact(rng: np.random.Generator) -> None:
    pc = np.array([1.0, 2.0, 3.0])
    ps = pc + np.array([3.0, 4.0, 0.0])
    assert costs.distance_cost(pc, ps, 4.0, 2.0) == pytest.approx(2.0 * 1.0**2)
    assert costs.distance_cost(pc, ps, 5.0, 2.0) == 0.0
    (sym,) = symbolic_value(costs.distance_cost, pc, ps, 3.2, 1.5)
    assert float(sym) == pytest.approx(1.5 * 1.8**2, abs=1e-9)


def test_ellipsoid_value_is_one_on_the_surface() -> None:
    e = costs.SUBJECT_ELLIPSOID
    center = np.array([1.0, 1.0, 0.9])
    assert costs.ellipsoid_value(center + [e.horizontal_m, 0, 0], center, e) == pytest.approx(1)
    assert costs.ellipsoid_value(center + [0, 0, e.vertical_m], center, e) == pytest.approx(1)
    d = np.array([0.3, -0.4, 0.5])
    expected = (0.09 + 0.16) / e.horizontal_m**2 + 0.25 / e.vertical_m**2
    assert costs.ellipsoid_value(center + d, center, e) == pytest.approx(expected)
    (sym,) = symbolic_value(lambda p, c: costs.ellipsoid_value(p, c, e), center + d, center)
    assert float(sym) == pytest.approx(expected, abs=1e-12)


def test_rail_cost_combines_errors_and_progress() -> None:
    s, ds, p = np.array([0.0, 0, 1]), np.array([2.0, 0, 0]), np.array([-0.5, 0.3, 1.4])
    lag, contour = 0.5, 0.5
    value = costs.rail_cost(s, ds, p, 0.8, 2.0, 10.0, 1.5)
    assert value == pytest.approx(2.0 * lag**2 + 10.0 * contour**2 - 1.5 * 0.8)
    (sym,) = symbolic_value(costs.rail_cost, s, ds, p, 0.8, 2.0, 10.0, 1.5)
    assert float(sym) == pytest.approx(value, abs=1e-12)


def test_visibility_zero_outside_cone_positive_inside(rng: np.random.Generator) -> None:
    slope = cone_slope(K)
    inside_seen = outside_seen = 0
    for _ in range(400):
        x = drone(rng)
        rc = camera_rotation(x)
        pj = x[:3] + rng.normal(size=3) * 4
        value = costs.visibility_cost(rc, x[:3], pj, 10.0, K, 0.0)
        # Ground truth by angle: inside the circular cone of half-angle atan(slope).
        ray = rc @ (pj - x[:3])
        angle = np.arccos(ray[2] / np.linalg.norm(ray))
        inside = angle < np.arctan(slope)
        assert (value > 0) == inside
        inside_seen += inside
        outside_seen += not inside
        with_radius = costs.visibility_cost(rc, x[:3], pj, 10.0, K, 0.25)
        assert with_radius == pytest.approx(
            reference.visibility_cost(rc, x[:3], pj, 10.0, slope, 0.25), abs=1e-9)
        assert with_radius >= value
    assert inside_seen > 20 and outside_seen > 20


def test_visibility_grows_toward_the_optical_axis() -> None:
    x = hover_state(np.array([0.0, 0, 2]))
    rc = camera_rotation(x)
    values = [costs.visibility_cost(rc, x[:3], np.array([5.0, y, 2]), 10.0, K, 0.25)
              for y in np.linspace(6.0, 0.0, 13)]
    assert values[0] == 0.0 and values[-1] > 0
    inside = np.array(values) > 0
    assert np.all(np.diff(np.array(values)[inside]) > 0)
    assert costs.visibility_cost(rc, x[:3], np.array([-5.0, 0, 2]), 10.0, K, 0.25) == 0.0


def test_input_cost_is_weighted_square() -> None:
    a = np.array([1.0, -0.5, 0.2, 0.0, 0.3, -1.0])
    r = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert costs.input_cost(a, r) == pytest.approx(np.sum(r * a**2))


def test_stage_cost_is_the_weighted_sum(rng: np.random.Generator) -> None:
    x = drone(rng)
    a = rng.uniform(-1, 1, size=6)
    subjects = (x[:3] + rng.normal(size=(2, 3)) * 3).T
    framing = (FramingTarget(0, (300.0, 200.0), 4.0, 1.0, 0.5), FramingTarget(1, (500, 260), 3))
    targets = costs.targets_array(framing, 2)
    s, ds = np.array([0.0, 0, 2]), np.array([0.0, 1, 0])
    other = x[:3] + rng.normal(size=3)
    others = np.array([[*other, 0.3, 0.2, 1.0, 1.0]]).T
    weights = W.replace(a_image=2.0, visibility_per_m2=7.0, visibility_paper=1.0)
    terms = costs.stage_cost_terms(x, a, 0.7, subjects, targets, s, ds, others,
                                   weights.vector(), 0.4, K)
    rc = camera_rotation(x)
    q_m = np.array([weights.image_x, weights.image_y, weights.image_z])
    image = 2.0 * sum(t.image_weight * reference.image_cost(
        rc, x[:3], subjects[:, t.subject], t.pixel, q_m, K.fx, K.fy, K.cx, K.cy) for t in framing)
    distance = sum(t.distance_weight * weights.distance_per_m2 * (
        np.linalg.norm(subjects[:, t.subject] - x[:3]) - t.distance_m) ** 2 for t in framing)
    rail = costs.rail_cost(s, ds, x[:3], 0.7, weights.lag_per_m2, weights.contour_per_m2, 0.4)
    visibility = reference.visibility_cost(rc, x[:3], other, 7.0, cone_slope(K),
                                           DEFAULT_PARAMS.bounding_radius_m)
    r_diag = np.array([weights.input_vz, weights.input_roll, weights.input_pitch,
                       weights.input_yaw_rate, weights.input_gimbal_pitch_rate,
                       weights.input_gimbal_yaw_rate])
    effort = np.sum(r_diag * a**2) + weights.theta_dot_per_m2_s2 * 0.7**2
    expected = [image, distance, rail, visibility, effort,
                image + distance + rail + visibility + effort]
    np.testing.assert_allclose(terms, expected, atol=1e-9)
    sym = symbolic_value(
        lambda *v: costs.stage_cost_terms(*v, K), x, a, 0.7, subjects, targets, s, ds, others,
        weights.vector(), 0.4)
    np.testing.assert_allclose([float(v) for v in sym], terms, atol=1e-9)


def test_targets_array_and_weights_validation() -> None:
    array = costs.targets_array((FramingTarget(1, (10.0, 20.0), 3.0, 0.5, 0.25),), 2)
    np.testing.assert_array_equal(array[:, 1], [10, 20, 3, 0.5, 0.25])
    assert array[3, 0] == 0 and array[4, 0] == 0
    with pytest.raises(ValueError, match="subject 2"):
        costs.targets_array((FramingTarget(2, (0.0, 0.0), 1.0),), 2)
    with pytest.raises(ValueError, match="not_a_weight"):
        W.replace(not_a_weight=1.0)
    assert W.vector().shape == (costs.WEIGHT_SIZE,)


def test_evaluators_of_one_formula_share_its_function_but_not_their_buffers() -> None:
    """Two evaluators for the same shapes and constants reuse one built Function (an env per
    shot builds it once), each reading and writing its own arrays."""
    first = costs.input_cost.evaluator(np.zeros(6), np.zeros(6), compiled=False)
    second = costs.input_cost.evaluator(np.zeros(6), np.zeros(6), compiled=False)
    assert first.function is second.function
    left, right, r_diag = np.full(6, 0.5), np.zeros(6), np.arange(1.0, 7.0)
    first.bind("action", left)
    second.bind("action", right)
    first.bind("r_diag", r_diag)
    second.bind("r_diag", r_diag)
    first.evaluate()
    second.evaluate()
    assert first.outputs[0][0] == pytest.approx(0.25 * r_diag.sum())
    assert second.outputs[0][0] == 0.0
