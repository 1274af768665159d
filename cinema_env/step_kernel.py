"""The env's per-step arithmetic after the physics, in C where it builds, else in Python.

Per control step the env needs, after `World.step`: every subject's Kalman estimate from its
noisy measurement; every drone's theta* (searched near the previous one), its rate and whether
it left the flight volume; every drone's observation row (`cinema_env.observation`) and its
rail's frame at theta* (which the reward reuses). A step kernel does exactly that on arrays it
owns or reads in place:

- inputs: `states` (M, 10) and `velocities` (M, 3), the drones' true model-layout states and
  linear velocities (world); `measurements` (K, 3), the subjects' measured positions (m,
  world), or their true positions to which the kernel adds simulated noise
  (`KernelSetup.subject_noise_std_m` times `subject_draws`); `fresh` (K,), 1.0 where a
  measurement is new since the last step (the env's always are; a hardware link's may not
  be); `draws`, every standard normal draw of a step: `subject_draws` (K, 3) where the
  subjects' noise is simulated, then `own_draws` (M, F, 3) for the F noisy own-state fields,
  filled by the caller or, given a noise source (a numpy Generator), by `step` and
  `draw_noise` (in C with numpy's own sampler, libnpyrandom, where it links: the same numbers
  as Generator.standard_normal);
  `thetas` (M,), every drone's theta* (m), written by the caller at a reset or a rail change.
  The kernel owns these arrays, or reads the caller's (`KernelInputs`: the env gives the
  World's live drone states and actor positions) in place;
- outputs: `thetas`, `theta_dots` (M,) (m/s) and `left_volume` (M,) (1.0 where the drone is
  outside the flight volume) from `advance`; the rows returned by `rows` and `points`,
  `tangents` (M, 3) and `lookahead` (M, 3 len(LOOKAHEAD_M)), VirtualRail.frame at theta*.

Before the physics, `ActionWriter` clips the team's actions and scales them into the World's
inputs, and `ActorReader` reads every actor's position and velocity, the scripted walkers'
(`WaypointWalker`) in one C call.

`NativeStepKernel` runs `step_kernel.c` (one ctypes call per step, `step`); `PythonStepKernel` runs
the reference code (ConstantVelocityKalmanFilter, VirtualRail.closest_theta and frame,
`observation_rows`). Both give the same numbers (tests/test_perf_equivalence.py compares
them); `make_step_kernel` picks the C one where its library builds. The env and the hardware
observer (`cinema_env.hardware.observer`) both use a step kernel, so a policy gets the same
numbers from a vehicle as from the simulator.
"""

from __future__ import annotations

import ctypes
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from cinema_env.actors import ActorMotion, ConstantVelocityKalmanFilter, WaypointWalker
from cinema_env.costs import TARGET_SIZE
from cinema_env.model import STATE_DIM
from cinema_env.observation import (
    LOOKAHEAD_M,
    RAIL_WINDOW_AHEAD_M,
    RAIL_WINDOW_BEHIND_M,
    THETA_SEARCH_WINDOW_M,
    ObservationLayout,
    framing_row,
    observation_rows,
)
from cinema_env.rails import RAIL_PARAM_SIZE, SAMPLE_SPACING_M, WINDOW_QUANTUM_M, VirtualRail
from cinema_env.scene import Scenario
from cinema_env.symbolic import (
    SHARED_LIBRARY_FLAGS,
    bound_array,
    compiled_library,
    open_library,
    preconverted_call,
)

_FOLDER = Path(__file__).parent
_SOURCES = ("step_kernel.c", "rails_native.c")
_CONFIG = (
    "drones", "subjects", "size", "subjects_start", "rail_start", "closest", "contour",
    "params", "framing", "others_start", "ahead", "noisy", "draws", "noise_source",
)
"""The integer table's entries, in the order of the C code's C_* enum."""
_BUFFERS = (
    "states", "velocities", "measurements", "fresh", "filter_states", "filter_covariances",
    "own_draws", "subject_draws", "noise", "thetas", "theta_dots", "left_volume", "volume",
    "constants", "step", "betas", "params", "framing", "ahead", "relative", "points",
    "tangents", "lookahead", "rows", "windows", "stale",
)
"""The buffer table's arrays, in the order of the C code's B_* enum."""


@dataclass(frozen=True)
class KernelSetup:
    """What a step kernel is built for.

    layout: the observation layout (M drones, K subjects). volume_min, volume_max: the flight
    volume's corners (m, world). noisy_fields: (field, std) per noisy own-state field (0
    position m, 1 velocity m/s, 2 attitude rad), in draw order. measurement_std_m: the
    subjects' measurement noise the filters assume. control_dt_s: the control step (s), the
    default time step of `advance`. subject_noise_std_m: the std (m) of the simulated
    measurement noise the kernel adds to `measurements` (0: they are measured already).
    """

    layout: ObservationLayout
    volume_min: tuple[float, float, float]
    volume_max: tuple[float, float, float]
    noisy_fields: tuple[tuple[int, float], ...]
    measurement_std_m: float
    control_dt_s: float
    subject_noise_std_m: float = 0.0

    @classmethod
    def for_scenario(cls, scenario: Scenario, simulated_noise: bool = True) -> KernelSetup:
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
            float(noise.actor_position_std_m) if simulated_noise else 0.0,
        )

    def filter(self) -> ConstantVelocityKalmanFilter:
        """A fresh filter of a subject (its other parameters are the filter's defaults)."""
        return ConstantVelocityKalmanFilter(measurement_std_m=self.measurement_std_m)


class ShotFields(Protocol):
    """A drone's live shot as the env and the hardware observer keep it."""

    rail: VirtualRail
    beta: float
    targets: np.ndarray
    """(TARGET_SIZE, K) the framing targets (`cinema_env.costs.targets_array`)."""


@dataclass(frozen=True)
class KernelInputs:
    """Arrays a step kernel reads in place instead of its own (each kept alive by the caller):
    `states` (M, 10), `velocities` (M, 3) (such as a World's live arrays) and `measurements`
    (K, 3) (such as the World's actor targets: the true positions, which the kernel's simulated
    noise turns into measurements)."""

    states: np.ndarray | None = None
    velocities: np.ndarray | None = None
    measurements: np.ndarray | None = None


def _input_array(given: np.ndarray | None, shape: tuple[int, int], name: str) -> np.ndarray:
    return np.zeros(shape) if given is None else bound_array(given, shape, name)


class _Buffers:
    """The arrays both kernels read and write (see the module docstring)."""

    def __init__(self, setup: KernelSetup, inputs: KernelInputs | None = None) -> None:
        m, k = setup.layout.n_drones, setup.layout.n_subjects
        self.setup = setup
        given = inputs or KernelInputs()
        self.states = _input_array(given.states, (m, STATE_DIM), "states")
        self.velocities = _input_array(given.velocities, (m, 3), "velocities")
        self.measurements = _input_array(given.measurements, (k, 3), "measurements")
        self.fresh = np.ones(k)
        noisy_subjects = k if setup.subject_noise_std_m > 0 else 0
        self.draws = np.zeros(3 * noisy_subjects + 3 * m * len(setup.noisy_fields))
        """Every standard normal draw of a step, in one array (filled by the caller, or from
        the noise source): the subjects' measurement noise (`subject_draws`), then the
        own-state noise (`own_draws`)."""
        self.subject_draws = self.draws[: 3 * noisy_subjects].reshape(noisy_subjects, 3)
        self.own_draws = self.draws[3 * noisy_subjects :].reshape(m, len(setup.noisy_fields), 3)
        self.noise_source: np.random.Generator | None = None
        """The generator `step` and `draw_noise` fill `draws` from (None: the caller does)."""
        self.thetas = np.zeros(m)
        self.theta_dots = np.zeros(m)
        self.left_volume = np.zeros(m)
        self.points = np.zeros((m, 3))
        self.tangents = np.zeros((m, 3))
        self.lookahead = np.zeros((m, 3 * len(LOOKAHEAD_M)))
        self.betas = np.zeros(m)
        self.framing = np.zeros((m, TARGET_SIZE * k))
        self.rails: tuple[VirtualRail, ...] = ()

    def set_noise_source(self, generator: np.random.Generator | None) -> None:
        """Draw every step's noise from `generator` (kept alive here) from now on."""
        self.noise_source = generator

    def draw_noise(self) -> None:
        """One standard normal draw per entry of `draws`, from the noise source, in order (the
        subjects' measurement noise, then drone 0's noisy own-state fields, drone 1's, ...)."""
        if self.noise_source is not None and self.draws.size:
            self.noise_source.standard_normal(out=self.draws)

    def set_live_shots(self, shots: Sequence[ShotFields]) -> None:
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


class PythonStepKernel(_Buffers):
    """The reference: Kalman filter objects, VirtualRail's searches, `observation_rows`."""

    def __init__(self, setup: KernelSetup, inputs: KernelInputs | None = None) -> None:
        super().__init__(setup, inputs)
        self._filters: list[ConstantVelocityKalmanFilter] = []

    def reset_filters(self) -> None:
        """New filters, initialised on `measurements` (with the simulated noise)."""
        self._filters = [self.setup.filter() for _ in range(len(self.measurements))]
        for kf, z in zip(self._filters, self._measured(), strict=True):
            kf.update(z)

    def _measured(self) -> np.ndarray:
        """`measurements` plus `subject_noise_std_m` times `subject_draws` (as numpy's
        Generator.normal(0, std) draws its noise: 0 + std z)."""
        std = self.setup.subject_noise_std_m
        if std > 0:
            return self.measurements + (0.0 + std * self.subject_draws)
        return self.measurements

    def advance(self, dt_s: float | None = None) -> None:
        """A step of `dt_s` seconds (default: the setup's control step): filters predict and
        update on the fresh `measurements`; theta*, its rate (0 for a zero step), the volume
        test."""
        dt = self.setup.control_dt_s if dt_s is None else dt_s
        for kf, z, fresh in zip(self._filters, self._measured(), self.fresh, strict=True):
            kf.predict(dt)
            if fresh:
                kf.update(z)
        previous = self.thetas.copy()
        positions = self.states[:, 0:3]
        self.thetas[:] = [
            rail.closest_theta(p, near=near, window_m=THETA_SEARCH_WINDOW_M)
            for rail, p, near in zip(self.rails, positions, previous.tolist(), strict=True)
        ]
        if dt > 0:
            self.theta_dots[:] = (self.thetas - previous) / dt
        else:
            self.theta_dots[:] = 0.0
        (x0, y0, z0), (x1, y1, z1) = self.setup.volume_min, self.setup.volume_max
        self.left_volume[:] = [
            not (x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1)
            for x, y, z in positions.tolist()
        ]

    def step(self, time_remaining_s: float) -> np.ndarray:
        """A control step: `draw_noise()`, `advance()` by the control step, then
        `rows(time_remaining_s)` (the C kernel makes one call, drawing the noise in it too
        where numpy's sampler links)."""
        self.draw_noise()
        self.advance()
        return self.rows(time_remaining_s)

    def rows(self, time_remaining_s: float) -> np.ndarray:
        """Every drone's float32 observation (M, size) at `thetas`, a new array; fills the
        rail frames."""
        layout = self.setup.layout
        states = self.states
        own = np.concatenate([states[:, 0:3], self.velocities, states[:, 5:10]], axis=1)
        for column, (f, std) in enumerate(self.setup.noisy_fields):
            own[:, 3 * f : 3 * f + 3] += std * self.own_draws[:, column]
        progress = self.thetas.tolist()
        frames = np.array(
            [rail.frame(t, LOOKAHEAD_M) for rail, t in zip(self.rails, progress, strict=True)]
        ).reshape(len(progress), -1)
        self.points[:] = frames[:, 0:3]
        self.tangents[:] = frames[:, 3:6]
        self.lookahead[:] = frames[:, 6:]
        m = layout.n_drones
        others = np.array([np.delete(states[:, 0:3], i, axis=0) for i in range(m)])
        estimates = np.array([kf.state for kf in self._filters]).reshape(-1, 6)
        return observation_rows(
            layout, own, self.rails, progress, self.betas.tolist(), self.framing.tolist(),
            estimates, others.reshape(m, m - 1, 3), time_remaining_s,
        )


_NUMPY_RANDOM = Path(np.__file__).parent / "random" / "lib" / "libnpyrandom.a"
"""numpy's C distributions library, whose standard normal sampler the kernel links where
numpy ships it (its wheels do)."""


@functools.cache
def _library() -> ctypes.CDLL | None:
    sources = {name: (_FOLDER / name).read_text() for name in _SOURCES}
    arguments = ("-O2", *SHARED_LIBRARY_FLAGS)
    library = None
    if _NUMPY_RANDOM.is_file():
        library = compiled_library(
            "step_kernel", sources, "step_kernel.c", (*arguments, "-DCINEMA_NUMPY_RANDOM"),
            libraries=(str(_NUMPY_RANDOM), "-lm"),
        )
    if library is None:
        library = compiled_library(
            "step_kernel", sources, "step_kernel.c", arguments, libraries=("-lm",)
        )
    address, real = ctypes.c_void_p, ctypes.c_double
    return open_library(library, {
        "cinema_reset_filters": (None, [address] * 2),
        "cinema_advance": (None, [address] * 4),
        "cinema_rows": (ctypes.c_int, [address] * 4 + [real]),
        "cinema_step": (ctypes.c_int, [address] * 4 + [real]),
        "cinema_draws_noise": (ctypes.c_int, []),
        "cinema_walkers": (None, [ctypes.c_int64] + [address] * 5),
        "cinema_actions": (ctypes.c_int, [ctypes.c_int64] + [address] * 4),
    })


class NativeStepKernel(_Buffers):
    """`step_kernel.c` bound to the arrays of one env."""

    def __init__(self, library: ctypes.CDLL, setup: KernelSetup,
                 inputs: KernelInputs | None = None) -> None:
        super().__init__(setup, inputs)
        layout = setup.layout
        m, k = layout.n_drones, layout.n_subjects
        s = layout.slices
        self._library = library
        self._draws_in_c = bool(library.cinema_draws_noise())
        """Whether `step` draws the noise in C (numpy's sampler linked in)."""
        template = setup.filter()
        self._step = np.zeros(4)
        self._step_dt: float | None = None
        """The dt whose powers `_step` holds."""
        self._params = np.zeros((m, RAIL_PARAM_SIZE))
        self._rows = np.zeros((m, layout.size), dtype=np.float32)
        self._windows = np.full(m, np.nan)
        """Per drone the quantised theta* its `_params` row was fitted at (NaN: none yet)."""
        self._stale = np.zeros(m)
        arrays = {
            "states": self.states, "velocities": self.velocities,
            "measurements": self.measurements, "fresh": self.fresh,
            "filter_states": np.zeros((k, 6)),
            "filter_covariances": np.zeros((k, 3)), "own_draws": self.own_draws,
            "subject_draws": self.subject_draws,
            "noise": np.array(setup.noisy_fields, dtype=float).reshape(-1, 2),
            "thetas": self.thetas, "theta_dots": self.theta_dots,
            "left_volume": self.left_volume,
            "volume": np.array([*setup.volume_min, *setup.volume_max], dtype=float),
            "constants": np.array([
                template.process_accel_std_m_s2**2, template.measurement_std_m**2,
                template.initial_velocity_std_m_s**2, THETA_SEARCH_WINDOW_M, SAMPLE_SPACING_M,
                WINDOW_QUANTUM_M, setup.subject_noise_std_m,
            ]),
            "step": self._step,
            "betas": self.betas, "params": self._params, "framing": self.framing,
            "ahead": np.array(LOOKAHEAD_M, dtype=float),
            "relative": layout.relative_axis.astype(float), "points": self.points,
            "tangents": self.tangents, "lookahead": self.lookahead, "rows": self._rows,
            "windows": self._windows, "stale": self._stale,
        }
        self._arrays = arrays
        """Every array the C code is given, kept alive with its address."""
        self._buffers = np.array([arrays[name].ctypes.data for name in _BUFFERS], dtype=np.uintp)
        config = {
            "drones": m, "subjects": k, "size": layout.size,
            "subjects_start": s["subjects"].start, "rail_start": s["rail_progress"].start,
            "closest": s["rail_closest"].start, "contour": s["rail_contour_error"].start,
            "params": RAIL_PARAM_SIZE, "framing": TARGET_SIZE * k,
            "others_start": s["others"].start, "ahead": len(LOOKAHEAD_M),
            "noisy": len(setup.noisy_fields), "draws": self.draws.size, "noise_source": 0,
        }
        self._config = np.array([config[name] for name in _CONFIG], dtype=np.int64)
        self._tables = np.zeros((m, 4), dtype=np.int64)
        self._scalars = np.zeros((m, 2))
        self._addresses = tuple(
            a.ctypes.data for a in (self._config, self._buffers, self._tables, self._scalars)
        )
        self._step_call, self._step_arguments = preconverted_call(
            library, "cinema_step", self._addresses
        )

    def set_shots(self, rails: Sequence[VirtualRail], betas: Sequence[float],
                  framing_rows: Sequence[Sequence[float]]) -> None:
        super().set_shots(rails, betas, framing_rows)
        self._windows[:] = np.nan
        for j, rail in enumerate(self.rails):
            self._tables[j] = (*rail.native_tables(), rail.sample_count)
            self._scalars[j] = (rail.knot_spacing, rail.length)

    def reset_filters(self) -> None:
        self._library.cinema_reset_filters(*self._addresses[:2])

    def advance(self, dt_s: float | None = None) -> None:
        self._set_step(dt_s)
        self._library.cinema_advance(*self._addresses)

    def rows(self, time_remaining_s: float) -> np.ndarray:
        return self._rows_after(
            self._library.cinema_rows(*self._addresses, time_remaining_s), time_remaining_s
        )

    def set_noise_source(self, generator: np.random.Generator | None) -> None:
        if generator is self.noise_source:
            return
        super().set_noise_source(generator)
        self._config[_CONFIG.index("noise_source")] = (
            generator.bit_generator.ctypes.bit_generator.value
            if generator is not None and self._draws_in_c else 0
        )

    def step(self, time_remaining_s: float) -> np.ndarray:
        if not self._draws_in_c:
            self.draw_noise()
        self._set_step(None)
        return self._rows_after(
            self._step_call(*self._step_arguments, ctypes.c_double(time_remaining_s)),
            time_remaining_s,
        )

    def _set_step(self, dt_s: float | None) -> None:
        dt = self.setup.control_dt_s if dt_s is None else dt_s
        if dt != self._step_dt:
            self._step[:] = (dt, dt**2, dt**3, dt**4)
            self._step_dt = dt

    def _rows_after(self, stale: int, time_remaining_s: float) -> np.ndarray:
        """The rows, once the drones `cinema_rows` found stale (`stale` of them) have their
        solver windows refitted and the rows made."""
        while stale:
            for j in np.flatnonzero(self._stale).tolist():
                self._params[j] = self.rails[j].solver_parameters(
                    float(self.thetas[j]), RAIL_WINDOW_BEHIND_M, RAIL_WINDOW_AHEAD_M
                )
            self._stale[:] = 0.0
            stale = self._library.cinema_rows(*self._addresses, time_remaining_s)
        return self._rows.copy()


StepKernel = PythonStepKernel | NativeStepKernel


def make_step_kernel(setup: KernelSetup, native: bool = True,
                     inputs: KernelInputs | None = None) -> StepKernel:
    """The C kernel for `setup` where its library builds (and `native`), else the Python one;
    reading `inputs`' arrays in place where given."""
    library = _library() if native else None
    if library is None:
        return PythonStepKernel(setup, inputs)
    return NativeStepKernel(library, setup, inputs)


class ActorReader:
    """Every actor's current position and velocity into the caller's arrays.

    positions, velocities: (K, 3) float64 arrays (m and m/s, world), kept alive and in place by
    the caller. Scripted walkers (`WaypointWalker`) are evaluated by `step_kernel.c` from their
    phase tables in one call (the same operations as `position_at` / `velocity_at`), the other
    motions through their `position` and `velocity`; everything through Python where the
    library does not build or `native` is False.
    """

    def __init__(self, motions: Sequence[ActorMotion], positions: np.ndarray,
                 velocities: np.ndarray, native: bool = True) -> None:
        self._positions = positions
        self._velocities = velocities
        library = _library() if native else None
        self._library = library
        walkers: list[int] = []
        self._walkers: list[WaypointWalker] = []
        self._others: list[tuple[int, ActorMotion]] = []
        for k, motion in enumerate(motions):
            if library is not None and isinstance(motion, WaypointWalker):
                walkers.append(k)
                self._walkers.append(motion)
            else:
                self._others.append((k, motion))
        self._tables = [walker.phase_table() for walker in self._walkers]
        """The walkers' phase tables, kept alive with their addresses."""
        self._table_addresses = np.array([t.ctypes.data for t in self._tables], dtype=np.int64)
        self._rows = np.array(walkers, dtype=np.int64)
        self._times = np.zeros(len(walkers))
        bound_array(positions, (len(motions), 3), "actor positions")
        bound_array(velocities, (len(motions), 3), "actor velocities")
        if library is not None:
            self._walkers_call, self._arguments = preconverted_call(library, "cinema_walkers", (
                len(walkers), self._table_addresses.ctypes.data, self._times.ctypes.data,
                self._rows.ctypes.data, positions.ctypes.data, velocities.ctypes.data,
            ))

    def read(self) -> None:
        """Write every actor's position and velocity at its current time."""
        if self._walkers:
            self._times[:] = [walker.time_s for walker in self._walkers]
            self._walkers_call(*self._arguments)
        for k, motion in self._others:
            self._positions[k] = motion.position
            self._velocities[k] = motion.velocity


class ActionWriter:
    """The team's normalised actions, clipped to [-1, 1] and scaled to physical inputs.

    raw, clipped, inputs: (M, 6) contiguous float64 arrays kept alive and in place by the
    caller: `write` reads `raw` (the actions as given), writes `clipped` and `inputs` =
    `clipped` * `scale` (the model's input scale, `QuadrotorParams.input_scale`), in one C call
    where the library builds (and `native`), else with numpy (the same numbers).
    """

    def __init__(self, scale: np.ndarray, raw: np.ndarray, clipped: np.ndarray,
                 inputs: np.ndarray, native: bool = True) -> None:
        for array, name in ((raw, "raw actions"), (clipped, "clipped actions"),
                            (inputs, "inputs")):
            bound_array(array, (len(raw), 6), name)
        self._scale = np.array(scale, dtype=float)
        self._raw, self._clipped, self._inputs = raw, clipped, inputs
        self._library = _library() if native else None
        if self._library is not None:
            self._actions_call, self._arguments = preconverted_call(
                self._library, "cinema_actions", (
                    len(raw), raw.ctypes.data, self._scale.ctypes.data, clipped.ctypes.data,
                    inputs.ctypes.data,
                ),
            )

    def write(self) -> bool:
        """Clip and scale `raw`; False, writing nothing, where any entry is not finite."""
        if self._library is not None:
            return bool(self._actions_call(*self._arguments))
        raw = self._raw
        # A finite sum means every entry is finite; one that overflows takes the exact test.
        if not (math.isfinite(raw.sum()) or np.isfinite(raw).all()):
            return False
        np.minimum(np.maximum(raw, -1.0, out=self._clipped), 1.0, out=self._clipped)
        np.multiply(self._clipped, self._scale, out=self._inputs)
        return True
