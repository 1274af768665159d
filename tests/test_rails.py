"""Virtual rails: arc length, derivatives, lag/contour errors, the solver's representation."""

from __future__ import annotations

import pickle

import casadi as ca
import numpy as np
import pytest

from cinema_env import rails
from cinema_env.rails import (
    RAIL_PARAM_SIZE,
    RailError,
    VirtualRail,
    lag_contour_errors,
    local_rail,
    rail_length,
)


def random_rail(rng: np.random.Generator) -> VirtualRail:
    """A camera-rail-like curve: 3-6 legs of 2-4 m turning at most 60 degrees each."""
    n = rng.integers(3, 7)
    heading = np.cumsum(rng.uniform(-np.pi / 3, np.pi / 3, size=n))
    length = rng.uniform(2.0, 4.0, size=n)
    steps = np.c_[length * np.cos(heading), length * np.sin(heading), rng.normal(size=n) * 0.3]
    return VirtualRail(np.vstack([[0, 0, 0], np.cumsum(steps, axis=0)]) + [0, 0, 2])


def dense(rail: VirtualRail, spacing: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    thetas = np.linspace(0, rail.length, int(rail.length / spacing) + 1)
    return thetas, rail.point(thetas)


def test_arc_length_matches_a_fine_polyline() -> None:
    t = np.linspace(0, 1.5 * np.pi, 500)
    points = np.c_[4 * np.cos(t), 4 * np.sin(t), 1 + 0.3 * t]
    polyline = np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))
    rail = VirtualRail(points)
    assert rail.length == pytest.approx(polyline, rel=1e-3)
    assert rail.length == pytest.approx(1.5 * np.pi * np.hypot(4, 0.3 / 1.0), rel=1e-3)


def test_parametrised_by_arc_length_and_c2(rng: np.random.Generator) -> None:
    for _ in range(5):
        rail = random_rail(rng)
        thetas, pts = dense(rail, 1e-3)
        polyline = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
        assert polyline == pytest.approx(rail.length, rel=1e-3)
        speed = np.linalg.norm(rail.tangent(thetas), axis=1)
        np.testing.assert_allclose(speed, 1.0, atol=2e-2)
        # C^2: second derivative continuous across the spline's knots.
        knots = rail._theta_samples[1:-1]
        left, right = rail.curvature_vector(knots - 1e-9), rail.curvature_vector(knots + 1e-9)
        np.testing.assert_allclose(left, right, atol=1e-5)


def test_two_points_give_a_straight_rail() -> None:
    rail = VirtualRail(np.array([[0.0, 0, 1], [3.0, 4, 1]]))
    assert rail.length == pytest.approx(5.0)
    np.testing.assert_allclose(rail.point(2.5), [1.5, 2.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(rail.tangent(1.0), [0.6, 0.8, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    "points",
    [np.zeros((1, 3)), np.array([[1.0, 2, 3], [1.0, 2, 3]]), np.zeros((4, 2)),
     np.array([[0.0, 0, 0], [np.nan, 1, 1]])],
)
def test_bad_points_are_rejected(points: np.ndarray) -> None:
    with pytest.raises(RailError):
        VirtualRail(points)


def test_closest_point_and_errors_match_brute_force(rng: np.random.Generator) -> None:
    for _ in range(5):
        rail = random_rail(rng)
        thetas, pts = dense(rail)
        for _ in range(10):
            theta0 = rng.uniform(0.1, rail.length - 0.1)
            p = rail.point(theta0) + rng.normal(size=3) * 0.3
            distances = np.linalg.norm(pts - p, axis=1)
            brute = thetas[np.argmin(distances)]
            theta_star = rail.closest_theta(p)
            assert np.linalg.norm(rail.point(theta_star) - p) <= distances.min() + 1e-6
            lag, contour = rail.errors(p, theta_star)
            if 0 < brute < rail.length:
                assert abs(lag) < 1e-6
                assert contour == pytest.approx(distances.min(), abs=1e-6)
            theta = rng.uniform(0, rail.length)
            lag, contour = rail.errors(p, theta)
            r = rail.point(theta) - p
            n = rail.tangent(theta) / np.linalg.norm(rail.tangent(theta))
            assert lag == pytest.approx(r @ n, abs=1e-12)
            assert lag**2 + contour**2 == pytest.approx(r @ r, rel=1e-9)


def test_closest_point_window_follows_the_previous_theta() -> None:
    t = np.linspace(0, 2 * np.pi * 0.95, 40)
    rail = VirtualRail(np.c_[2 * np.cos(t), 2 * np.sin(t), np.ones_like(t)])
    start = rail.point(0.0)
    near_end = rail.closest_theta(start, near=rail.length, window_m=1.0)
    assert near_end > rail.length - 1.0


def test_local_parameters_reproduce_the_rail(rng: np.random.Generator) -> None:
    t = np.linspace(0, np.pi, 12)
    rail = VirtualRail(np.c_[3 * np.cos(t), 3 * np.sin(t), 1 + 0 * t])
    params = rail.local_parameters(2.0, behind_m=1.0, ahead_m=4.0)
    assert params.shape == (RAIL_PARAM_SIZE,)
    assert rail_length(params) == pytest.approx(rail.length)
    for theta in np.linspace(1.0, 6.0, 21):
        s, ds = local_rail(params, theta)
        assert np.linalg.norm(s - rail.point(theta)) < 2e-3
        assert np.linalg.norm(ds - rail.tangent(theta)) < 2e-2
    ps, th = ca.SX.sym("p", RAIL_PARAM_SIZE), ca.SX.sym("t")
    f = ca.Function("f", [ps, th], list(local_rail(ps, th)))
    s_sym, ds_sym = f(params, 3.3)
    s_num, ds_num = local_rail(params, 3.3)
    np.testing.assert_allclose(np.array(s_sym).ravel(), s_num, atol=1e-9)
    np.testing.assert_allclose(np.array(ds_sym).ravel(), ds_num, atol=1e-9)


def test_lag_contour_symbolic_agrees(rng: np.random.Generator) -> None:
    s, d, p = (ca.SX.sym(n, 3) for n in "sdp")
    f = ca.Function("f", [s, d, p], list(lag_contour_errors(s, d, p)))
    for _ in range(10):
        args = [rng.normal(size=3) for _ in range(3)]
        numeric = lag_contour_errors(*args)
        symbolic = [float(v) for v in f(*args)]
        np.testing.assert_allclose(symbolic, numeric, atol=1e-9)


def test_translated_rail_is_moved() -> None:
    rail = VirtualRail(np.array([[0.0, 0, 1], [2.0, 0, 1], [4.0, 1, 1]]))
    moved = rail.translated(np.array([1.0, 2.0, 0.5]))
    np.testing.assert_allclose(moved.point(1.3), rail.point(1.3) + [1, 2, 0.5], atol=1e-9)


def test_compiled_theta_star_returns_the_python_search_s_double(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`rails_native.c` against the Python search, global and windowed, on a curvy rail."""
    if rails.native_closest_theta() is None:
        pytest.skip("no C compiler here: closest_theta runs in Python only")
    rail = VirtualRail(np.array([[0, 0, 2], [4, 1, 2.5], [6, 5, 3], [2, 8, 2], [-3, 6, 1.5]]))
    points = rng.uniform([-5, -3, 0], [9, 11, 5], (3000, 3))
    nears = rng.uniform(0.0, rail.length, 3000)
    compiled = [(rail.closest_theta(p), rail.closest_theta(p, n, 2.0))
                for p, n in zip(points, nears, strict=True)]
    monkeypatch.setattr(rails, "native_closest_theta", lambda: None)
    python = [(rail.closest_theta(p), rail.closest_theta(p, n, 2.0))
              for p, n in zip(points, nears, strict=True)]
    assert compiled == python
    copy = pickle.loads(pickle.dumps(rail))  # addresses are not pickled
    monkeypatch.undo()
    assert copy.closest_theta(points[0]) == python[0][0]
