"""The per-drone observation: one documented float32 layout shared by sim and hardware.

Everything a policy may know arrives here (ARCHITECTURE.md): the drone's own state, each
subject's Kalman estimate, the rail near the drone (including its fixed-size solver
representation, so a live rail edit reaches every policy), the framing targets and the other
drones' positions. Frames: world ENU, metres, seconds, radians; "rel" means minus the drone's
own position (still world axes); pixels as in `cinema_env.camera`.

Layout for K subjects and M drones (size = 31 + RAIL_PARAM_SIZE + 11K + 3(M-1)):

    position (3) | velocity (3) | attitude: roll, pitch, yaw (3) | gimbal: pitch, yaw (2)
    subjects (K x 6): estimated position rel, estimated velocity
    rail_progress theta* (1) | rail_length L (1) | rail_closest rel (3) | rail_tangent (3)
    rail_lookahead rel at theta* + LOOKAHEAD_M (3 x 3) | beta (1) | time_remaining_s (1)
    rail_contour_error (1) | rail_params (RAIL_PARAM_SIZE)
    framing (K x 5): [u px, v px, distance m, image weight, distance weight] per subject
    others (M-1 x 3): other drones' positions rel, in drone-index order skipping self
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium
import numpy as np

from cinema_env.costs import TARGET_SIZE
from cinema_env.model import STATE_DIM
from cinema_env.rails import RAIL_PARAM_SIZE, VirtualRail

LOOKAHEAD_M = (1.0, 2.0, 4.0)
"""Distances ahead of theta* (m) at which the rail is sampled for the observation."""
RAIL_WINDOW_BEHIND_M = 1.0
RAIL_WINDOW_AHEAD_M = 5.0
"""Window of rail (m around theta*) packed into `rail_params`; a horizon must stay inside."""
OBSERVATION_BOUND = 1.0e4
"""Every entry lies within +-this (m, m/s, rad, px, weights); finite so that checkers and
learners get a proper Box. Values are never clipped: a set far beyond 10 km is not supported."""


@dataclass(frozen=True)
class ObservationLayout:
    """Named slices of the observation vector for `n_subjects` subjects and `n_drones` drones."""

    n_subjects: int
    n_drones: int

    @property
    def fields(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """(name, shape) of every field, in order."""
        k, m = self.n_subjects, self.n_drones
        return (
            ("position", (3,)),
            ("velocity", (3,)),
            ("attitude", (3,)),
            ("gimbal", (2,)),
            ("subjects", (k, 6)),
            ("rail_progress", (1,)),
            ("rail_length", (1,)),
            ("rail_closest", (3,)),
            ("rail_tangent", (3,)),
            ("rail_lookahead", (len(LOOKAHEAD_M), 3)),
            ("beta", (1,)),
            ("time_remaining_s", (1,)),
            ("rail_contour_error", (1,)),
            ("rail_params", (RAIL_PARAM_SIZE,)),
            ("framing", (k, TARGET_SIZE)),
            ("others", (m - 1, 3)),
        )

    @functools.cached_property
    def slices(self) -> dict[str, slice]:
        """Field name -> slice into the flat vector."""
        result, start = {}, 0
        for name, shape in self.fields:
            size = int(np.prod(shape))
            result[name] = slice(start, start + size)
            start += size
        return result

    @functools.cached_property
    def size(self) -> int:
        """Length of the flat observation vector."""
        return sum(int(np.prod(shape)) for _, shape in self.fields)

    def space(self) -> gymnasium.spaces.Box:
        """The float32 observation space, bounded by +-OBSERVATION_BOUND in every entry."""
        return gymnasium.spaces.Box(
            -OBSERVATION_BOUND, OBSERVATION_BOUND, shape=(self.size,), dtype=np.float32
        )

    def split(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        """Each field of one observation, reshaped to its documented shape (float64 views)."""
        obs = np.asarray(observation, dtype=float)
        slices = self.slices
        return {name: obs[slices[name]].reshape(shape) for name, shape in self.fields}


def model_state(fields: dict[str, np.ndarray]) -> np.ndarray:
    """The model's state x (10,) from split observation fields (vz is not part of it)."""
    x = np.empty(STATE_DIM)
    x[0:3] = fields["position"]
    x[3:5] = fields["velocity"][:2]
    x[5:8] = fields["attitude"]
    x[8:10] = fields["gimbal"]
    return x


@dataclass
class DroneView:
    """What one drone's observation is built from (all world ENU, SI units)."""

    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray
    gimbal: np.ndarray
    rail: VirtualRail
    rail_progress: float
    beta: float
    targets: np.ndarray
    """(TARGET_SIZE, K) framing targets, `cinema_env.costs.targets_array`."""


def build_observation(
    layout: ObservationLayout,
    drone: DroneView,
    subject_estimates: np.ndarray,
    other_positions: np.ndarray,
    time_remaining_s: float,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Fill one drone's float32 observation (layout.size,).

    `subject_estimates` (K, 6) Kalman position and velocity per subject (world);
    `other_positions` (M-1, 3) other drones' positions (world).
    """
    others = np.asarray(other_positions, dtype=float).reshape(1, -1, 3)
    row = build_observations(layout, [drone], subject_estimates, others, time_remaining_s)[0]
    if out is None:
        return row
    out[:] = row
    return out


def build_observations(
    layout: ObservationLayout,
    drones: Sequence[DroneView],
    subject_estimates: np.ndarray,
    other_positions: np.ndarray,
    time_remaining_s: float,
) -> np.ndarray:
    """Every drone's float32 observation at once, (N, layout.size) for N views.

    `subject_estimates` (K, 6) Kalman position and velocity per subject (world);
    `other_positions` (N, M-1, 3): for each view, the other drones' positions (world).
    """
    n = len(drones)
    s = layout.slices
    obs = np.empty((n, layout.size))
    p = np.array([d.position for d in drones], dtype=float).reshape(n, 3)
    obs[:, s["position"]] = p
    obs[:, s["velocity"]] = [d.velocity for d in drones]
    obs[:, s["attitude"]] = [d.attitude for d in drones]
    obs[:, s["gimbal"]] = [d.gimbal for d in drones]
    subjects = np.repeat(np.asarray(subject_estimates, dtype=float)[None], n, axis=0)
    subjects[:, :, 0:3] -= p[:, None, :]
    obs[:, s["subjects"]] = subjects.reshape(n, -1)
    frames = np.array(
        [d.rail.frame(d.rail_progress, LOOKAHEAD_M) for d in drones], dtype=float
    ).reshape(n, -1, 3)
    closest = frames[:, 0] - p
    obs[:, s["rail_progress"]] = [[d.rail_progress] for d in drones]
    obs[:, s["rail_length"]] = [[d.rail.length] for d in drones]
    obs[:, s["rail_closest"]] = closest
    obs[:, s["rail_tangent"]] = frames[:, 1]
    obs[:, s["rail_lookahead"]] = (frames[:, 2:] - p[:, None, :]).reshape(n, -1)
    obs[:, s["beta"]] = [[d.beta] for d in drones]
    obs[:, s["time_remaining_s"]] = time_remaining_s
    obs[:, s["rail_contour_error"]] = np.sqrt(np.einsum("ij,ij->i", closest, closest))[:, None]
    obs[:, s["rail_params"]] = [
        d.rail.solver_parameters(d.rail_progress, RAIL_WINDOW_BEHIND_M, RAIL_WINDOW_AHEAD_M)
        for d in drones
    ]
    obs[:, s["framing"]] = [d.targets.T.ravel() for d in drones]
    obs[:, s["others"]] = (np.asarray(other_positions, dtype=float) - p[:, None, :]).reshape(n, -1)
    return obs.astype(np.float32)
