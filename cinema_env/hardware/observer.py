"""The env's observation pipeline, fed by measured drone states instead of a simulator.

`ShotObserver` owns what `cinema_env.env.CinemaParallelEnv` keeps beside its world: each drone's
live shot (rail, beta, framing targets), the rail progress theta* searched near its previous
value, one constant-velocity Kalman filter per subject and the scenario's timed events; it
builds every drone's observation with `cinema_env.observation.build_observation`. The hardware
runner and the in-process reference of tests/test_hardware_closed_loop.py both use it, so a
policy sees the same numbers from a vehicle as from the model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cinema_env.actors import ConstantVelocityKalmanFilter
from cinema_env.costs import targets_array
from cinema_env.hardware.link import DroneState
from cinema_env.observation import (
    THETA_SEARCH_WINDOW_M,
    DroneView,
    ObservationLayout,
    agent_names,
    build_observation,
)
from cinema_env.rails import VirtualRail
from cinema_env.scene import BetaChange, FramingChange, RailChange, Scenario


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
        self.progress = np.zeros(len(scenario.drones))
        self.shots: list[LiveShot] = []
        self._filters: list[ConstantVelocityKalmanFilter] = []
        self._events: list[RailChange | FramingChange | BetaChange] = []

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
        std = max(scenario.sensor_noise.actor_position_std_m, 1e-3)
        self._filters = [
            ConstantVelocityKalmanFilter(measurement_std_m=std) for _ in range(n_subjects)
        ]
        for kf, z in zip(self._filters, measurements, strict=True):
            kf.update(z)
        self._events = sorted(scenario.events, key=lambda e: e.time_s)
        self.time_s = 0.0
        self.progress = np.array(
            [s.rail.closest_theta(st.position) for s, st in zip(self.shots, states, strict=True)]
        )
        return self._observations(states)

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
        for kf, z in zip(self._filters, measurements, strict=True):
            kf.predict(dt)
            if z is not None:
                kf.update(z)
        self.progress = np.array(
            [
                shot.rail.closest_theta(st.position, near=prev, window_m=THETA_SEARCH_WINDOW_M)
                for shot, st, prev in zip(self.shots, states, self.progress, strict=True)
            ]
        )
        return self._observations(states)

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
            self.progress[event.drone] = shot.rail.closest_theta(states[event.drone].position)
        elif isinstance(event, FramingChange):
            shot.targets = targets_array(event.framing, len(self.scenario.actors))
        else:
            shot.beta = float(event.beta)

    def _observations(self, states: Sequence[DroneState]) -> dict[str, np.ndarray]:
        estimates = np.array([kf.state for kf in self._filters]).reshape(-1, 6)
        remaining = self.scenario.duration_s - self.time_s
        positions = np.array([st.position for st in states])
        observations = {}
        for i, agent in enumerate(self.agents):
            st, shot = states[i], self.shots[i]
            view = DroneView(
                st.position, st.velocity, st.attitude, st.gimbal, shot.rail,
                float(self.progress[i]), shot.beta, shot.targets,
            )
            observations[agent] = build_observation(
                self.layout, view, estimates, np.delete(positions, i, axis=0), remaining
            )
        return observations
