"""Actor motion scripts and the constant-velocity Kalman filter (paper 3.1, docs/math.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cinema_env.actors import (
    DEFAULT_ACTOR_HEIGHT_M,
    ActorMotion,
    RandomWalker,
    WaypointWalker,
)
from cinema_env.kalman import ConstantVelocityKalmanFilter

# ---------------------------------------------------------------- waypoint walker


def test_rest_to_rest_leg_times_follow_the_trapezoid() -> None:
    # 4 m at 1 m/s with 1 m/s^2: 1 s up (0.5 m), 3 s cruise (3 m), 1 s down (0.5 m) -> 5 s.
    # Then a 2 s pause, then 0.5 m, too short to reach cruise: triangle, 2 sqrt(0.5) s.
    walker = WaypointWalker(
        [[0, 0, 1], [4, 0, 1], [4, 0.5, 1]], speeds_m_s=1.0, pauses_s=[0, 2, 0]
    )
    expected = [0.0, 5.0, 5.0 + 2.0 + 2 * math.sqrt(0.5)]
    np.testing.assert_allclose(walker.arrival_times_s, expected, atol=1e-12)
    for t, point in zip(expected, walker.waypoints, strict=True):
        np.testing.assert_allclose(walker.position_at(t), point, atol=1e-9)
    np.testing.assert_allclose(walker.position_at(0.5), [0.125, 0, 1], atol=1e-12)  # a t^2 / 2
    np.testing.assert_allclose(walker.position_at(2.5), [2.0, 0, 1], atol=1e-12)  # mid-cruise
    for t in np.linspace(5.0, 7.0, 9):  # the pause
        np.testing.assert_allclose(walker.position_at(t), [4, 0, 1], atol=1e-12)
        np.testing.assert_allclose(walker.velocity_at(t), 0.0, atol=1e-12)
    peak_time = 7.0 + math.sqrt(0.5)
    assert np.linalg.norm(walker.velocity_at(peak_time)) == pytest.approx(math.sqrt(0.5))
    np.testing.assert_allclose(walker.position_at(100.0), [4, 0.5, 1], atol=1e-9)  # stays


def test_walks_through_a_right_angle_at_half_speed() -> None:
    # Each 3 m leg at 1 m/s, accel 1, corner speed 1 * (1 + cos 90 deg) / 2 = 0.5 m/s:
    # 1 s up (0.5 m), 0.5 s down to 0.5 m/s (0.375 m), so 2.125 s cruise: corner at 3.625 s,
    # then the mirror image to the end at 7.25 s.
    walker = WaypointWalker([[0, 0], [3, 0], [3, 3]], speeds_m_s=1.0)
    np.testing.assert_allclose(walker.arrival_times_s, [0.0, 3.625, 7.25], atol=1e-12)
    np.testing.assert_allclose(
        walker.position_at(3.625), [3, 0, DEFAULT_ACTOR_HEIGHT_M], atol=1e-9
    )
    np.testing.assert_allclose(walker.velocity_at(3.625 - 1e-9), [0.5, 0, 0], atol=1e-6)
    np.testing.assert_allclose(walker.velocity_at(3.625 + 1e-9), [0, 0.5, 0], atol=1e-6)


def test_straight_through_keeps_speed_and_walking_back_stops() -> None:
    straight = WaypointWalker([[0, 0], [3, 0], [6, 0]], speeds_m_s=1.0)
    # one 6 m rest-to-rest run: 1 s up, 5 s cruise, 1 s down; the middle point at 3.5 s
    np.testing.assert_allclose(straight.arrival_times_s, [0.0, 3.5, 7.0], atol=1e-12)
    back = WaypointWalker([[0, 0], [3, 0], [0, 0]], speeds_m_s=1.0)
    # two 3 m rest-to-rest legs of 1 + 2 + 1 s
    np.testing.assert_allclose(back.arrival_times_s, [0.0, 4.0, 8.0], atol=1e-12)
    np.testing.assert_allclose(back.velocity_at(4.0), 0.0, atol=1e-12)


def test_slower_next_leg_is_entered_at_its_speed() -> None:
    # Straight on: leg 0 (10 m) at 2 m/s, leg 1 (10 m) at 0.5 m/s, accel 1: the walker brakes
    # from 2 to 0.5 m/s before the middle waypoint, over (4 - 0.25) / 2 = 1.875 m in 1.5 s.
    walker = WaypointWalker([[0, 0, 0], [10, 0, 0], [20, 0, 0]], speeds_m_s=[2.0, 0.5])
    t_leg0 = 2.0 + (10 - 2.0 - 1.875) / 2.0 + 1.5
    t_leg1 = (10 - 0.125) / 0.5 + 0.5  # enters at cruise speed, brakes 0.125 m in 0.5 s
    np.testing.assert_allclose(walker.arrival_times_s, [0, t_leg0, t_leg0 + t_leg1], atol=1e-9)
    assert np.linalg.norm(walker.velocity_at(t_leg0)) == pytest.approx(0.5)


def test_speed_and_acceleration_limits_hold_along_the_path() -> None:
    speeds = [1.5, 0.7, 1.2, 0.4]
    walker = WaypointWalker(
        [[0, 0], [6, 0], [6, 1], [2, 4], [0, 4]],
        speeds_m_s=speeds,
        pauses_s=[0, 0, 1.0, 0, 0],
        max_accel_m_s2=0.8,
    )
    dt = 1e-3
    times = np.arange(0.0, walker.period_s + 1.0, dt)
    positions = np.array([walker.position_at(t) for t in times])
    velocities = np.array([walker.velocity_at(t) for t in times])
    speed = np.linalg.norm(velocities, axis=1)
    leg = np.searchsorted(walker.arrival_times_s, times, side="right") - 1
    cap = np.array([speeds[min(i, 3)] for i in leg])
    assert np.all(speed <= cap + 1e-9)
    assert speed.max() == pytest.approx(1.5)
    assert np.all(np.abs(np.diff(speed)) / dt <= 0.8 + 1e-6)
    # velocity is the derivative of position (central differences, away from the corners; at
    # a change of acceleration the difference is off by at most accel * dt / 4)
    fd = (positions[2:] - positions[:-2]) / (2 * dt)
    smooth = np.linalg.norm(velocities[2:] - velocities[:-2], axis=1) < 0.01
    np.testing.assert_allclose(fd[smooth], velocities[1:-1][smooth], atol=0.8 * dt / 4 + 1e-9)
    # no position jumps anywhere
    assert np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1)) <= 1.5 * dt + 1e-9


def test_loop_is_periodic_and_start_time_delays() -> None:
    square = [[0, 0, 1], [2, 0, 1], [2, 2, 1], [0, 2, 1]]
    walker = WaypointWalker(square, speeds_m_s=1.0, pauses_s=0.5, loop=True, start_time_s=3.0)
    # every waypoint a stop: 0.5 s pause plus a 2 m rest-to-rest leg of 3 s, four times
    assert walker.period_s == pytest.approx(4 * 3.5)
    for t in (0.0, 1.0, 2.999):
        np.testing.assert_allclose(walker.position_at(t), square[0])
    for t in (3.3, 5.1, 9.7, 16.0):
        np.testing.assert_allclose(
            walker.position_at(t + 2 * walker.period_s), walker.position_at(t), atol=1e-9
        )
    np.testing.assert_allclose(walker.position_at(3.0 + 3 * 3.5), square[3], atol=1e-9)


def test_stepping_matches_the_time_function() -> None:
    walker: ActorMotion = WaypointWalker([[0, 0], [5, 0], [5, 5]], speeds_m_s=1.2)
    assert isinstance(walker, WaypointWalker)
    for _ in range(150):
        walker.step(1 / 30)
    np.testing.assert_allclose(walker.position, walker.position_at(5.0), atol=1e-9)
    np.testing.assert_allclose(walker.velocity, walker.velocity_at(5.0), atol=1e-9)
    walker.reset(seed=7)
    np.testing.assert_allclose(walker.position, [0, 0, DEFAULT_ACTOR_HEIGHT_M])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"waypoints": [[0, 0], [1, 0]], "speeds_m_s": [1.0, 2.0, 3.0]}, "speeds_m_s"),
        ({"waypoints": [[0, 0], [1, 0]], "speeds_m_s": 0.0}, "speeds_m_s"),
        ({"waypoints": [[0, 0], [1, 0]], "pauses_s": -1.0}, "pauses_s"),
        ({"waypoints": [[0, 0], [0, 0]]}, "zero length"),
        ({"waypoints": [0, 0, 1]}, "waypoints"),
        ({"waypoints": [[0, 0], [1, 0]], "max_accel_m_s2": 0.0}, "max_accel_m_s2"),
    ],
)
def test_waypoint_walker_rejects_bad_scripts(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        WaypointWalker(**kwargs)


# ---------------------------------------------------------------- random walker

PILLAR_XY = np.array([1.0, -1.0])
PILLAR_RADIUS_M = 1.5


def _in_pillar(xy: np.ndarray) -> bool:
    return bool(np.hypot(*(np.asarray(xy)[:2] - PILLAR_XY)) <= PILLAR_RADIUS_M)


def _walk(seed: int, steps: int, dt: float = 1 / 30) -> np.ndarray:
    walker = RandomWalker(
        [-5, -4], [6, 3], speed_m_s=1.4, seed=seed, blocked=_in_pillar, turn_interval_s=1.5
    )
    positions = [walker.position]
    for _ in range(steps):
        walker.step(dt)
        positions.append(walker.position)
    return np.array(positions)


def test_random_walker_stays_in_region_and_out_of_obstacles() -> None:
    path = _walk(seed=3, steps=30 * 600)  # ten minutes
    assert np.all(path[:, 0] >= -5) and np.all(path[:, 0] <= 6)
    assert np.all(path[:, 1] >= -4) and np.all(path[:, 1] <= 3)
    np.testing.assert_allclose(path[:, 2], DEFAULT_ACTOR_HEIGHT_M)
    distance_to_pillar = np.hypot(path[:, 0] - PILLAR_XY[0], path[:, 1] - PILLAR_XY[1])
    assert distance_to_pillar.min() > PILLAR_RADIUS_M
    # it explores: visits all four quadrants of the region around the pillar
    for sx, sy in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
        assert np.any((sx * (path[:, 0] - 0.5) > 2) & (sy * (path[:, 1] + 0.5) > 1.5))
    # it walks at its speed (sub-steps of 0.05 m, arcs barely shorter than chords)
    step_lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert np.median(step_lengths) == pytest.approx(1.4 / 30, rel=1e-3)
    assert step_lengths.max() <= 1.4 / 30 + 1e-12


def test_random_walker_is_deterministic_per_seed() -> None:
    np.testing.assert_array_equal(_walk(seed=11, steps=600), _walk(seed=11, steps=600))
    assert np.linalg.norm(_walk(seed=11, steps=600) - _walk(seed=12, steps=600), axis=1).max() > 1


def test_random_walker_reset_reseeds() -> None:
    walker = RandomWalker([0, 0], [10, 10], speed_m_s=1.0, seed=5)
    walker.reset(seed=21)
    first = [walker.position]
    for _ in range(100):
        walker.step(0.1)
        first.append(walker.position)
    walker.reset(seed=21)
    second = [walker.position]
    for _ in range(100):
        walker.step(0.1)
        second.append(walker.position)
    np.testing.assert_array_equal(first, second)
    v = walker.velocity
    assert v[2] == 0 and np.linalg.norm(v) == pytest.approx(1.0)


def test_random_walker_fixed_start_must_be_free() -> None:
    walker = RandomWalker([-5, -4], [6, 3], seed=0, blocked=_in_pillar, start_xy=[-4, 2])
    np.testing.assert_allclose(walker.position, [-4, 2, DEFAULT_ACTOR_HEIGHT_M])
    with pytest.raises(ValueError, match="start_xy"):
        RandomWalker([-5, -4], [6, 3], seed=0, blocked=_in_pillar, start_xy=[1, -1])


# ---------------------------------------------------------------- Kalman filter


ACCEL_STD_M_S2 = 0.2


def _track(
    seed: int, sigma_m: float, steps: int, dt: float, accel_std_m_s2: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Filter a target moving at (1.2, 0.5, 0) m/s plus, optionally, a white acceleration held
    over each step; the true states, the estimates and the reported stds, each (steps, 6)."""
    rng = np.random.default_rng(seed)
    p, v = np.array([1.0, -2.0, 0.9]), np.array([1.2, 0.5, 0.0])
    kf = ConstantVelocityKalmanFilter(
        process_accel_std_m_s2=ACCEL_STD_M_S2, measurement_std_m=sigma_m
    )
    truth, estimates, stds = [], [], []
    for k in range(steps):
        if k > 0:
            a = rng.normal(0.0, accel_std_m_s2, 3)
            p, v = p + v * dt + a * dt**2 / 2, v + a * dt
            kf.predict(dt)
        kf.update(p + rng.normal(0.0, sigma_m, 3))
        truth.append(np.concatenate([p, v]))
        estimates.append(kf.state)
        stds.append(np.sqrt(np.diag(kf.covariance)))
    return np.array(truth), np.array(estimates), np.array(stds)


def test_kalman_filter_beats_the_measurement_noise() -> None:
    sigma = 0.1
    truth, est, _ = _track(seed=0, sigma_m=sigma, steps=600, dt=1 / 30)
    error = est[200:] - truth[200:]
    rms_position = math.sqrt(np.mean(np.sum(error[:, :3] ** 2, axis=1)) / 3)
    assert rms_position < 0.5 * sigma
    rms_velocity = math.sqrt(np.mean(np.sum(error[:, 3:] ** 2, axis=1)) / 3)
    assert rms_velocity < 0.1
    np.testing.assert_allclose(est[-1, 3:], truth[-1, 3:], atol=0.15)


def test_kalman_filter_covariance_is_consistent() -> None:
    # On a target that does follow the filter's model (white acceleration of the assumed std),
    # the reported std matches the actual error spread over many independent runs.
    sigma, dt, steps = 0.05, 0.05, 100
    errors, stds = [], []
    for seed in range(200):
        truth, est, std = _track(seed, sigma, steps, dt, accel_std_m_s2=ACCEL_STD_M_S2)
        errors.append(est[-1] - truth[-1])
        stds.append(std[-1])
    empirical = np.sqrt(np.mean(np.square(errors), axis=0))
    np.testing.assert_allclose(empirical, np.mean(stds, axis=0), rtol=0.2)


def test_kalman_filter_first_update_and_prediction() -> None:
    kf = ConstantVelocityKalmanFilter(measurement_std_m=0.03, initial_velocity_std_m_s=2.0)
    assert not kf.initialized
    with pytest.raises(RuntimeError):
        kf.predict(0.1)
    kf.update(np.array([1.0, 2.0, 0.9]))
    np.testing.assert_array_equal(kf.state, [1, 2, 0.9, 0, 0, 0])
    np.testing.assert_allclose(np.diag(kf.covariance), [0.03**2] * 3 + [4.0] * 3)
    # a second measurement 0.1 s later, from a prior of velocity std 2 m/s, moves the velocity
    # estimate most of the way to (finite difference) 0.5 m/s / 0.1 s = 5 m/s in x
    kf.predict(0.1)
    kf.update(np.array([1.5, 2.0, 0.9]))
    assert 3.0 < kf.velocity[0] < 5.0
    kf.reset([0.0, 0.0, 1.0], [1.0, -0.5, 0.25])
    dt = 0.05
    predicted = kf.predict_positions(20, dt)
    assert predicted.shape == (20, 3)
    for k in range(20):
        np.testing.assert_allclose(predicted[k], [k * dt, -0.5 * k * dt, 1 + 0.25 * k * dt])


def test_kalman_prediction_grows_the_covariance_like_white_acceleration() -> None:
    # One predict from P0 = 0 gives Q: per axis sigma_a^2 [dt^4/4, dt^3/2; dt^3/2, dt^2].
    sigma_a, dt = 2.0, 0.5
    kf = ConstantVelocityKalmanFilter(process_accel_std_m_s2=sigma_a, measurement_std_m=1e-9,
                                      initial_velocity_std_m_s=1e-9)
    kf.reset(np.zeros(3))
    kf.predict(dt)
    P = kf.covariance
    # a constant acceleration a held over dt moves a dt^2 / 2 and changes speed by a dt
    assert P[0, 0] == pytest.approx(sigma_a**2 * (dt**2 / 2) ** 2, rel=1e-6)
    assert P[3, 3] == pytest.approx(sigma_a**2 * dt**2, rel=1e-6)
    assert P[0, 3] == pytest.approx(sigma_a**2 * (dt**2 / 2) * dt, rel=1e-6)
    assert P[0, 1] == pytest.approx(0.0, abs=1e-12)
