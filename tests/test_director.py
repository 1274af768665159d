"""Director's tools: live edits, scheduling, the operator override and its safety."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cinema_env.costs import DRONE_ELLIPSOID, ellipsoid_value
from cinema_env.director import Director, DirectorError, OperatorOverride, OverrideLimits
from cinema_env.env import CinemaParallelEnv
from cinema_env.model import (
    DEFAULT_PARAMS,
    U_GIMBAL_PITCH_RATE,
    U_GIMBAL_YAW_RATE,
    U_PITCH,
    U_ROLL,
    U_VZ,
    U_YAW_RATE,
    action_to_input,
)
from cinema_env.scene import FramingTarget
from controllers.base import HoverPolicy
from controllers.heuristic import HeuristicPolicy
from controllers.mpcc import MPCCPolicy

DT = 1.0 / 30.0
"""Control period of the library shots used here (30 Hz)."""
CROSSING_END_S = 9.0
"""The crossing_rails drones pass each other between about 7 and 8.3 s."""


def _world_tilt(u: np.ndarray, yaw: float) -> np.ndarray:
    """World-frame (x, y) tilt vector R(yaw) (tan pitch, -tan roll): the model's horizontal
    acceleration per g (docs/math.md), written out here independently of the override's code."""
    forward, left = math.tan(u[U_PITCH]), -math.tan(u[U_ROLL])
    return np.array([
        math.cos(yaw) * forward - math.sin(yaw) * left,
        math.sin(yaw) * forward + math.cos(yaw) * left,
    ])


def test_override_touches_only_yaw_and_gimbal_pitch_and_keeps_the_world_tilt() -> None:
    limits = OverrideLimits(blend=0.5, max_yaw_rate_rad_s=1.0, max_slew_rad_s2=1e6)
    override = OperatorOverride(["drone_0"], DT, limits)
    action = np.array([0.3, 0.4, -0.6, 0.1, -0.2, 0.25], dtype=np.float32)
    override.command("drone_0", yaw_rate_rad_s=1.2, gimbal_pitch_rate_rad_s=0.2)
    out = override.apply({"drone_0": action})["drone_0"]
    u0, u1 = action_to_input(action), action_to_input(out)
    # blended: 0.5 * 1.2 = 0.6 rad/s of yaw rate, 0.5 * 0.2 = 0.1 rad/s of gimbal pitch rate
    assert u1[U_YAW_RATE] == pytest.approx(u0[U_YAW_RATE] + 0.6, abs=1e-6)
    assert u1[U_GIMBAL_PITCH_RATE] == pytest.approx(u0[U_GIMBAL_PITCH_RATE] + 0.1, abs=1e-6)
    assert u1[U_VZ] == pytest.approx(u0[U_VZ], abs=1e-6)
    assert u1[U_GIMBAL_YAW_RATE] == pytest.approx(u0[U_GIMBAL_YAW_RATE], abs=1e-6)
    # Mid-step yaw: policy psi + r dt/2, with the override psi + (r + 0.6) dt/2. The world tilt
    # there is what the policy asked for, with the same magnitude.
    psi = 0.7
    asked = _world_tilt(u0, psi + u0[U_YAW_RATE] * DT / 2)
    got = _world_tilt(u1, psi + u1[U_YAW_RATE] * DT / 2)
    np.testing.assert_allclose(got, asked, atol=1e-6)
    # Without the compensation the tilt would have turned by 0.6 * dt / 2 = 10 mrad.
    turned = _world_tilt(u0, psi + u1[U_YAW_RATE] * DT / 2)
    assert np.linalg.norm(turned - asked) > 5e-3 * np.linalg.norm(asked)


def test_override_ramps_at_the_slew_limit_and_saturates() -> None:
    limits = OverrideLimits(max_yaw_rate_rad_s=0.5, max_gimbal_pitch_rate_rad_s=0.3,
                            max_slew_rad_s2=3.0)
    override = OperatorOverride(["drone_0"], DT, limits)
    override.command("drone_0", 10.0, -10.0)
    zero = {"drone_0": np.zeros(6, dtype=np.float32)}
    steps = []
    for _ in range(8):
        override.apply(zero)
        steps.append(override.applied("drone_0"))
    # 3 rad/s^2 * (1/30) s = 0.1 rad/s per step, up to the limits 0.5 and -0.3
    np.testing.assert_allclose(steps[0], [0.1, -0.1], atol=1e-12)
    np.testing.assert_allclose(steps[2], [0.3, -0.3], atol=1e-12)
    np.testing.assert_allclose(steps[7], [0.5, -0.3], atol=1e-12)
    override.release()
    override.apply(zero)
    np.testing.assert_allclose(override.applied("drone_0"), [0.4, -0.2], atol=1e-12)
    with pytest.raises(DirectorError, match="blend"):
        OverrideLimits(blend=1.5)


def test_scheduled_edits_run_in_time_order_at_their_step() -> None:
    env = CinemaParallelEnv("house")
    director = Director(env, HoverPolicy(2, 2))
    ran: list[tuple[str, float]] = []
    director.at(0.1, lambda d: ran.append(("b", d.time_s)))
    director.at(0.0, lambda d: ran.append(("a", d.time_s)))
    director.at(0.1, lambda d: d.set_beta("drone_1", 0.5))
    observations, _ = director.reset(seed=0)
    assert ran == [("a", 0.0)]
    for _ in range(3):
        observations, *_ = director.step(observations)
    assert [name for name, _ in ran] == ["a", "b"]
    assert ran[1][1] == pytest.approx(3 * DT)  # first step with t >= 0.1 s
    assert env.shot("drone_1").beta == 0.5
    with pytest.raises(DirectorError, match="before the current"):
        director.at(0.05, lambda d: None)
    env.close()


def test_edits_are_validated_and_reach_the_env() -> None:
    env = CinemaParallelEnv("house")
    director = Director(env)
    director.reset(seed=0)
    director.set_target_pixel("drone_0", 0, (300.0, 150.0))
    assert env.shot("drone_0").framing[0].pixel == (300.0, 150.0)
    director.set_target_distance("drone_0", 0, 4.0)
    assert env.shot("drone_0").framing[0].distance_m == 4.0
    director.focus("drone_0", [0, 1], distance_m=6.0)
    framing = env.shot("drone_0").framing
    assert [t.subject for t in framing] == [0, 1] and framing[1].distance_m == 6.0
    points = director.rail_waypoints("drone_1")
    director.move_waypoint("drone_1", -1, points[-1] + [0.0, -1.0, 0.0])
    np.testing.assert_allclose(env.shot("drone_1").rail.points[-1], points[-1] + [0, -1, 0])
    with pytest.raises(DirectorError, match="outside the 856 x 480 image"):
        director.set_target_pixel("drone_0", 0, (900.0, 10.0))
    with pytest.raises(DirectorError, match="subject must lie"):
        director.set_framing("drone_0", [FramingTarget(5, (400.0, 200.0), 5.0)])
    with pytest.raises(DirectorError, match="frames subjects"):
        director.set_target_pixel("drone_1", 1, (400.0, 200.0))
    with pytest.raises(DirectorError, match="outside the flight volume"):
        director.move_waypoint("drone_1", 0, (0.0, 0.0, 50.0))
    env.close()


def test_pixel_edit_mid_run_moves_the_framing_error_to_the_new_target() -> None:
    """House shot with the MPCC (RTI). At 2 s the wide drone's target pixel jumps 200 px
    right (u 428 -> 628), beta rises and the weights change; the true framing error against
    the NEW target, > 90 px right after the edit, is below 10 px from 1 s later on, and no
    solver was rebuilt."""
    env = CinemaParallelEnv("house")
    policy = MPCCPolicy(env.scenario, solver="rti", solve_budget_s=math.inf)  # lockstep
    director = Director(env, policy)
    builds = policy.solver_builds
    new_pixel = (628.0, 240.0)
    heavier = env.weights.replace(image_x=150.0, image_y=150.0)

    def edit(d: Director) -> None:
        d.set_target_pixel("drone_0", 0, new_pixel)
        d.set_beta("drone_0", 0.05)
        d.set_weights(heavier)

    director.at(2.0, edit)
    observations, _ = director.reset(seed=0)
    times, errors = [], []
    for _ in range(round(3.5 / DT)):
        observations, _, _, _, infos = director.step(observations)
        times.append(director.time_s)
        errors.append(infos["drone_0"]["metrics"]["framing_error_px"][0])
    times_s, errors_px = np.array(times), np.array(errors)
    assert env.shot("drone_0").framing[0].pixel == new_pixel
    assert policy.weights == heavier and env.shot("drone_1").weights == heavier
    assert errors_px[np.argmin(np.abs(times_s - (2.0 + DT)))] > 90.0
    assert np.max(errors_px[times_s >= 3.0 - 1e-9]) < 10.0
    assert policy.solver_builds == builds
    with pytest.raises(DirectorError, match="one CostWeights"):
        director.set_weights(heavier, ["drone_0"])
    env.close()


def test_heuristic_follows_a_refocus() -> None:
    """Heuristic on the house shot: at 1 s the door drone refocuses on the second actor at
    the image centre; 2 s later the error against that target is below 40 px."""
    env = CinemaParallelEnv("house")
    director = Director(env, HeuristicPolicy(env.scenario))
    director.at(1.0, lambda d: d.focus("drone_1", 1, pixels=[(428.0, 240.0)]))
    observations, _ = director.reset(seed=0)
    for _ in range(round(3.0 / DT)):
        observations, _, _, _, infos = director.step(observations)
    metrics = infos["drone_1"]["metrics"]
    errors = metrics["framing_error_px"]
    assert list(metrics["framed"]) == [False, True]
    assert errors[0] == 0.0 and errors[1] < 40.0
    env.close()


def test_strong_override_never_collides_in_the_crossing_shot() -> None:
    """crossing_rails with the MPCC while operators swing both drones' yaw at +-90 deg/s and
    gimbals at +-45 deg/s (direction flipped every second, opposite on the two drones): no
    collision, and the drones never enter each other's ellipsoid (value >= 1 up to 2 %: the
    constraint is slack-softened and the simulated drone is not the planner's model; 2 % of
    the 0.9 m semi-axis is under 1 cm) through the crossing (7 to 8.3 s)."""
    env = CinemaParallelEnv("crossing_rails")
    policy = MPCCPolicy(env.scenario, solver="rti", solve_budget_s=math.inf)  # lockstep
    limits = OverrideLimits(max_yaw_rate_rad_s=math.radians(90.0),
                            max_gimbal_pitch_rate_rad_s=math.radians(45.0))
    override = OperatorOverride(env.possible_agents, DT, limits, DEFAULT_PARAMS)
    director = Director(env, policy, override)
    observations, _ = director.reset(seed=0)
    yaw, gimbal = math.radians(90.0), math.radians(45.0)
    values, collisions, applied = [], 0, []
    for k in range(round(CROSSING_END_S / DT)):
        sign = 1.0 if (k // 30) % 2 == 0 else -1.0
        override.command("drone_0", sign * yaw, sign * gimbal)
        override.command("drone_1", -sign * yaw, -sign * gimbal)
        observations, _, terminations, _, infos = director.step(observations)
        p0, p1 = (infos[a]["true_state"][:3] for a in ("drone_0", "drone_1"))
        values.append(float(ellipsoid_value(p0, p1, DRONE_ELLIPSOID)))
        collisions += sum(len(info["collisions"]) for info in infos.values())
        applied.append(abs(override.applied("drone_0")[0]))
        assert not any(terminations.values())
    assert collisions == 0
    assert max(applied) == pytest.approx(yaw)  # the override really was at full strength
    assert min(values) >= 0.98
    assert min(values) < 1.5  # the drones did come close: the constraint was active
    env.close()
