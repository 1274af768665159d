"""The drones' state estimate from motion-capture-like poses (the paper's Algorithm 1, line 4).

A pose is a position (3,) (world ENU, m) and an attitude (3,) (roll, pitch, yaw, rad; positive
pitch nose down, as `cinema_env.model`), measured `drone_pose_rate_hz` times a second with
isotropic Gaussian noise (`cinema_env.scene.SensorNoise`). `DroneStateEstimator` runs per
drone two constant-velocity Kalman filters (`cinema_env.kalman.ConstantVelocityKalmanFilter`,
the subjects' filter): one on the position (its velocity is the drone's velocity estimate), one
on the attitude (the yaw measurement unwrapped to within pi of the estimate); between the last
pose and the control time both are extrapolated at their estimated rates. The gimbal angles
are not measured by motion capture: they come from the drone (its own telemetry; in the
simulator the true angles).

The env (`SimulatedDronePoses`) samples the poses between two control steps from the true
states at the step's ends (linear interpolation; the physics returns only a step's end) and
writes the estimate into the arrays its step kernel reads as the drones' states, so every
policy (MPCC, heuristic, RL) observes the estimate; the reward is computed on the true state.
The hardware runner's shot tracker (`cinema_env.shot_tracker`) feeds the same estimator the
poses a vehicle reports.
"""

from __future__ import annotations

import math

import numpy as np

from cinema_env.kalman import ConstantVelocityKalmanFilter
from cinema_env.model import STATE_DIM
from cinema_env.scene import SensorNoise

POSITION_ACCEL_STD_M_S2 = 4.0
"""Process noise of the position filter: the std (m/s^2) of the drone's unmodelled
acceleration (a Bebop 2 at its 20 degree tilt limit accelerates at about 3.6 m/s^2)."""
ATTITUDE_ACCEL_STD_RAD_S2 = 20.0
"""Process noise of the attitude filter: the std (rad/s^2) of the unmodelled angular
acceleration (roll and pitch follow their commands within about 0.2 s)."""
MIN_MEASUREMENT_STD = 1e-4
"""The smallest measurement std (m or rad) a filter assumes, for a noise-free channel."""


def wrap_angle(angle: float) -> float:
    """`angle` (rad) wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class DroneStateEstimator:
    """Position, velocity and attitude of M drones from noisy poses (see the module docstring).

    position_std_m, attitude_std_rad: the poses' measurement noise the filters assume.
    """

    def __init__(self, n_drones: int, position_std_m: float, attitude_std_rad: float) -> None:
        self.n_drones = n_drones
        self._position_filters = [
            ConstantVelocityKalmanFilter(
                POSITION_ACCEL_STD_M_S2, max(position_std_m, MIN_MEASUREMENT_STD)
            )
            for _ in range(n_drones)
        ]
        self._attitude_filters = [
            ConstantVelocityKalmanFilter(
                ATTITUDE_ACCEL_STD_RAD_S2, max(attitude_std_rad, MIN_MEASUREMENT_STD)
            )
            for _ in range(n_drones)
        ]
        self.time_s = 0.0
        """Time (s) of the last pose."""

    def reset(self, time_s: float, positions: np.ndarray, attitudes: np.ndarray) -> None:
        """Start from one pose per drone, positions (M, 3) m and attitudes (M, 3) rad, at rest."""
        self.time_s = float(time_s)
        for kf, p in zip(self._position_filters, np.asarray(positions), strict=True):
            kf.reset(p)
        for kf, a in zip(self._attitude_filters, np.asarray(attitudes), strict=True):
            kf.reset(a)

    def update(self, time_s: float, positions: np.ndarray, attitudes: np.ndarray) -> None:
        """Fuse one pose per drone measured at `time_s` (s, not before the last pose)."""
        dt = max(float(time_s) - self.time_s, 0.0)
        self.time_s = float(time_s)
        for kf, p in zip(self._position_filters, np.asarray(positions), strict=True):
            kf.predict(dt)
            kf.update(p)
        for kf, a in zip(self._attitude_filters, np.asarray(attitudes, dtype=float), strict=True):
            kf.predict(dt)
            yaw = kf.position[2]
            kf.update(np.array([a[0], a[1], yaw + wrap_angle(float(a[2]) - yaw)]))

    def estimate(self, time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (M, 3) m, velocities (M, 3) m/s and attitudes (M, 3) rad (yaw wrapped to
        [-pi, pi)) at `time_s` (s), extrapolated from the last pose at the estimated rates."""
        ahead = max(float(time_s) - self.time_s, 0.0)
        position_states = np.array([kf.state for kf in self._position_filters])
        attitude_states = np.array([kf.state for kf in self._attitude_filters])
        positions = position_states[:, 0:3] + ahead * position_states[:, 3:6]
        attitudes = attitude_states[:, 0:3] + ahead * attitude_states[:, 3:6]
        attitudes[:, 2] = (attitudes[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
        return positions, position_states[:, 3:6].copy(), attitudes

    def write(self, time_s: float, states: np.ndarray, velocities: np.ndarray) -> None:
        """The estimate at `time_s` into model-layout states (M, 10) (position, vx, vy,
        attitude; the gimbal columns are left as they are) and velocities (M, 3), in place."""
        positions, rates, attitudes = self.estimate(time_s)
        states[:, 0:3] = positions
        states[:, 3:5] = rates[:, 0:2]
        states[:, 5:8] = attitudes
        velocities[:] = rates


class SimulatedDronePoses:
    """Noisy poses sampled from the simulator's true states, and the estimate they give.

    `states` (M, 10) and `velocities` (M, 3) hold the estimate (model layout; the gimbal
    columns copied from the truth) for a step kernel to read in place. Pose times are the
    multiples of 1 / `rate_hz` after the previous control time up to the current one.
    """

    def __init__(self, n_drones: int, noise: SensorNoise) -> None:
        self.noise = noise
        self.estimator = DroneStateEstimator(
            n_drones, noise.drone_position_std_m, noise.drone_attitude_std_rad
        )
        self.states = np.zeros((n_drones, STATE_DIM))
        self.velocities = np.zeros((n_drones, 3))
        self._previous = np.zeros((n_drones, STATE_DIM))
        self._time_s = 0.0
        self._pose_index = 0
        self._rng = np.random.default_rng()

    def reset(self, true_states: np.ndarray, rng: np.random.Generator) -> None:
        """Start at time 0 from one noisy pose of the true states (M, 10); noise from `rng`."""
        self._rng = rng
        self._time_s = 0.0
        self._pose_index = 0
        self._previous[:] = true_states
        positions, attitudes = self._noisy_pose(np.asarray(true_states, dtype=float))
        self.estimator.reset(0.0, positions, attitudes)
        self._write(true_states)

    def step(self, time_s: float, true_states: np.ndarray) -> None:
        """Every pose due in (previous control time, `time_s`] (s), interpolated between the
        previous true states and `true_states` (M, 10), fused; the estimate at `time_s`."""
        t0, t1 = self._time_s, float(time_s)
        rate = self.noise.drone_pose_rate_hz
        start, end = self._previous, np.asarray(true_states, dtype=float)
        yaw_change = (end[:, 7] - start[:, 7] + math.pi) % (2.0 * math.pi) - math.pi
        while (self._pose_index + 1) / rate <= t1 + 1e-9:
            self._pose_index += 1
            t = self._pose_index / rate
            fraction = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
            sample = start + fraction * (end - start)
            sample[:, 7] = start[:, 7] + fraction * yaw_change
            self.estimator.update(t, *self._noisy_pose(sample))
        self._time_s = t1
        self._previous[:] = end
        self._write(end)

    def _noisy_pose(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (M, 3) and attitudes (M, 3) of model-layout states, with the noise."""
        m = len(states)
        draws = self._rng.standard_normal((m, 6))
        positions = states[:, 0:3] + self.noise.drone_position_std_m * draws[:, 0:3]
        attitudes = states[:, 5:8] + self.noise.drone_attitude_std_rad * draws[:, 3:6]
        return positions, attitudes

    def _write(self, true_states: np.ndarray) -> None:
        self.estimator.write(self._time_s, self.states, self.velocities)
        self.states[:, 8:10] = np.asarray(true_states)[:, 8:10]
