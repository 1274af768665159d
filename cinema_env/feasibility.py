"""Can a shot be filmed? The best framing each drone can reach with every other drone out of view.

Over the take (samples every `step_s`), each drone may stand anywhere on its rail that it can
reach from where it stood at the previous sample (at the model's horizontal speed limit) and
whose distance error is within `distance_tolerance_m` of the smallest it can reach there
(default: any; the planner's distance term holds a drone near its requested distance, so a
clear pose that needs a drone, or the drone in its way, metres further off its distance is
one the planner may not take: a finite tolerance asks whether the shot stays clear with the
drones held near their distances), with
any camera yaw (body yaw is free) and a gimbal pitch inside the model's range, and a zooming
drone (`cinema_env.zoom`) any of `_ZOOM_LEVELS` zoom factors over its range (a fixed lens
stays at 1; the zoom rate is not modelled: a zoom crosses its range in a second or two). For
each
candidate pose the framing error (px, the mean over the drone's framed subjects, weighted by
their image weights) and the mutual visibility are scored with the cost module's own formulas
(`cinema_env.visibility.image_visibility_residual`, margin included): a pose is **clear** when
no other drone reaches into its image and it reaches into no other drone's image.

The search, per sample: every drone starts at its best-framing pose; then, for a few rounds,
each drone in turn takes its best clear pose given the others' current poses (ties broken by
the distance error), preferring one that also keeps out of the others' best-framing images
while framing within tolerance (so a drone that can step aside cheaply does), and, when it has
no clear pose, the one that intrudes least, which walks it out of the conflict over the
following samples. Candidate poses per rail position: the yaw and pitch that put
the subjects on their target pixels (closed form, pitch clipped to the gimbal's range) and a
grid of yaw and pitch offsets around it. A feasible report is a certificate (a joint clear
assignment was found at every sample); a conflict means this search found none, and names the
drone that blocks (one in the drone's best-framing image, or one whose image it stands in), or
says that the framing request cannot be met from the rail even with no other drone.

Occlusion (`cinema_env.feasibility_sight`): per drone and framed subject, the samples at which
even the best path along the rail within the speed limit (from the drone's start, sight lines
tested exactly, positions within the distance tolerance of the smallest distance error) has an
obstacle between the camera and the subject. No planner flying within the speed limit sees it
more often, so a shot in which a drone's framed subject is hidden so in more than
`max_hidden_fraction` of the samples that frame it (default `MAX_HIDDEN_FRACTION`, the 90 %
unoccluded target) is reported as not filmable.

Units: s, m, rad, px; world ENU; rails as `cinema_env.rails.VirtualRail`. The report's types
are in `cinema_env.feasibility_report`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from cinema_env.actors import make_actor_motion
from cinema_env.camera import (
    BEBOP2_INTRINSICS,
    Intrinsics,
    camera_rotation_from_angles,
    project,
)
from cinema_env.costs import TARGET_SIZE, targets_array
from cinema_env.feasibility_report import (
    Conflict,
    DroneFeasibility,
    FeasibilityReport,
    merge_conflicts,
)
from cinema_env.feasibility_sight import SightTrack, seeing_positions
from cinema_env.model import DEFAULT_PARAMS, QuadrotorParams
from cinema_env.obstacles import obstacle_rows
from cinema_env.rails import VirtualRail
from cinema_env.scene import FramingChange, FramingTarget, RailChange, Scenario
from cinema_env.subject_rails import SubjectRailTracker
from cinema_env.symbolic import array_buffer, native
from cinema_env.visibility import image_visibility_residual
from cinema_env.zoom import ZoomSpec

BEHIND_PX = 1.0e4
"""Framing error given to a subject behind the camera (px)."""
_YAW_OFFSETS = np.linspace(-0.7, 0.7, 11)
_PITCH_OFFSETS = np.linspace(-0.45, 0.45, 7)
_DISTANCE_TIE_PX_PER_M = 5.0
"""Score of a metre of distance error beside the framing error, to choose among clear poses."""
_ZOOM_LEVELS = 7
"""Zoom factors sampled over a zooming drone's range (those within reach are candidates)."""
_INTRUSION_PX = 2000.0
"""Score per unit of visibility residual h when no pose is clear (px): the least intrusion."""
MAX_HIDDEN_FRACTION = 0.1
"""Default share of a framed subject's samples in which it may be hidden on the best path."""


class _Batched:
    """A CasADi Function of one pose evaluated on many, in chunks of `chunk` columns through
    the buffer API (no per-call conversions); inputs and outputs as (rows, n) arrays."""

    def __init__(self, function: ca.Function, chunk: int = 1024) -> None:
        self.chunk = chunk
        self.rows_in = [function.nnz_in(i) for i in range(function.n_in())]
        self.rows_out = [function.nnz_out(i) for i in range(function.n_out())]
        self.inputs, self.outputs, self._buffer, self._trigger = array_buffer(
            native(function).map(chunk)
        )

    def __call__(self, *columns: np.ndarray) -> list[np.ndarray]:
        columns = tuple(np.atleast_1d(np.asarray(c, float)) for c in columns)
        n = max(c.shape[-1] for c in columns)
        results = [np.empty((rows, n)) for rows in self.rows_out]
        for start in range(0, n, self.chunk):
            stop = min(n, start + self.chunk)
            for array, rows, values in zip(self.inputs, self.rows_in, columns, strict=True):
                block = np.zeros((rows, self.chunk))
                block[:, : stop - start] = np.broadcast_to(
                    np.reshape(values, (rows, -1)), (rows, n)
                )[:, start:stop]
                array[:] = block.ravel(order="F")
            self._trigger()
            for result, array, rows in zip(results, self.outputs, self.rows_out, strict=True):
                result[:, start:stop] = array.reshape((rows, self.chunk), order="F")[
                    :, : stop - start
                ]
        return results


@lru_cache(maxsize=16)
def _framing_scorer(n_subjects: int, intrinsics: Intrinsics) -> _Batched:
    """Per pose (yaw, pitch, position (3), subjects (3K), targets (TARGET_SIZE K), zoom
    factor): the framing error (px, image-weighted mean over the framed subjects; `BEHIND_PX`
    for one behind the camera) and the distance error (m, distance-weighted sum)."""
    yaw, pitch, zoom = ca.SX.sym("yaw"), ca.SX.sym("pitch"), ca.SX.sym("zoom")
    position = ca.SX.sym("position", 3)
    subjects = ca.SX.sym("subjects", 3, n_subjects)
    targets = ca.SX.sym("targets", TARGET_SIZE, n_subjects)
    rotation = camera_rotation_from_angles(yaw, pitch)
    live = intrinsics.at_zoom(zoom)
    weighted, weights, distance = ca.SX(0), ca.SX(0), ca.SX(0)
    for k in range(n_subjects):
        pixel, depth = project(rotation, position, subjects[:, k], live)
        error = ca.if_else(depth > 0, ca.norm_2(pixel - targets[0:2, k]), BEHIND_PX)
        weighted += targets[3, k] * error
        weights += targets[3, k]
        distance += targets[4, k] * ca.fabs(
            ca.norm_2(subjects[:, k] - position) - targets[2, k]
        )
    return _Batched(ca.Function(
        f"framing_scores_{n_subjects}",
        [yaw, pitch, position, ca.vec(subjects), ca.vec(targets), zoom],
        [weighted / ca.fmax(weights, 1e-12), distance],
    ))


@lru_cache(maxsize=16)
def _visibility_scorer(intrinsics: Intrinsics, radius_m: float) -> _Batched:
    """Per (camera yaw, camera pitch, camera position (3), other position (3), camera zoom
    factor): the visibility residual h of the other drone in that camera's image
    (`image_visibility_residual`)."""
    yaw, pitch, zoom = ca.SX.sym("yaw"), ca.SX.sym("pitch"), ca.SX.sym("zoom")
    camera, other = ca.SX.sym("camera", 3), ca.SX.sym("other", 3)
    h = image_visibility_residual(
        camera_rotation_from_angles(yaw, pitch), camera, other, intrinsics.at_zoom(zoom),
        radius_m,
    )
    return _Batched(ca.Function("visibility_scores", [yaw, pitch, camera, other, zoom], [h]))


def aim(position: np.ndarray, subject: np.ndarray, pixel: tuple[float, float],
        intrinsics: Intrinsics) -> tuple[float, float]:
    """Camera yaw and pitch (rad, pitch positive down, unclipped) that put `subject` (world,
    m) on `pixel` from `position`: the pixel's ray has elevation -(sin p + m_y cos p)/|m| and
    azimuth atan2(-m_x, cos p - m_y sin p) in the level camera frame. Exact while the pitch
    stays within +-90 degrees (the gimbal's range lies inside)."""
    m_x = (pixel[0] - intrinsics.cx) / intrinsics.fx
    m_y = (pixel[1] - intrinsics.cy) / intrinsics.fy
    norm = math.sqrt(1 + m_x**2 + m_y**2)
    ray = np.asarray(subject, float) - np.asarray(position, float)
    direction = ray / max(np.linalg.norm(ray), 1e-9)
    sine = float(np.clip(-direction[2] * norm / math.sqrt(1 + m_y**2), -1.0, 1.0))
    pitch = math.asin(sine) - math.atan(m_y)
    azimuth = math.atan2(-m_x, math.cos(pitch) - m_y * math.sin(pitch))
    return math.atan2(direction[1], direction[0]) - azimuth, pitch


@dataclass
class _Candidates:
    """Every pose a drone may take at one sample: rail positions (P, 3) and, per pose, its
    theta (m), row into the positions, camera yaw and pitch (rad), framing error (px),
    distance error (m) and zoom factor."""

    theta: np.ndarray
    rows: np.ndarray
    positions: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    framing_px: np.ndarray
    distance_m: np.ndarray
    zoom: np.ndarray

    def near_distance(self, tolerance_m: float) -> _Candidates:
        """The poses whose distance error is within `tolerance_m` (m) of the smallest one."""
        keep = self.distance_m <= np.min(self.distance_m) + tolerance_m
        if np.all(keep):
            return self
        return _Candidates(self.theta[keep], self.rows[keep], self.positions, self.yaw[keep],
                           self.pitch[keep], self.framing_px[keep], self.distance_m[keep],
                           self.zoom[keep])

    @property
    def score(self) -> np.ndarray:
        """What the search minimises among allowed poses: framing plus the distance tie-break."""
        return self.framing_px + _DISTANCE_TIE_PX_PER_M * self.distance_m


class _ShotTimeline:
    """Each drone's rail and framing targets at a time, following the scenario's events; a
    subject-relative rail placed at its subject's true position and velocity
    (`cinema_env.subject_rails`, as the env places it at the subject's estimate)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.rails = [VirtualRail(np.asarray(d.shot.rail_points)) for d in scenario.drones]
        self._subject_rails = SubjectRailTracker([d.shot.subject_rail for d in scenario.drones])
        self.framing = [d.shot.framing for d in scenario.drones]
        self._events = sorted(
            (e for e in scenario.events if isinstance(e, RailChange | FramingChange)),
            key=lambda e: e.time_s,
        )

    def advance(self, time_s: float, dt_s: float, subjects: np.ndarray,
                velocities: np.ndarray) -> list[int]:
        """Move to `time_s` (s), `dt_s` (s) after the last call, with the subjects' positions
        and velocities (K, 3) (world); the drones whose rail moved."""
        moved = []
        while self._events and self._events[0].time_s <= time_s + 1e-9:
            event = self._events.pop(0)
            if isinstance(event, RailChange):
                self.rails[event.drone] = VirtualRail(np.asarray(event.rail_points))
                self._subject_rails.release(event.drone)
                moved.append(event.drone)
            else:
                self.framing[event.drone] = event.framing
        states = np.concatenate([subjects, velocities], axis=1)
        for placed in self._subject_rails.rails(time_s, states, dt_s):
            self.rails[placed.drone] = VirtualRail(placed.points)
            moved.append(placed.drone)
        return moved


def check_feasibility(
    scenario: Scenario, *, step_s: float = 0.5, tolerance_px: float = 10.0, seed: int = 0,
    rail_step_m: float = 0.25, rounds: int = 4, intrinsics: Intrinsics = BEBOP2_INTRINSICS,
    params: QuadrotorParams = DEFAULT_PARAMS,
    distance_tolerance_m: float = math.inf, max_hidden_fraction: float = MAX_HIDDEN_FRACTION,
) -> FeasibilityReport:
    """The feasibility report of `scenario` (random actors drawn with `seed`, as the env's
    reset does for that seed)."""
    if step_s <= 0 or tolerance_px <= 0 or rail_step_m <= 0 or not distance_tolerance_m > 0:
        raise ValueError("step_s, tolerance_px, rail_step_m and distance_tolerance_m must be > 0")
    if not 0 <= max_hidden_fraction <= 1:
        raise ValueError(f"max_hidden_fraction must be in [0, 1], got {max_hidden_fraction!r}")
    obstacles = obstacle_rows(scenario.obstacles)
    names = [d.name for d in scenario.drones]
    n_drones, n_subjects = len(names), len(scenario.actors)
    rng = np.random.default_rng(seed)
    actor_seeds = rng.integers(0, 2**31 - 1, size=n_subjects).tolist()
    motions = [make_actor_motion(spec, scenario, s)
               for spec, s in zip(scenario.actors, actor_seeds, strict=True)]
    timeline = _ShotTimeline(scenario)
    positions = [np.asarray(d.start_position, dtype=float) for d in scenario.drones]
    timeline.advance(0.0, 0.0, np.array([m.position for m in motions]).reshape(-1, 3),
                     np.array([m.velocity for m in motions]).reshape(-1, 3))
    thetas = [rail.closest_theta(p) for rail, p in zip(timeline.rails, positions, strict=True)]
    sights = [SightTrack(theta, params.max_horizontal_speed_m_s) for theta in thetas]
    framing_scorer = _framing_scorer(n_subjects, intrinsics)
    search = _Search(_visibility_scorer(intrinsics, params.bounding_radius_m), tolerance_px)
    reach = params.max_horizontal_speed_m_s * step_s
    results = [DroneFeasibility(name) for name in names]
    raw: list[tuple[float, str, str, str, tuple[str, ...], float]] = []
    times = []
    time_s = 0.0
    while time_s + step_s <= scenario.duration_s + 1e-9:
        for motion in motions:
            motion.step(step_s)
        time_s += step_s
        subjects = np.array([m.position for m in motions]).reshape(-1, 3).T
        velocities = np.array([m.velocity for m in motions]).reshape(-1, 3)
        moved = timeline.advance(time_s, step_s, subjects.T, velocities)
        for i in moved:
            thetas[i] = timeline.rails[i].closest_theta(positions[i])
        times.append(round(time_s, 6))
        candidates = [
            _candidates(framing_scorer, timeline.rails[i], timeline.framing[i], thetas[i], reach,
                        rail_step_m, subjects, intrinsics, params,
                        _zoom_levels(scenario.drones[i].zoom)).near_distance(distance_tolerance_m)
            for i in range(n_drones)
        ]
        choice = search.solve(candidates, rounds)
        for i, c in enumerate(candidates):
            k = choice[i]
            mine, theirs = search.visibility(candidates, choice, i)
            clear = not (np.any(mine[:, k] > 0) or np.any(theirs[:, k] > 0))
            error = float(c.framing_px[k]) if clear else math.inf
            thetas[i] = float(c.theta[k])
            results[i].zoom.append(float(c.zoom[k]))
            positions[i] = timeline.rails[i].point(thetas[i])
            results[i].clear_error_px.append(error)
            results[i].free_error_px.append(float(np.min(c.framing_px)))
            results[i].theta_m.append(thetas[i])
            framed = tuple(scenario.actors[t.subject].name for t in timeline.framing[i]
                           if t.image_weight > 0)
            if obstacles.shape[0]:
                grid = np.append(np.arange(0.0, timeline.rails[i].length, rail_step_m),
                                 timeline.rails[i].length)
                restart = i in moved and scenario.drones[i].shot.subject_rail is None
                sights[i].add(time_s, grid, restart, seeing_positions(
                    obstacles, timeline.rails[i], grid, timeline.framing[i], subjects,
                    distance_tolerance_m))
            if error > tolerance_px and framed:
                if results[i].free_error_px[-1] > tolerance_px:
                    blocker, kind = "", "unreachable"
                else:
                    index, kind = search.blocker(candidates, choice, i)
                    blocker = names[index]
                raw.append((time_s, names[i], blocker, kind, framed, error))
    hidden_raw: list[tuple[float, str, str, str, tuple[str, ...], float]] = []
    for i, track in enumerate(sights):
        framed_times = {k: [t for t, _, _, seeing in track.samples if k in seeing]
                        for k in range(n_subjects)}
        for k, sample_times in framed_times.items():
            flags = track.hidden(k) if sample_times else []
            if flags:
                results[i].hidden[scenario.actors[k].name] = flags
            hidden_raw += [(t, names[i], "", "hidden", (scenario.actors[k].name,), math.inf)
                           for t, flag in zip(sample_times, flags, strict=True) if flag]
    conflicts = merge_conflicts(raw, step_s)
    return FeasibilityReport(scenario.name, tolerance_px, times, results, conflicts,
                             merge_conflicts(hidden_raw, step_s), max_hidden_fraction)


def _zoom_levels(spec: ZoomSpec | None) -> np.ndarray:
    """The zoom factors a drone may take: 1 for a fixed lens, `_ZOOM_LEVELS` over a zooming
    drone's range."""
    if spec is None:
        return np.array([1.0])
    return np.linspace(spec.min_factor, spec.max_factor, _ZOOM_LEVELS)


def _candidates(
    scorer: _Batched, rail: VirtualRail, framing: tuple[FramingTarget, ...], theta: float,
    reach_m: float, rail_step_m: float, subjects: np.ndarray, intrinsics: Intrinsics,
    params: QuadrotorParams, zoom_levels: np.ndarray,
) -> _Candidates:
    """The poses a drone can take: rail positions within reach, at each zoom level, each with
    its aimed camera and the grid of offsets around it."""
    lo, hi = max(0.0, theta - reach_m), min(rail.length, theta + reach_m)
    grid = np.unique(np.clip(np.append(np.arange(lo, hi + 1e-9, rail_step_m), theta), lo, hi))
    positions = np.array([rail.point(t) for t in grid]).reshape(-1, 3)
    targets = targets_array(framing, subjects.shape[1])
    framed = [t for t in framing if t.image_weight > 0]
    pitch_lo, pitch_hi = params.gimbal_pitch_range_rad
    offsets_yaw, offsets_pitch = np.meshgrid(_YAW_OFFSETS, _PITCH_OFFSETS)
    index, yaw, pitch, zoom = [], [], [], []
    for level in zoom_levels:
        live = intrinsics.at_zoom(float(level))
        for row, position in enumerate(positions):
            aims = [aim(position, subjects[:, t.subject], t.pixel, live) for t in framed]
            if len(framed) > 1:
                centroid = np.mean([subjects[:, t.subject] for t in framed], axis=0)
                pixel = tuple(np.mean([t.pixel for t in framed], axis=0))
                aims.append(aim(position, centroid, pixel, live))
            for yaw0, pitch0 in aims or [(0.0, 0.0)]:
                index.append(np.full(offsets_yaw.size, row))
                yaw.append(yaw0 + offsets_yaw.ravel())
                pitch.append(np.clip(pitch0 + offsets_pitch.ravel(), pitch_lo, pitch_hi))
                zoom.append(np.full(offsets_yaw.size, level))
    rows = np.concatenate(index)
    yaws, pitches, zooms = np.concatenate(yaw), np.concatenate(pitch), np.concatenate(zoom)
    framing_px, distance_m = scorer(
        yaws, pitches, positions[rows].T, subjects.T.reshape(-1, 1), targets.T.reshape(-1, 1),
        zooms,
    )
    if not framed:
        framing_px = np.zeros_like(framing_px)
    return _Candidates(grid[rows], rows, positions, yaws, pitches, framing_px.ravel(),
                       distance_m.ravel(), zooms)


class _Search:
    """The per-sample search of the module docstring over every drone's candidates."""

    def __init__(self, scorer: _Batched, tolerance_px: float) -> None:
        self.scorer = scorer
        self.tolerance_px = tolerance_px

    def solve(self, candidates: list[_Candidates], rounds: int) -> list[int]:
        """Each drone's chosen candidate after `rounds` rounds."""
        desired = [int(np.argmin(c.score)) for c in candidates]
        choice = list(desired)
        for _ in range(rounds):
            for i in range(len(candidates)):
                choice[i] = self._choose(candidates, choice, desired, i)
        return choice

    def visibility(self, candidates: list[_Candidates], choice: list[int], drone: int
                   ) -> tuple[np.ndarray, np.ndarray]:
        """h of each other drone (at its chosen pose) in each candidate's image, and of each
        candidate in theirs: two (M-1, n) arrays."""
        c = candidates[drone]
        others = [(candidates[j], choice[j]) for j in range(len(candidates)) if j != drone]
        n = len(c.yaw)
        mine, theirs = np.zeros((len(others), n)), np.zeros((len(others), n))
        for row, (other, k) in enumerate(others):
            position = other.positions[other.rows[k]].reshape(3, 1)
            (mine[row],) = self.scorer(c.yaw, c.pitch, c.positions[c.rows].T, position, c.zoom)
            (per_place,) = self.scorer(other.yaw[k], other.pitch[k], position, c.positions.T,
                                       other.zoom[k])
            theirs[row] = per_place.ravel()[c.rows]
        return mine, theirs

    def _choose(self, candidates: list[_Candidates], choice: list[int], desired: list[int],
                drone: int) -> int:
        """The best pose clear of the others' current poses that also keeps out of their
        best-framing images, if it frames within tolerance; else the best clear one; else the
        one that intrudes least (framing as the tie-break)."""
        c = candidates[drone]
        mine, theirs = self.visibility(candidates, choice, drone)
        clear = ~np.any(mine > 0, axis=0) & ~np.any(theirs > 0, axis=0)
        _, theirs_desired = self.visibility(candidates, desired, drone)
        polite = (clear & ~np.any(theirs_desired > 0, axis=0)
                  & (c.framing_px <= self.tolerance_px))
        for allowed in (polite, clear):
            if np.any(allowed):
                return int(np.flatnonzero(allowed)[np.argmin(c.score[allowed])])
        intrusion = mine.sum(axis=0) + theirs.sum(axis=0)
        return int(np.argmin(c.score + _INTRUSION_PX * intrusion))

    def blocker(self, candidates: list[_Candidates], choice: list[int], drone: int
                ) -> tuple[int, str]:
        """The other drone (index) most in the way of `drone`'s best-framing pose, and how
        ("in_image": in its image; "in_their_image": it stands in the other's image)."""
        c = candidates[drone]
        best = int(np.argmin(c.framing_px))
        mine, theirs = self.visibility(candidates, choice, drone)
        others = [j for j in range(len(candidates)) if j != drone]
        if not others:
            return drone, "in_image"
        if mine[:, best].max() >= theirs[:, best].max():
            return others[int(np.argmax(mine[:, best]))], "in_image"
        return others[int(np.argmax(theirs[:, best]))], "in_their_image"


__all__ = [
    "BEHIND_PX", "MAX_HIDDEN_FRACTION", "Conflict", "DroneFeasibility", "FeasibilityReport",
    "aim", "check_feasibility",
]
