"""The env's observation pipeline, fed by measured drone states instead of a simulator.

`ShotObserver` owns what `cinema_env.env.CinemaParallelEnv` keeps beside its world: each drone's
live shot (rail, beta, framing targets) and the scenario's timed events, and the env's step
kernel (`cinema_env.step_kernel`: one constant-velocity Kalman filter per subject, the rail
progress theta* searched near its previous value, every drone's observation row). The hardware
runner and the in-process reference of tests/test_hardware_closed_loop.py both use it, so a
policy sees the same numbers from a vehicle as from the model. As in the env, subject-relative
rails are re-placed before every update (`cinema_env.subject_rails`), and where the shot gives
the drones' pose noise the reported positions and attitudes go through the env's drone-state
estimator (`cinema_env.drone_estimator.DroneStateEstimator`), whose estimate is observed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cinema_env.costs import DEFAULT_WEIGHTS, targets_array
from cinema_env.drone_estimator import DroneStateEstimator
from cinema_env.hardware.link import DroneState
from cinema_env.observation import ObservationLayout, agent_names
from cinema_env.rails import VirtualRail
from cinema_env.scene import BetaChange, FramingChange, RailChange, Scenario
from cinema_env.step_kernel import KernelSetup, make_step_kernel
from cinema_env.subject_rails import SubjectRailTracker, move_subject_rails, subject_estimates


@dataclass
class LiveShot:
    """A drone's shot as it stands now: rail, progress weight beta, framing targets (K x 5)."""

    rail: VirtualRail
    beta: float
    targets: np.ndarray


class ShotObserver:
    """Observations of every drone of `scenario` from drone states and subject measurements."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.agents = agent_names(len(scenario.drones))
        self.layout = ObservationLayout(len(scenario.actors), len(scenario.drones))
        self.time_s = 0.0
        self.shots: list[LiveShot] = []
        self._kernel = make_step_kernel(KernelSetup.for_scenario(scenario, simulated_noise=False))
        self._events: list[RailChange | FramingChange | BetaChange] = []
        noise = scenario.sensor_noise
        self._estimator = (
            DroneStateEstimator(len(scenario.drones), noise.drone_position_std_m,
                                noise.drone_attitude_std_rad)
            if noise.drone_poses_noisy else None
        )
        self._subject_rails = SubjectRailTracker([d.shot.subject_rail for d in scenario.drones])
        self._estimates = np.zeros((len(scenario.actors), 6))
        """The subjects' Kalman estimates (K, 6) of the last observations."""

    @property
    def progress(self) -> np.ndarray:
        """Every drone's theta* (M,) (m), a copy."""
        return self._kernel.thetas.copy()

    def reset(
        self, states: Sequence[DroneState], measurements: Sequence[np.ndarray]
    ) -> dict[str, np.ndarray]:
        """Start the shot at time 0 from each drone's state and each subject's first position
        measurement (3,) (world ENU, m); returns every drone's observation."""
        scenario = self.scenario
        n_subjects = len(scenario.actors)
        self.shots = [
            LiveShot(
                VirtualRail(np.asarray(d.shot.rail_points)), d.shot.beta,
                targets_array(d.shot.framing, n_subjects),
            )
            for d in scenario.drones
        ]
        kernel = self._kernel
        kernel.set_live_shots(self.shots)
        kernel.measurements[:] = np.asarray(measurements, dtype=float).reshape(n_subjects, 3)
        kernel.reset_filters()
        self._events = sorted(scenario.events, key=lambda e: e.time_s)
        self.time_s = 0.0
        self._read(states, first=True)
        kernel.thetas[:] = [
            s.rail.closest_theta(p) for s, p in zip(self.shots, kernel.states[:, :3], strict=True)
        ]
        observations = self._observations()
        if self._subject_rails:
            self._subject_rails.reset()
            self._estimates = subject_estimates(self.layout, observations[self.agents[0]])
            self._move_subject_rails(0.0)
            observations = self._observations()
        return observations

    def update(
        self, time_s: float, states: Sequence[DroneState],
        measurements: Sequence[np.ndarray | None],
    ) -> dict[str, np.ndarray]:
        """Advance to `time_s` (s since reset): apply due events, predict every subject filter
        and fuse the fresh measurements (None: none since the last update), move theta*."""
        dt = time_s - self.time_s
        self.time_s = time_s
        while self._events and self._events[0].time_s <= time_s + 1e-9:
            self._apply(self._events.pop(0), states)
        kernel = self._kernel
        for s, z in enumerate(measurements):
            kernel.fresh[s] = z is not None
            if z is not None:
                kernel.measurements[s] = z
        self._read(states)
        if self._subject_rails:
            self._move_subject_rails(dt)
        kernel.advance(dt)
        observations = self._observations()
        if self._subject_rails:
            self._estimates = subject_estimates(self.layout, observations[self.agents[0]])
        return observations

    def contour_errors(self, states: Sequence[DroneState]) -> np.ndarray:
        """Each drone's distance (M,) from its rail point at theta* (m)."""
        return np.array(
            [
                float(np.linalg.norm(shot.rail.point(theta) - st.position))
                for shot, theta, st in zip(self.shots, self.progress, states, strict=True)
            ]
        )

    def _apply(
        self, event: RailChange | FramingChange | BetaChange, states: Sequence[DroneState]
    ) -> None:
        shot = self.shots[event.drone]
        if isinstance(event, RailChange):
            # As env.set_rail: theta* is re-projected onto the new rail (global search).
            shot.rail = VirtualRail(np.asarray(event.rail_points, dtype=float))
            self._subject_rails.release(event.drone)
            self._kernel.thetas[event.drone] = shot.rail.closest_theta(
                self._kernel.states[event.drone, :3]
            )
        elif isinstance(event, FramingChange):
            shot.targets = targets_array(event.framing, len(self.scenario.actors))
        else:
            shot.beta = float(event.beta)
        self._kernel.set_live_shots(self.shots)

    def _read(self, states: Sequence[DroneState], first: bool = False) -> None:
        """The drones' states into the kernel (model layout and linear velocities); with pose
        noise, their positions and attitudes through the estimator (at `time_s`; `first`: the
        estimator starts from them)."""
        kernel = self._kernel
        kernel.states[:] = [st.model_state() for st in states]
        kernel.velocities[:] = [st.velocity for st in states]
        estimator = self._estimator
        if estimator is not None:
            positions, attitudes = kernel.states[:, 0:3].copy(), kernel.states[:, 5:8].copy()
            if first:
                estimator.reset(self.time_s, positions, attitudes)
            else:
                estimator.update(self.time_s, positions, attitudes)
            estimator.write(self.time_s, kernel.states, kernel.velocities)

    def _move_subject_rails(self, dt_s: float) -> None:
        """`cinema_env.subject_rails.move_subject_rails` at `time_s`, from the last estimates
        `dt_s` (s) before."""
        kernel = self._kernel
        move_subject_rails(
            self._subject_rails, self.shots, kernel.states[:, :3], kernel.thetas, self.time_s,
            self._estimates, dt_s, [DEFAULT_WEIGHTS.theta_dot_per_m2_s2] * len(self.shots),
        )
        kernel.set_live_shots(self.shots)

    def _observations(self) -> dict[str, np.ndarray]:
        """Every drone's observation from the states `_read` last gave the kernel."""
        rows = self._kernel.rows(self.scenario.duration_s - self.time_s)
        return dict(zip(self.agents, rows, strict=True))
