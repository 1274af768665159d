"""The drone-state estimator: against constant-velocity and constant-rate truths, in the env
(the observation holds the estimate, the reward the truth) and in the hardware runner's shot
tracker."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import cinema_env
from cinema_env.drone_estimator import DroneStateEstimator, SimulatedDronePoses, wrap_angle
from cinema_env.hardware.runner import measured_tracker
from cinema_env.model import STATE_DIM
from cinema_env.scene import Scenario, SensorNoise
from cinema_env.shotfile import load

RATE_HZ = 100.0


def test_estimate_of_a_constant_velocity_drone_beats_the_measurement_noise() -> None:
    """Poses of p(t) = p0 + v t with 1 cm noise at 100 Hz for 3 s: over the last second the
    position error RMS is under the 1 cm noise and the velocity error RMS under 0.1 m/s, a
    tenth of what differencing consecutive poses gives (sqrt(2) 1 cm x 100 Hz = 1.4 m/s)."""
    rng = np.random.default_rng(0)
    p0, v = np.array([1.0, -2.0, 2.0]), np.array([0.8, -0.3, 0.1])
    estimator = DroneStateEstimator(1, position_std_m=0.01, attitude_std_rad=0.01)
    estimator.reset(0.0, (p0 + 0.01 * rng.standard_normal(3))[None], np.zeros((1, 3)))
    position_errors, velocity_errors = [], []
    for k in range(1, 301):
        t = k / RATE_HZ
        estimator.update(t, (p0 + v * t + 0.01 * rng.standard_normal(3))[None], np.zeros((1, 3)))
        if t > 2.0:
            positions, velocities, _ = estimator.estimate(t)
            position_errors.append(positions[0] - (p0 + v * t))
            velocity_errors.append(velocities[0] - v)
    assert math.sqrt(np.mean(np.square(position_errors))) < 0.01
    differenced = math.sqrt(2) * 0.01 * RATE_HZ
    assert math.sqrt(np.mean(np.square(velocity_errors))) < min(0.1, differenced / 10)


def test_estimate_extrapolates_to_the_control_time_at_the_estimated_rate() -> None:
    """Noise-free poses of a constant velocity: the estimate 5 ms after the last pose is the
    truth at that time (the filter has converged onto the line)."""
    v = np.array([1.0, 0.0, 0.0])
    estimator = DroneStateEstimator(1, 0.0, 0.0)
    estimator.reset(0.0, np.zeros((1, 3)), np.zeros((1, 3)))
    for k in range(1, 401):
        estimator.update(k / RATE_HZ, (v * k / RATE_HZ)[None], np.zeros((1, 3)))
    positions, velocities, _ = estimator.estimate(4.005)
    np.testing.assert_allclose(positions[0], v * 4.005, atol=1e-3)
    np.testing.assert_allclose(velocities[0], v, atol=1e-3)


def test_yaw_estimate_crosses_pi_without_a_jump() -> None:
    """A yaw turning at 1 rad/s through +pi (measured wrapped to [-pi, pi)): the estimate
    stays within 1 degree of the truth, wrapped, at every pose."""
    estimator = DroneStateEstimator(1, 0.01, math.radians(0.5))
    rng = np.random.default_rng(1)
    yaw0 = 2.5
    estimator.reset(0.0, np.zeros((1, 3)), np.array([[0.0, 0.0, yaw0]]))
    for k in range(1, 201):
        t = k / RATE_HZ
        truth = yaw0 + 1.0 * t
        measured = wrap_angle(truth + math.radians(0.5) * rng.standard_normal())
        estimator.update(t, np.zeros((1, 3)), np.array([[0.0, 0.0, measured]]))
        if t > 0.5:
            yaw = estimator.estimate(t)[2][0, 2]
            assert abs(wrap_angle(yaw - truth)) < math.radians(1.0)


def test_simulated_poses_arrive_at_the_pose_rate_between_control_steps() -> None:
    """At 100 Hz and a 30 Hz control step, 1 s of steps fuses exactly 100 poses: a drone that
    moved 1 m in that second in a straight line at constant speed is estimated near 1 m."""
    noise = SensorNoise(drone_position_std_m=0.0, drone_attitude_std_rad=0.001,
                        drone_pose_rate_hz=RATE_HZ)
    poses = SimulatedDronePoses(1, noise)
    state = np.zeros((1, STATE_DIM))
    poses.reset(state, np.random.default_rng(0))
    fused = []
    original = poses.estimator.update

    def counting(time_s: float, positions: np.ndarray, attitudes: np.ndarray) -> None:
        fused.append(time_s)
        original(time_s, positions, attitudes)

    poses.estimator.update = counting  # type: ignore[method-assign]
    for k in range(1, 31):
        state = state.copy()
        state[0, 0] = k / 30.0
        poses.step(k / 30.0, state)
    assert len(fused) == 100
    np.testing.assert_allclose(fused, np.arange(1, 101) / RATE_HZ, atol=1e-12)
    assert poses.states[0, 0] == pytest.approx(1.0, abs=0.01)


def _noisy(scenario: Scenario) -> Scenario:
    noise = dataclasses.replace(scenario.sensor_noise, drone_position_std_m=0.01,
                                drone_attitude_std_rad=math.radians(0.5))
    return dataclasses.replace(scenario, sensor_noise=noise)


def test_env_observes_the_estimate_and_rewards_the_truth() -> None:
    """With pose noise, every observation's own position is the estimate (off the truth by
    about the noise, never exactly on it) while the infos' true state is the World's; without
    it the observation holds the true state exactly."""
    scenario = load("dolly")
    for noisy in (False, True):
        env = cinema_env.parallel_env(_noisy(scenario) if noisy else scenario)
        observations, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        errors = []
        for _ in range(60):
            action = {"drone_0": rng.uniform(-0.3, 0.3, 6).astype(np.float32)}
            observations, _, _, _, infos = env.step(action)
            fields = env.layout.split(observations["drone_0"])
            truth = np.asarray(infos["drone_0"]["true_state"])
            np.testing.assert_array_equal(truth, env.world.drone_states()[0])
            errors.append(np.concatenate([fields["position"] - truth[:3],
                                          fields["velocity"][:2] - truth[3:5],
                                          fields["attitude"] - truth[5:8]]))
        env.close()
        errors = np.array(errors)
        if not noisy:
            assert np.abs(errors).max() < 1e-5  # float32 rounding of the true state
        else:
            position = np.abs(errors[:, 0:3])
            assert 1e-4 < np.sqrt(np.mean(position**2)) < 0.01
            assert np.sqrt(np.mean(errors[:, 3:5] ** 2)) < 0.15
            assert np.abs(errors[:, 5:8]).max() < math.radians(2.0)


def test_mpcc_frames_the_dolly_as_well_with_noisy_poses() -> None:
    """2 s of the dolly with 1 cm / 0.5 deg pose noise frame within 2 px (median) of the
    noise-free flight."""
    from scenarios.policies import make_policy

    medians = []
    for scenario in (load("dolly"), _noisy(load("dolly"))):
        env = cinema_env.parallel_env(scenario)
        policy = make_policy("mpcc", scenario, 0)
        observations, _ = env.reset(seed=0)
        policy.reset(0)
        errors = []
        for _ in range(60):
            observations, _, _, _, infos = env.step(policy.act(observations))
            errors.append(infos["drone_0"]["metrics"]["framing_error_px"][0])
        env.close()
        medians.append(float(np.median(errors)))
    assert abs(medians[1] - medians[0]) < 2.0


def test_hardware_tracker_estimates_the_velocity_from_the_reported_poses() -> None:
    """A vehicle reporting its poses flying east at 1.5 m/s but a zero velocity: with the
    shot's pose noise the runner's tracker's estimator, not the report, gives the observed
    velocity."""
    scenario = _noisy(load("dolly"))
    tracker = measured_tracker(scenario)
    dt = 1.0 / scenario.control_hz

    def state(t: float) -> np.ndarray:
        return np.concatenate([[-1.0 + 1.5 * t, -4.0, 2.0], np.zeros(7)])[None]

    subject = [np.array([0.0, 0.0, 0.9])]
    tracker.reset_measured(state(0.0), np.zeros((1, 3)), subject)
    for k in range(1, 61):
        observations = tracker.update_measured(k * dt, state(k * dt), np.zeros((1, 3)), subject)
    fields = tracker.layout.split(observations["drone_0"])
    np.testing.assert_allclose(fields["velocity"], [1.5, 0.0, 0.0], atol=0.05)
    np.testing.assert_allclose(fields["position"], state(60 * dt)[0, :3], atol=1e-3)
