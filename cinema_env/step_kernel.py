"""The per-step arithmetic after the physics, on the team's named arrays.

Per control step the shot tracker (`cinema_env.shot_tracker`) needs, after `World.step`: every
subject's Kalman estimate from its noisy measurement; every drone's theta* (searched near the
previous one), its rate and whether it left the flight volume; every drone's observation row
(`cinema_env.observation`) and its rail's frame at theta* (which the reward reuses). A
`StepKernel` is the team's arrays (`cinema_env.team_arrays.TeamArrays`) with these stages, in
this order:

1. `draw_noise`: every standard normal draw of the step from the noise source (a numpy
   Generator), the subjects' measurement noise, then the drones' own-state noise;
2. `advance(dt)`: theta*, its rate and the volume test (`rails_native.c`, or its Python
   reference `VirtualRail.closest_theta`), then every subject's filter step
   (`cinema_env.kalman.team_filters`, the simulated noise applied there);
3. `rows(time_remaining_s)`: the rail frames at theta* and the solver windows to refit
   (`rails_native.c`, or `VirtualRail.frame`), then every drone's observation
   (`cinema_env.observation.team_rows`, the own-state noise applied there).

The CasADi functions are compiled to machine code where a C compiler is found (else CasADi's
virtual machine evaluates the same Function) and bound to the arrays by argument name. What
feeds the physics before it (the actions, the actors) is `cinema_env.team_inputs`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.kalman import ConstantVelocityKalmanFilter, team_filters
from cinema_env.model import STATE_DIM
from cinema_env.observation import (
    LOOKAHEAD_M,
    RAIL_WINDOW_AHEAD_M,
    RAIL_WINDOW_BEHIND_M,
    THETA_SEARCH_WINDOW_M,
    ObservationLayout,
    OwnNoise,
    framing_row,
    team_rows,
)
from cinema_env.rails import SAMPLE_SPACING_M, WINDOW_QUANTUM_M, VirtualRail
from cinema_env.rails_native import RAIL_BUFFERS, RAIL_CONFIG, rail_library
from cinema_env.scene import Scenario
from cinema_env.symbolic import dual, preconverted_call
from cinema_env.team_arrays import TeamArrays, bind_by_name

if TYPE_CHECKING:
    from cinema_env.shot_tracker import ShotState


@dataclass(frozen=True)
class KernelSetup:
    """What a step kernel is built for.

    layout: the observation layout (M drones, K subjects). volume_min, volume_max: the flight
    volume's corners (m, world). noisy_fields: (field, std) per noisy own-state field (0
    position m, 1 velocity m/s, 2 attitude rad), in draw order. measurement_std_m: the
    subjects' measurement noise the filters assume. control_dt_s: the control step (s), the
    default time step of `advance`. subject_noise_std_m: the std (m) of the simulated
    measurement noise the kernel adds to `measurements` (0: they are measured already).
    intrinsics: the cameras' widest lens (the observation's image features use it at each
    drone's `zooms`).
    """

    layout: ObservationLayout
    volume_min: tuple[float, float, float]
    volume_max: tuple[float, float, float]
    noisy_fields: tuple[tuple[int, float], ...]
    measurement_std_m: float
    control_dt_s: float
    subject_noise_std_m: float = 0.0
    intrinsics: Intrinsics = BEBOP2_INTRINSICS

    @classmethod
    def for_scenario(cls, scenario: Scenario, simulated_noise: bool = True,
                     intrinsics: Intrinsics = BEBOP2_INTRINSICS) -> KernelSetup:
        """The setup of `scenario`'s drones and subjects: its flight volume, its subject
        measurement noise (none with `simulated_noise` False, as for measured positions),
        filters assuming it (at least 1 mm) and its control step. No own-state noise: the
        drones' noisy poses are filtered by `cinema_env.drone_estimator`, whose estimates the
        kernel reads as its states."""
        noise = scenario.sensor_noise
        volume = scenario.flight_volume
        low, high = (tuple(float(v) for v in corner)
                     for corner in (volume.min_corner, volume.max_corner))
        return cls(
            ObservationLayout(len(scenario.actors), len(scenario.drones)),
            (low[0], low[1], low[2]), (high[0], high[1], high[2]),
            (),
            max(noise.actor_position_std_m, 1e-3), 1.0 / scenario.control_hz,
            float(noise.actor_position_std_m) if simulated_noise else 0.0, intrinsics,
        )

    def filter(self) -> ConstantVelocityKalmanFilter:
        """A fresh filter of a subject (its other parameters are the filter's defaults)."""
        return ConstantVelocityKalmanFilter(measurement_std_m=self.measurement_std_m)


@dataclass(frozen=True)
class KernelInputs:
    """Arrays a step kernel reads in place instead of its own (each kept alive by the caller):
    `states` (M, 10), `velocities` (M, 3) (such as a World's live arrays), `measurements`
    (K, 3) (such as the World's actor targets: the true positions, which the kernel's simulated
    noise turns into measurements) and `zooms` (M,) the cameras' zoom factors (such as a
    `ZoomBank`'s; default all 1)."""

    states: np.ndarray | None = None
    velocities: np.ndarray | None = None
    measurements: np.ndarray | None = None
    zooms: np.ndarray | None = None


class StepKernel(TeamArrays):
    """The team's arrays and the stages of a step on them (see the module docstring).

    native: run `rails_native.c` and CasADi's compiled code where they build (False: the
    Python reference of the rail step and CasADi's virtual machine, the same Functions).
    """

    def __init__(self, setup: KernelSetup, inputs: KernelInputs | None = None,
                 native: bool = True) -> None:
        given = inputs or KernelInputs()
        super().__init__(
            setup.layout, len(setup.noisy_fields), setup.subject_noise_std_m > 0,
            {"states": given.states, "velocities": given.velocities,
             "measurements": given.measurements, "zooms": given.zooms},
        )
        self.setup = setup
        template = setup.filter()
        self.filter_constants[:] = (template.process_accel_std_m_s2**2,
                                    template.measurement_std_m**2, setup.subject_noise_std_m)
        self._initial_covariance = (template.measurement_std_m**2, 0.0,
                                    template.initial_velocity_std_m_s**2)
        self.noise_stds[:] = [std for _, std in setup.noisy_fields]
        self.volume[:] = (*setup.volume_min, *setup.volume_max)
        self.constants[:] = (THETA_SEARCH_WINDOW_M, SAMPLE_SPACING_M, WINDOW_QUANTUM_M)
        self.noise_source: np.random.Generator | None = None
        """The generator `step` and `draw_noise` fill `draws` from (None: the caller does)."""
        self.rails: tuple[VirtualRail, ...] = ()
        self._step_dt: float | None = None
        layout = setup.layout
        m, k = layout.n_drones, layout.n_subjects
        self._filters = None if k == 0 else team_filters.evaluator(
            self.filter_states.T, self.filter_covariances.T, self.measurements.T,
            self.subject_draws.T, self.fresh, self.dt_powers, self.filter_constants,
            setup.subject_noise_std_m > 0, compiled=native,
        )
        self._filter_call = None
        self._filtered = False
        """Whether the filters stepped since the observation stage last ran (their new values
        are in the next_filter_* arrays until it copies them back)."""
        if self._filters is not None:
            bind_by_name(self._filters, self)
            self._filter_call = self._filters.evaluate
        self._rows = observation_stage.evaluator(
            self.states.T, self.velocities.T, self.own_draws.reshape(m, -1).T, self.noise_stds,
            self.next_filter_states.ravel(), self.next_filter_covariances.ravel(), self.thetas,
            self.lengths, self.points.T, self.tangents.T, self.lookahead.T, self.betas,
            self.time_remaining, self.rail_params.T, self.framing.T, self.zooms, layout,
            OwnNoise(tuple(f for f, _ in setup.noisy_fields)), setup.intrinsics, compiled=native,
        )
        bind_by_name(self._rows, self)
        self._rows_call = self._rows.evaluate
        self._n_draws = self.draws.size
        self._library = rail_library() if native else None
        self._tables = np.zeros((m, 4), dtype=np.int64)
        """Per drone its rail's `native_tables` addresses and sample count."""
        self._scalars = np.zeros((m, 2))
        """Per drone its rail's knot spacing and length (m)."""
        if self._library is not None:
            config = {"drones": m, "state": STATE_DIM, "ahead": len(LOOKAHEAD_M)}
            self._config = np.array([config[name] for name in RAIL_CONFIG], dtype=np.int64)
            self._buffers = np.array(
                [self.array(name).ctypes.data for name in RAIL_BUFFERS], dtype=np.uintp
            )
            addresses = tuple(
                a.ctypes.data for a in (self._config, self._buffers, self._tables, self._scalars)
            )
            self._advance_call, self._arguments = preconverted_call(
                self._library, "cinema_rail_advance", addresses
            )
            self._frames_call, _ = preconverted_call(self._library, "cinema_rail_frames",
                                                     addresses)
            self._step_call, _ = preconverted_call(self._library, "cinema_rail_step", addresses)

    # -- shots and noise -----------------------------------------------------------------------

    def set_live_shots(self, shots: Sequence[ShotState]) -> None:
        """`set_shots` from every drone's live shot (after a reset or an edit)."""
        self.set_shots(
            [shot.rail for shot in shots], [shot.beta for shot in shots],
            [framing_row(shot.targets) for shot in shots],
        )

    def set_shots(self, rails: Sequence[VirtualRail], betas: Sequence[float],
                  framing_rows: Sequence[Sequence[float]]) -> None:
        """Every drone's rail, beta and framing field (after a reset or an edit)."""
        self.rails = tuple(rails)
        self.betas[:] = betas
        self.framing[:] = framing_rows
        self.lengths[:] = [rail.length for rail in self.rails]
        self.windows[:] = np.nan
        if self._library is not None:
            for j, rail in enumerate(self.rails):
                self._tables[j] = (*rail.native_tables(), rail.sample_count)
                self._scalars[j] = (rail.knot_spacing, rail.length)

    def set_noise_source(self, generator: np.random.Generator | None) -> None:
        """Draw every step's noise from `generator` (kept alive here) from now on."""
        self.noise_source = generator

    def draw_noise(self) -> None:
        """One standard normal draw per entry of `draws`, from the noise source, in order (the
        subjects' measurement noise, then drone 0's noisy own-state fields, drone 1's, ...)."""
        if self.noise_source is not None and self.draws.size:
            self.noise_source.standard_normal(out=self.draws)

    # -- the stages ----------------------------------------------------------------------------

    def reset_filters(self) -> None:
        """The filters' first update: position = measurement (with the simulated noise),
        velocity 0, covariance diag(r, initial velocity variance)."""
        std = self.setup.subject_noise_std_m
        measured = self.measurements
        if std > 0:
            measured = measured + (0.0 + std * self.subject_draws)
        self.filter_states[:, :3] = measured
        self.filter_states[:, 3:] = 0.0
        self.filter_covariances[:] = self._initial_covariance
        np.copyto(self.next_filter_states, self.filter_states)
        np.copyto(self.next_filter_covariances, self.filter_covariances)
        self._filtered = False

    def advance(self, dt_s: float | None = None) -> None:
        """A step of `dt_s` seconds (default: the setup's control step): theta*, its rate (0
        for a zero step), the volume test; the filters predict and update on the fresh
        `measurements`."""
        dt = self._set_dt(dt_s)
        if self._library is not None:
            self._advance_call(*self._arguments)
        else:
            self._advance_rails(dt)
        self._filter_step()

    def rows(self, time_remaining_s: float) -> np.ndarray:
        """Every drone's float32 observation (M, size) at `thetas`, a new array; fills the
        rail frames."""
        if self._library is not None:
            self._refit(self._frames_call(*self._arguments))
        else:
            self._rail_frames()
        return self._observe(time_remaining_s)

    def step(self, time_remaining_s: float) -> np.ndarray:
        """A control step: `draw_noise()`, `advance()` by the control step, then
        `rows(time_remaining_s)` (the rail stages of both in one C call where it builds)."""
        source = self.noise_source
        if source is not None and self._n_draws:
            source.standard_normal(out=self.draws)
        if self._library is None:
            self.advance()
            return self.rows(time_remaining_s)
        if self._step_dt != self.setup.control_dt_s:
            self._set_dt(None)
        stale = self._step_call(*self._arguments)
        self._filter_step()
        if stale:
            self._refit(stale)
        return self._observe(time_remaining_s)

    def _set_dt(self, dt_s: float | None) -> float:
        dt = self.setup.control_dt_s if dt_s is None else dt_s
        if dt != self._step_dt:
            self.dt_powers[:] = (dt, dt**2, dt**3, dt**4)
            self._step_dt = dt
        return dt

    def _filter_step(self) -> None:
        """`team_filters` from the filter arrays into the next_filter_* arrays, which the
        observation stage reads and copies back (here, where it has not run since the last
        filter step)."""
        if self._filter_call is not None:
            if self._filtered:
                np.copyto(self.filter_states, self.next_filter_states)
                np.copyto(self.filter_covariances, self.next_filter_covariances)
            self._filter_call()
            self._filtered = True

    def _refit(self, stale: int) -> None:
        """New solver parameters for the drones `cinema_rail_frames` flagged (`stale` of
        them)."""
        if stale:
            for j in np.flatnonzero(self.stale).tolist():
                self.rail_params[j] = self.rails[j].solver_parameters(
                    float(self.thetas[j]), RAIL_WINDOW_BEHIND_M, RAIL_WINDOW_AHEAD_M
                )
            self.stale[:] = 0.0

    def _observe(self, time_remaining_s: float) -> np.ndarray:
        """`observation_stage` at `time_remaining_s`: the rows, as a new float32 array."""
        self.time_remaining[0] = time_remaining_s
        self._rows_call()
        self._filtered = False
        return self.observations.astype(np.float32)

    # -- the Python reference of rails_native.c ------------------------------------------------

    def _advance_rails(self, dt: float) -> None:
        previous = self.thetas.copy()
        positions = self.states[:, 0:3]
        self.thetas[:] = [
            rail.closest_theta(p, near=near, window_m=THETA_SEARCH_WINDOW_M)
            for rail, p, near in zip(self.rails, positions, previous.tolist(), strict=True)
        ]
        self.theta_dots[:] = (self.thetas - previous) / dt if dt > 0 else 0.0
        low, high = self.volume[:3], self.volume[3:]
        self.left_volume[:] = [
            not (all(low <= p) and all(p <= high)) for p in positions
        ]

    def _rail_frames(self) -> None:
        for j, (rail, theta) in enumerate(zip(self.rails, self.thetas.tolist(), strict=True)):
            frame = rail.frame(theta, LOOKAHEAD_M)
            self.points[j], self.tangents[j], self.lookahead[j] = frame[0:3], frame[3:6], frame[6:]
            self.rail_params[j] = rail.solver_parameters(
                theta, RAIL_WINDOW_BEHIND_M, RAIL_WINDOW_AHEAD_M
            )


@dual(outputs=("observations", "filter_states", "filter_covariances"))
def observation_stage(
    states: ca.SX, velocities: ca.SX, own_draws: ca.SX, noise_stds: ca.SX,
    next_filter_states: ca.SX, next_filter_covariances: ca.SX, thetas: ca.SX, lengths: ca.SX,
    points: ca.SX, tangents: ca.SX, lookahead: ca.SX, betas: ca.SX, time_remaining: ca.SX,
    rail_params: ca.SX, framing: ca.SX, zooms: ca.SX, layout: ObservationLayout, noise: OwnNoise,
    intrinsics: Intrinsics,
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """`team_rows` on the filters' new estimates next_filter_states (6 K,), which it also
    returns as the current ones, with next_filter_covariances (3 K,): one compiled call makes
    the rows and carries the filter step over (the other arguments as `team_rows`')."""
    rows = team_rows(states, velocities, own_draws, noise_stds, next_filter_states, thetas,
                     lengths, points, tangents, lookahead, betas, time_remaining, rail_params,
                     framing, zooms, layout, noise, intrinsics)
    return rows, next_filter_states, next_filter_covariances


def make_step_kernel(setup: KernelSetup, native: bool = True,
                     inputs: KernelInputs | None = None) -> StepKernel:
    """The step kernel for `setup`, compiled where it builds (and `native`), reading `inputs`'
    arrays in place where given."""
    return StepKernel(setup, inputs, native)
