"""`ShotTracker`: the one shot pipeline of the simulator and of real drones.

Per drone it keeps the live shot (`ShotState`: rail, beta, framing targets, cost weights),
applies the scenario's timed events and the director's live edits, and runs the step kernel
(`cinema_env.step_kernel`): every subject's constant-velocity Kalman filter, every drone's
theta* (m along its rail, searched near the previous one), its rate (m/s), the flight-volume
test and every drone's observation row (`cinema_env.observation`). `CinemaParallelEnv` feeds it
the simulator's true states (it adds the scenario's sensor noise); the hardware runner feeds
it telemetry and measured subject positions (no simulated noise), so a policy gets the same
numbers from a vehicle as from the simulator. Subject-relative rails
(`cinema_env.subject_rails`) are re-placed before every control step from the subjects'
estimates of the last observation (`follow_subjects`, `remember`); measured drone poses go
through the drone-state estimator (`cinema_env.drone_estimator`) where the shot gives their
noise (the simulator runs its own `SimulatedDronePoses` and feeds the kernel the estimate).

Frames and units: world ENU, metres, seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.costs import DEFAULT_WEIGHTS, CostWeights, targets_array
from cinema_env.drone_estimator import DroneStateEstimator
from cinema_env.observation import ObservationLayout, agent_names
from cinema_env.rails import VirtualRail
from cinema_env.scene import BetaChange, FramingChange, FramingTarget, RailChange, Scenario
from cinema_env.step_kernel import KernelInputs, KernelSetup, StepKernel, make_step_kernel
from cinema_env.subject_rails import SubjectRailTracker, move_subject_rails, subject_estimates

ShotEvent = RailChange | FramingChange | BetaChange
"""A scenario's timed edit of one drone's shot."""
EVENT_TIME_TOLERANCE_S = 1e-9
"""An event is due once the shot clock is within this of its time (s)."""


@dataclass
class ShotState:
    """A drone's live shot: rail, beta, framing targets and weights (editable mid-episode).

    targets: (TARGET_SIZE, K) the framing as `cinema_env.costs.targets_array` lays it out;
    weights_vector: `weights.vector()`, kept in step by `ShotTracker.set_weights`.
    """

    rail: VirtualRail
    beta: float
    framing: tuple[FramingTarget, ...]
    targets: np.ndarray
    weights: CostWeights
    weights_vector: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.weights_vector = self.weights.vector()


class ShotTracker:
    """Every drone's live shot of `scenario`, its events and edits, theta* and observations.

    weights: the cost weights every shot starts from (each with its shot's visibility form).
    simulated_noise: whether the kernel adds the scenario's sensor noise to the states and
    subject positions it is given (True for the simulator; False for measured ones).
    intrinsics: the cameras' widest lens (the observation's image features).
    """

    def __init__(self, scenario: Scenario, weights: CostWeights = DEFAULT_WEIGHTS, *,
                 simulated_noise: bool = True,
                 intrinsics: Intrinsics = BEBOP2_INTRINSICS) -> None:
        n_drones, n_subjects = len(scenario.drones), len(scenario.actors)
        self.scenario = scenario
        self.weights = weights
        self.agents = agent_names(n_drones)
        self.layout = ObservationLayout(n_subjects, n_drones)
        self.setup = KernelSetup.for_scenario(scenario, simulated_noise, intrinsics)
        self.shots: list[ShotState] = []
        self.time_s = 0.0
        """The shot clock (s since the start)."""
        self.revision = 0
        """Counts the edits of a framing, a beta or weights (what the reward holds constant)."""
        self._events: list[ShotEvent] = []
        self._kernel: StepKernel | None = None
        self._scenario_rails: list[VirtualRail] = []
        """The scenario's own rails, built on the first start and shared by later ones."""
        self.subject_rails = SubjectRailTracker([d.shot.subject_rail for d in scenario.drones])
        """The shots' subject-relative rails, re-placed by `follow_subjects`."""
        self._estimates = np.zeros((n_subjects, 6))
        """The subjects' Kalman estimates (K, 6) of the last observation (`remember`)."""
        noise = scenario.sensor_noise
        self.estimator = (
            DroneStateEstimator(n_drones, noise.drone_position_std_m, noise.drone_attitude_std_rad)
            if noise.drone_poses_noisy and not simulated_noise else None
        )
        """Filters measured drone poses (`reset_measured`, `update_measured`) where the shot
        gives their noise; None otherwise (and in the simulator, which filters its own)."""

    # -- the kernel ----------------------------------------------------------------------------

    def bind(self, inputs: KernelInputs | None = None, native: bool = True) -> StepKernel:
        """Build the step kernel, reading `inputs`' arrays in place (such as a World's live
        states and actor targets), compiled where it builds (and `native`)."""
        self._kernel = make_step_kernel(self.setup, native=native, inputs=inputs)
        if self.shots:
            self._kernel.set_live_shots(self.shots)
        return self._kernel

    @property
    def bound(self) -> bool:
        """Whether `bind` made a kernel (a copied tracker has none)."""
        return self._kernel is not None

    @property
    def kernel(self) -> StepKernel:
        """The step kernel and its arrays (`cinema_env.step_kernel`: states, thetas, ...)."""
        if self._kernel is None:
            raise RuntimeError("the shot tracker has no step kernel: call bind() first")
        return self._kernel

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the kernel (compiled code and bound arrays): a copy needs `bind`."""
        state = self.__dict__.copy()
        state["_kernel"] = None
        return state

    # -- the shot ------------------------------------------------------------------------------

    def start(self, weights: CostWeights | None = None) -> None:
        """Every drone's shot as the scenario gives it (with `weights`, default the tracker's,
        in its shot's visibility form), its events pending, the clock at 0."""
        if weights is not None:
            self.weights = weights
        scenario = self.scenario
        if not self._scenario_rails:
            self._scenario_rails = [
                VirtualRail(np.asarray(d.shot.rail_points)) for d in scenario.drones
            ]
        n_subjects = len(scenario.actors)
        self.shots = [
            ShotState(
                rail, d.shot.beta, d.shot.framing, targets_array(d.shot.framing, n_subjects),
                self.weights.with_visibility(d.shot.visibility),
            )
            for d, rail in zip(scenario.drones, self._scenario_rails, strict=True)
        ]
        self.revision += 1
        self._events = sorted(scenario.events, key=lambda e: e.time_s)
        self.time_s = 0.0
        self.subject_rails.reset()
        self.kernel.set_live_shots(self.shots)

    def locate(self, positions: np.ndarray) -> None:
        """Every drone's theta* from its position (M, 3) (m, world), searched along the whole
        rail (at the start of a shot)."""
        self.kernel.thetas[:] = [
            shot.rail.closest_theta(p) for shot, p in zip(self.shots, positions, strict=True)
        ]

    def apply_due_events(self, time_s: float, positions: np.ndarray) -> None:
        """Apply every event due at `time_s` (s); a rail change re-projects theta* from the
        drone's position in `positions` (M, 3) (m, world)."""
        while self._events and self._events[0].time_s <= time_s + EVENT_TIME_TOLERANCE_S:
            event = self._events.pop(0)
            if isinstance(event, RailChange):
                self.set_rail(event.drone, event.rail_points, positions[event.drone])
            elif isinstance(event, FramingChange):
                self.set_framing(event.drone, event.framing)
            elif isinstance(event, BetaChange):
                self.set_beta(event.drone, event.beta)

    @property
    def pending_events(self) -> bool:
        """Whether timed events are still to come."""
        return bool(self._events)

    def set_rail(self, drone: int, points: np.ndarray | Sequence[Sequence[float]],
                 position: np.ndarray) -> None:
        """Replace a drone's rail (world points, m); theta* is re-projected from `position`
        (3,) onto the new rail (global search). A subject-relative rail becomes this world
        rail until the next start."""
        shot = self.shots[drone]
        shot.rail = VirtualRail(np.asarray(points, dtype=float))
        self.subject_rails.release(drone)
        self.kernel.thetas[drone] = shot.rail.closest_theta(position)
        self.kernel.set_live_shots(self.shots)

    def set_framing(self, drone: int, framing: Sequence[FramingTarget]) -> None:
        """Replace a drone's framing targets (pixel, distance, subjects, weights)."""
        shot = self.shots[drone]
        shot.framing = tuple(framing)
        shot.targets = targets_array(shot.framing, len(self.scenario.actors))
        self.revision += 1
        self.kernel.set_live_shots(self.shots)

    def set_beta(self, drone: int, beta: float) -> None:
        """Switch a drone's rail progress weight beta (0: subject-driven, > 0: advance)."""
        if not np.isfinite(beta) or beta < 0:
            raise ValueError(f"beta must be a finite number >= 0, got {beta!r}")
        self.shots[drone].beta = float(beta)
        self.revision += 1
        self.kernel.set_live_shots(self.shots)

    def set_weights(self, drone: int, weights: CostWeights) -> None:
        """Replace a drone's cost weights."""
        shot = self.shots[drone]
        shot.weights = weights
        shot.weights_vector = weights.vector()
        self.revision += 1

    # -- subject-relative rails ----------------------------------------------------------------

    def remember(self, observations: dict[str, np.ndarray]) -> None:
        """Keep the subjects' estimates of these observations for the next `follow_subjects`."""
        if self.subject_rails:
            self._estimates = subject_estimates(self.layout, observations[self.agents[0]])

    def follow_subjects(self, dt_s: float) -> None:
        """Re-place every subject-relative rail for the shot clock's time from the remembered
        estimates `dt_s` (s) before (`cinema_env.subject_rails.move_subject_rails`; theta*
        re-projected from the kernel's drone positions, a timed rail's beta set)."""
        if not self.subject_rails:
            return
        kernel = self.kernel
        move_subject_rails(
            self.subject_rails, self.shots, kernel.states[:, 0:3], kernel.thetas, self.time_s,
            self._estimates, dt_s, [shot.weights.theta_dot_per_m2_s2 for shot in self.shots],
        )
        self.revision += 1
        kernel.set_live_shots(self.shots)

    def step(self, dt_s: float) -> dict[str, np.ndarray]:
        """A simulated control step of `dt_s` (s) ending at the shot clock's time, after the
        physics and the due events: `follow_subjects`, the kernel's control step (sensor noise,
        filters, theta*, volume test), every drone's observation (remembered for the next
        step's `follow_subjects`)."""
        following = bool(self.subject_rails)
        if following:
            self.follow_subjects(dt_s)
        observations = self.observations(self.kernel.step(self.time_remaining_s))
        if following:
            self.remember(observations)
        return observations

    def start_following(self) -> dict[str, np.ndarray]:
        """At the start of a shot: the kernel's observations, with every subject-relative rail
        first placed from them (and the observations made again on the placed rails)."""
        kernel = self.kernel
        observations = self.observations(kernel.rows(self.time_remaining_s))
        if self.subject_rails:
            self.remember(observations)
            self.follow_subjects(0.0)
            observations = self.observations(kernel.rows(self.time_remaining_s))
        return observations

    # -- measured states (real drones) ---------------------------------------------------------

    def reset_measured(self, states: np.ndarray, velocities: np.ndarray,
                       measurements: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
        """Start the shot at time 0 from every drone's model state (M, 10) and linear
        velocity (M, 3) and each subject's first measured position (3,) (m, world); every
        drone's observation."""
        self.start()
        kernel = self.kernel
        kernel.measurements[:] = np.asarray(measurements, dtype=float).reshape(-1, 3)
        kernel.reset_filters()
        self._read(states, velocities, first=True)
        self.locate(kernel.states[:, 0:3])
        return self.start_following()

    def update_measured(self, time_s: float, states: np.ndarray, velocities: np.ndarray,
                        measurements: Sequence[np.ndarray | None]) -> dict[str, np.ndarray]:
        """Advance to `time_s` (s since the start): due events, then every subject filter
        predicts and fuses its fresh measurement (None: none since the last update), theta*
        moves; every drone's observation."""
        dt = time_s - self.time_s
        self.time_s = time_s
        kernel = self.kernel
        for s, z in enumerate(measurements):
            kernel.fresh[s] = z is not None
            if z is not None:
                kernel.measurements[s] = z
        self._read(states, velocities)
        self.apply_due_events(time_s, kernel.states[:, 0:3])
        self.follow_subjects(dt)
        kernel.advance(dt)
        observations = self.observations(kernel.rows(self.time_remaining_s))
        self.remember(observations)
        return observations

    def _read(self, states: np.ndarray, velocities: np.ndarray, first: bool = False) -> None:
        """Measured states (M, 10) and velocities (M, 3) into the kernel; with pose noise,
        their positions and attitudes through the estimator at the shot clock's time (`first`:
        it starts from them)."""
        kernel = self.kernel
        kernel.states[:] = states
        kernel.velocities[:] = velocities
        estimator = self.estimator
        if estimator is not None:
            positions, attitudes = kernel.states[:, 0:3].copy(), kernel.states[:, 5:8].copy()
            if first:
                estimator.reset(self.time_s, positions, attitudes)
            else:
                estimator.update(self.time_s, positions, attitudes)
            estimator.write(self.time_s, kernel.states, kernel.velocities)

    # -- outputs -------------------------------------------------------------------------------

    @property
    def time_remaining_s(self) -> float:
        """The scenario's duration minus the shot clock (s)."""
        return self.scenario.duration_s - self.time_s

    def observations(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The kernel's rows (M, size) by agent name."""
        # (No strict zip: it would run the rows' iterator to its end, an IndexError inside.)
        return dict(zip(self.agents, rows, strict=False))

    @property
    def progress(self) -> np.ndarray:
        """Every drone's theta* (M,) (m), a copy."""
        return self.kernel.thetas.copy()

    def contour_errors(self, positions: np.ndarray) -> np.ndarray:
        """Each drone's distance (M,) (m) from its rail point at theta*, for positions (M, 3)."""
        return np.array([
            float(np.linalg.norm(shot.rail.point(theta) - p))
            for shot, theta, p in zip(self.shots, self.kernel.thetas.tolist(), positions,
                                      strict=True)
        ])
