"""The paper's quadrotor model (Appendix B) and the action mapping."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cinema_env import model
from cinema_env.model import DEFAULT_PARAMS as P
from tests import reference


def random_state(rng: np.random.Generator) -> np.ndarray:
    x = rng.normal(size=model.STATE_DIM)
    x[5:7] = rng.uniform(-0.3, 0.3, size=2)
    return x


def test_hover_holds_still() -> None:
    x = model.hover_state(np.array([1.0, -2.0, 1.5]), yaw=0.7, gimbal_pitch=0.2)
    np.testing.assert_array_equal(model.discrete_step(x, np.zeros(6), 0.05), x)


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, 2.0])
def test_positive_pitch_accelerates_forward(yaw: float) -> None:
    x = model.hover_state(np.zeros(3), yaw=yaw)
    x[model.PITCH] = 0.1
    xdot = model.dynamics(x, np.zeros(6))
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    assert xdot[3:5] @ forward == pytest.approx(9.81 * math.tan(0.1), rel=1e-12)
    assert abs(xdot[3:5] @ np.array([-forward[1], forward[0]])) < 1e-12


def test_positive_roll_accelerates_right() -> None:
    x = model.hover_state(np.zeros(3))
    x[model.ROLL] = 0.1
    xdot = model.dynamics(x, np.zeros(6))
    assert xdot[model.VY] == pytest.approx(-9.81 * math.tan(0.1), rel=1e-12)
    assert xdot[model.VX] == 0.0


def test_drag_gives_terminal_speed() -> None:
    tilt = 0.2
    x = model.hover_state(np.zeros(3))
    u = np.zeros(6)
    u[model.U_PITCH] = tilt
    for _ in range(600):
        x = model.discrete_step(x, u, 0.05)
    assert x[model.VX] == pytest.approx(9.81 * math.tan(tilt) / P.drag_per_s, rel=1e-4)


def test_attitude_is_first_order_with_tau_a() -> None:
    x = model.hover_state(np.zeros(3))
    u = np.zeros(6)
    u[model.U_ROLL] = 0.2
    t = 1.0 / P.attitude_rate_per_s
    steps = 100
    for _ in range(steps):
        x = model.discrete_step(x, u, t / steps)
    assert x[model.ROLL] == pytest.approx(0.2 * (1 - math.exp(-1)), rel=1e-8)


def test_vertical_and_rates_integrate() -> None:
    x = model.hover_state(np.zeros(3))
    u = np.array([0.5, 0.0, 0.0, 0.3, -0.1, 0.2])
    x1 = model.discrete_step(x, u, 0.1)
    np.testing.assert_allclose(x1[[model.PZ, model.YAW, 8, 9]], [0.05, 0.03, -0.01, 0.02])


def test_dynamics_match_reference_and_symbols(rng: np.random.Generator) -> None:
    xs, us = ca.SX.sym("x", 10), ca.SX.sym("u", 6)
    f_sym = ca.Function("f", [xs, us], [model.dynamics(xs, us)])
    for _ in range(20):
        x, u = random_state(rng), rng.normal(size=6)
        numeric = model.dynamics(x, u)
        expected = reference.dynamics(x, u, P.drag_per_s, P.attitude_rate_per_s)
        np.testing.assert_allclose(numeric, expected, atol=1e-9)
        np.testing.assert_allclose(np.array(f_sym(x, u)).ravel(), numeric, atol=1e-9)


def test_rk4_step_matches_fine_integration_and_jacobian_matches_fd(
    rng: np.random.Generator,
) -> None:
    x, u = random_state(rng), rng.normal(size=6) * 0.3
    exact = solve_ivp(
        lambda _t, y: reference.dynamics(y, u, P.drag_per_s, P.attitude_rate_per_s),
        (0.0, 0.05), x, rtol=1e-12, atol=1e-12,
    ).y[:, -1]
    # RK4 local error ~ (tau_a h)^5 / 5! = 8e-6 per unit of attitude error; Euler is ~1e-3.
    np.testing.assert_allclose(model.discrete_step(x, u, 0.05), exact, atol=2e-5)

    xs, us = ca.SX.sym("x", 10), ca.SX.sym("u", 6)
    step = model.discrete_step(xs, us, 0.05)
    jac = ca.Function("j", [xs, us], [ca.jacobian(step, xs)])
    analytic = np.array(jac(x, u))
    h = 1e-6
    fd = np.column_stack(
        [
            (model.discrete_step(x + h * e, u, 0.05) - model.discrete_step(x - h * e, u, 0.05))
            / (2 * h)
            for e in np.eye(10)
        ]
    )
    np.testing.assert_allclose(analytic, fd, atol=1e-6)


def test_action_mapping_round_trip_and_limits(rng: np.random.Generator) -> None:
    u_max = model.action_to_input(np.ones(6))
    np.testing.assert_allclose(
        u_max,
        [
            P.max_vertical_speed_m_s, P.max_tilt_rad, P.max_tilt_rad, P.max_yaw_rate_rad_s,
            P.max_gimbal_rate_rad_s, P.max_gimbal_rate_rad_s,
        ],
    )
    a = rng.uniform(-1, 1, size=6)
    np.testing.assert_allclose(model.input_to_action(model.action_to_input(a)), a, atol=1e-15)
    np.testing.assert_array_equal(model.clip_action(np.full(6, 3.0)), np.ones(6))
    a_sym = ca.SX.sym("a", 6)
    f = ca.Function("f", [a_sym], [model.action_to_input(a_sym)])
    np.testing.assert_allclose(np.array(f(a)).ravel(), model.action_to_input(a), atol=1e-12)
