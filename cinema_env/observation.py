"""The per-drone observation: one documented float32 layout shared by sim and hardware.

Everything a policy may know arrives here: the drone's own state, each
subject's Kalman estimate, the rail near the drone (including its fixed-size solver
representation, so a live rail edit reaches every policy), the framing targets and the other
drones' positions. Frames: world ENU, metres, seconds, radians; "rel" means minus the drone's
own position (still world axes); pixels as in `cinema_env.camera`.

Layout for K subjects and M drones (size = 34 + RAIL_PARAM_SIZE + 17K + 6(M-1)):

    position (3) | velocity (3) | attitude: roll, pitch, yaw (3) | gimbal: pitch, yaw (2)
    subjects (K x 6): estimated position rel, estimated velocity
    rail_progress theta* (1) | rail_length L (1) | rail_closest rel (3) | rail_tangent (3)
    rail_lookahead rel at theta* + LOOKAHEAD_M (3 x 3) | beta (1) | time_remaining_s (1)
    rail_contour_error (1) | rail_params (RAIL_PARAM_SIZE)
    framing (K x 5): [u px, v px, distance m, image weight, distance weight] per subject
    others (M-1 x 3): other drones' positions rel, in drone-index order skipping self
    subject_image (K x 6): [u px, v px, u error px, v error px, depth m, distance error m]
    rail_errors (3): lag, contour along the rail's horizontal normal, contour vertical (m)
    other_bearings (M-1 x 3): unit vectors to the other drones in the optical frame
        (the last three: `cinema_env.learner_features`, the reward's own functions on what
        the drone knows, through its camera at the live zoom)
    zoom (1): the camera's zoom factor (`cinema_env.zoom`; 1 = widest), only for a drone
    whose shot zooms (`ObservationLayout.zoom`; size one more)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import gymnasium
import numpy as np

from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.costs import TARGET_SIZE
from cinema_env.learner_features import (
    BEARING_FEATURES,
    RAIL_FEATURES,
    SUBJECT_FEATURES,
    learner_features,
)
from cinema_env.model import STATE_DIM
from cinema_env.rails import RAIL_PARAM_SIZE, VirtualRail
from cinema_env.symbolic import dual, is_symbolic

LOOKAHEAD_M = (1.0, 2.0, 4.0)
"""Distances ahead of theta* (m) at which the rail is sampled for the observation."""
RAIL_WINDOW_BEHIND_M = 1.0
RAIL_WINDOW_AHEAD_M = 5.0
"""Window of rail (m around theta*) packed into `rail_params`; a horizon must stay inside."""
THETA_SEARCH_WINDOW_M = 1.5
"""theta* is searched within this distance (m) of its previous value, so that a rail passing
near itself does not make the progress jump (the env and the hardware runner alike)."""
OBSERVATION_BOUND = 1.0e4
"""Every entry lies within +-this (m, m/s, rad, px, weights); finite so that checkers and
learners get a proper Box. Values are never clipped: a set far beyond 10 km is not supported."""


def agent_name(index: int) -> str:
    """The agent name of drone `index`: ``drone_<index>``."""
    return f"drone_{index}"


def agent_names(n_drones: int) -> list[str]:
    """`drone_0 … drone_{n-1}`."""
    return [agent_name(i) for i in range(n_drones)]


def agent_index(agent: str) -> int:
    """Drone index of an agent name ``drone_<i>``."""
    prefix, _, number = agent.rpartition("_")
    if prefix != "drone" or not number.isdigit():
        raise ValueError(f"agent names are 'drone_<index>', got {agent!r}")
    return int(number)


@dataclass(frozen=True)
class ObservationLayout:
    """Named slices of the observation vector for `n_subjects` subjects and `n_drones` drones;
    with `zoom`, a zooming drone's (its zoom factor last)."""

    n_subjects: int
    n_drones: int
    zoom: bool = False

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
            ("subject_image", (k, SUBJECT_FEATURES)),
            ("rail_errors", (RAIL_FEATURES,)),
            ("other_bearings", (m - 1, BEARING_FEATURES)),
        ) + ((("zoom", (1,)),) if self.zoom else ())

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

    @functools.cached_property
    def relative_axis(self) -> np.ndarray:
        """(size,) ints: for each entry that holds a world position's axis made relative to
        the drone ("rel" fields: subjects' positions, rail_closest, rail_lookahead, others),
        that axis (0, 1, 2); -1 for every other entry."""
        axis = np.full(self.size, -1)
        s = self.slices
        relative = {
            "subjects": 6, "rail_closest": 3, "rail_lookahead": 3, "others": 3,
        }
        for name, stride in relative.items():
            start, stop = s[name].start, s[name].stop
            for a in range(3):
                axis[start + a : stop : stride] = a
        return axis

    @functools.cached_property
    def relative_columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The entries of `relative_axis` 0, 1 and 2, as three index arrays."""
        axis = self.relative_axis
        return tuple(np.flatnonzero(axis == a) for a in range(3))  # type: ignore[return-value]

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


def framing_row(targets: np.ndarray) -> list[float]:
    """A drone's framing targets (TARGET_SIZE, K) as the observation's framing field holds
    them: subject by subject."""
    return targets.T.ravel().tolist()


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
    zoom: float = 1.0
    """The camera's zoom factor (1 = widest, `cinema_env.zoom`)."""


def build_observation(
    layout: ObservationLayout,
    drone: DroneView,
    subject_estimates: np.ndarray,
    other_positions: np.ndarray,
    time_remaining_s: float,
    out: np.ndarray | None = None,
    intrinsics: Intrinsics = BEBOP2_INTRINSICS,
) -> np.ndarray:
    """Fill one drone's float32 observation (layout.size,).

    `subject_estimates` (K, 6) Kalman position and velocity per subject (world);
    `other_positions` (M-1, 3) other drones' positions (world); `intrinsics` the camera's
    widest lens (the view's zoom applies).
    """
    others = np.asarray(other_positions, dtype=float).reshape(1, -1, 3)
    row = build_observations(layout, [drone], subject_estimates, others, time_remaining_s,
                             intrinsics)[0]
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
    intrinsics: Intrinsics = BEBOP2_INTRINSICS,
) -> np.ndarray:
    """Every drone's float32 observation at once, (N, layout.size) for N views.

    `subject_estimates` (K, 6) Kalman position and velocity per subject (world);
    `other_positions` (N, M-1, 3): for each view, the other drones' positions (world);
    `intrinsics` the cameras' widest lens (each view's zoom applies).
    """
    own = np.array(
        [np.concatenate([d.position, d.velocity, d.attitude, d.gimbal]) for d in drones],
        dtype=float,
    ).reshape(len(drones), -1)
    return observation_rows(
        layout, own, [d.rail for d in drones], [d.rail_progress for d in drones],
        [d.beta for d in drones], [framing_row(d.targets) for d in drones],
        subject_estimates,
        other_positions, time_remaining_s, [d.zoom for d in drones], intrinsics,
    )


def observation_rows(
    layout: ObservationLayout,
    own: np.ndarray,
    rails: Sequence[VirtualRail],
    rail_progress: Sequence[float],
    betas: Sequence[float],
    framing_rows: Sequence[Sequence[float]],
    subject_estimates: np.ndarray,
    other_positions: np.ndarray,
    time_remaining_s: float,
    zooms: Sequence[float],
    intrinsics: Intrinsics,
) -> np.ndarray:
    """`build_observations` from arrays: (N, layout.size) float32 for N drones, `drone_row`
    of each.

    `own` (N, 11): position, velocity, attitude, gimbal of each drone (world; the layout's
    leading fields, in its order);
    per drone its rail, theta* (m), beta and framing field (TARGET_SIZE K,): its
    (TARGET_SIZE, K) targets subject by subject;
    `subject_estimates` (K, 6) and `other_positions` (N, M-1, 3) as in `build_observations`;
    per drone its zoom factor, through `intrinsics` (the widest lens's).
    """
    estimates = np.asarray(subject_estimates, dtype=float).ravel().tolist()
    others = np.asarray(other_positions, dtype=float).reshape(len(rails), -1).tolist()
    rows = [
        drone_row(
            layout, own_row, estimates, theta, rail.length, rail.frame(theta, LOOKAHEAD_M),
            beta, time_remaining_s,
            rail.solver_parameters(theta, RAIL_WINDOW_BEHIND_M, RAIL_WINDOW_AHEAD_M).tolist(),
            framing, other, zoom, intrinsics,
        )
        for own_row, rail, theta, beta, framing, other, zoom in zip(
            np.asarray(own, dtype=float).tolist(), rails, rail_progress, betas, framing_rows,
            others, zooms, strict=True,
        )
    ]
    return np.array(rows, dtype=float).reshape(len(rails), layout.size).astype(np.float32)


def drone_row(
    layout: ObservationLayout, own: Sequence[Any], subject_estimates: Sequence[Any],
    theta: Any, length: Any, frame: Sequence[Any], beta: Any, time_remaining_s: Any,
    rail_params: Sequence[Any], framing: Sequence[Any], other_positions: Sequence[Any],
    zoom: Any, intrinsics: Intrinsics,
) -> list[Any]:
    """One drone's observation entries (layout.size), on Python floats or CasADi symbols.

    own (11): position, velocity, attitude, gimbal (world, noise included); subject_estimates
    (6K): each subject's estimated position and velocity (world); theta (m) and length (m) of
    its rail; frame (6 + 3 len(LOOKAHEAD_M)): `VirtualRail.frame` at theta with LOOKAHEAD_M;
    beta; time_remaining_s (s); rail_params (RAIL_PARAM_SIZE); framing (TARGET_SIZE K): the
    framing field; other_positions (3 (M-1)): the other drones' positions (world); zoom the
    camera's zoom factor, through `intrinsics` (the widest lens's). The "rel" entries are made
    relative to the drone's position (a zero position is subtracted as +0), the contour error
    is the norm of the relative closest point, and the last fields are `learner_features`.
    """
    row = [
        *own, *subject_estimates, theta, length, *frame, beta, time_remaining_s, 0.0,
        *rail_params, *framing, *other_positions,
        *_features(own, subject_estimates, framing, frame, other_positions, zoom, intrinsics),
    ]
    shift = [own[axis] + 0.0 for axis in range(3)]
    for k, axis in enumerate(layout.relative_axis.tolist()):
        if axis >= 0:
            row[k] = row[k] - shift[axis]
    c = layout.slices["rail_closest"].start
    squared = (row[c] * row[c] + row[c + 2] * row[c + 2]) + row[c + 1] * row[c + 1]
    row[layout.slices["rail_contour_error"].start] = (
        ca.sqrt(squared) if is_symbolic(squared) else math.sqrt(squared)
    )
    return row


def _features(own: Sequence[Any], subject_estimates: Sequence[Any], framing: Sequence[Any],
              frame: Sequence[Any], other_positions: Sequence[Any], zoom: Any,
              intrinsics: Intrinsics) -> list[Any]:
    """`learner_features` of `drone_row`'s arguments, flattened in the layout's order (each
    subject's, the rail's, each other drone's), on Python floats or CasADi symbols."""
    k, j = len(subject_estimates) // 6, len(other_positions) // 3
    if is_symbolic(zoom, *own, *subject_estimates, *framing, *frame, *other_positions):
        def columns(values: Sequence[Any], rows: int, stride: int, count: int) -> ca.SX:
            return ca.horzcat(ca.SX(rows, 0), *(
                ca.vertcat(*values[c * stride : c * stride + rows]) for c in range(count)))

        parts = learner_features(
            ca.vertcat(*own), columns(subject_estimates, 3, 6, k),
            columns(framing, TARGET_SIZE, TARGET_SIZE, k), ca.vertcat(*frame[0:3]),
            ca.vertcat(*frame[3:6]), columns(other_positions, 3, 3, j), zoom, intrinsics,
        )
        return [part[r, c] for part in parts for c in range(part.shape[1])
                for r in range(part.shape[0])]
    parts = learner_features(
        np.array(own, dtype=float), np.array(subject_estimates, dtype=float).reshape(k, 6)[:, :3].T,
        np.array(framing, dtype=float).reshape(k, TARGET_SIZE).T, np.array(frame[0:3], dtype=float),
        np.array(frame[3:6], dtype=float), np.array(other_positions, dtype=float).reshape(j, 3).T,
        float(zoom), intrinsics,
    )
    sizes = (SUBJECT_FEATURES, RAIL_FEATURES, BEARING_FEATURES)
    return [float(v) for part, rows in zip(parts, sizes, strict=True)
            for v in np.asarray(part, dtype=float).reshape(rows, -1).T.ravel()]


@dataclass(frozen=True)
class OwnNoise:
    """Which own-state fields carry sensor noise: 0 position, 1 velocity, 2 attitude, in the
    order of their draws."""

    fields: tuple[int, ...]


@dual(outputs=("observations",))
def team_rows(
    states: ca.SX, velocities: ca.SX, own_draws: ca.SX, noise_stds: ca.SX, filter_states: ca.SX,
    thetas: ca.SX, lengths: ca.SX, points: ca.SX, tangents: ca.SX, lookahead: ca.SX,
    betas: ca.SX, time_remaining: ca.SX, rail_params: ca.SX, framing: ca.SX, zooms: ca.SX,
    layout: ObservationLayout, noise: OwnNoise, intrinsics: Intrinsics,
) -> ca.SX:
    """Every drone's observation (size, M), `drone_row` of each with its own-state noise.

    states (10, M) model-layout states and velocities (3, M) (world); own_draws (3 F, M) the
    standard normal draws of the F = len(noise.fields) noisy fields, noise_stds (F,) their
    stds; filter_states (6 K,) the subjects' estimates; thetas, lengths, betas (M,);
    points, tangents (3, M) and lookahead (3 len(LOOKAHEAD_M), M) the rail frames at theta*;
    time_remaining (1,) s; rail_params (RAIL_PARAM_SIZE, M); framing (TARGET_SIZE K, M);
    zooms (M,) the zoom factors of the cameras, whose widest lens is `intrinsics`.
    """
    n = states.shape[1]
    estimates = [filter_states[k] for k in range(filter_states.shape[0])]
    columns = []
    for j in range(n):
        x = states[:, j]
        own = [x[0], x[1], x[2], *(velocities[c, j] for c in range(3)),
               x[5], x[6], x[7], x[8], x[9]]
        for column, field in enumerate(noise.fields):
            for c in range(3):
                own[3 * field + c] = own[3 * field + c] + noise_stds[column] * own_draws[
                    3 * column + c, j]
        frame = [*(points[c, j] for c in range(3)), *(tangents[c, j] for c in range(3)),
                 *(lookahead[c, j] for c in range(lookahead.shape[0]))]
        others = [states[c, i] for i in range(n) if i != j for c in range(3)]
        columns.append(ca.vertcat(*drone_row(
            layout, own, estimates, thetas[j], lengths[j], frame, betas[j], time_remaining[0],
            [rail_params[c, j] for c in range(rail_params.shape[0])],
            [framing[c, j] for c in range(framing.shape[0])], others, zooms[j], intrinsics,
        )))
    return ca.horzcat(*columns)
