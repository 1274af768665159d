"""Can a shot be filmed? The best framing each drone can reach with every other drone out of view.

Over the take (samples every `step_s`), each drone may stand anywhere on its rail that it can
reach from where it stood at the previous sample (at the model's horizontal speed limit), with
any camera yaw (body yaw is free) and a gimbal pitch inside the model's range. For each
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
drone that blocks: one in the drone's best-framing image, or one whose image it stands in.

Units: s, m, rad, px; world ENU; rails as `cinema_env.rails.VirtualRail`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from cinema_env.camera import (
    BEBOP2_INTRINSICS,
    Intrinsics,
    camera_rotation_from_angles,
    project,
)
from cinema_env.costs import targets_array
from cinema_env.env import make_actor_motion
from cinema_env.model import DEFAULT_PARAMS, QuadrotorParams
from cinema_env.rails import VirtualRail
from cinema_env.scene import FramingChange, FramingTarget, RailChange, Scenario
from cinema_env.visibility import image_visibility_residual

BEHIND_PX = 1.0e4
"""Framing error given to a subject behind the camera (px)."""
_YAW_OFFSETS = np.linspace(-0.7, 0.7, 11)
_PITCH_OFFSETS = np.linspace(-0.45, 0.45, 7)
_DISTANCE_TIE_PX_PER_M = 5.0
"""Score of a metre of distance error beside the framing error, to choose among clear poses."""
_INTRUSION_PX = 2000.0
"""Score per unit of visibility residual h when no pose is clear (px): the least intrusion."""


@dataclass(frozen=True)
class Conflict:
    """Drone `drone` cannot frame its subjects within tolerance between `start_s` and `end_s`
    (s) because `blocker` is in its image ("in_image") or it stands in `blocker`'s image
    ("in_their_image"); `best_error_px` the worst best-clear framing error in that span."""

    drone: str
    blocker: str
    kind: str
    subjects: tuple[str, ...]
    start_s: float
    end_s: float
    best_error_px: float


@dataclass
class DroneFeasibility:
    """One drone over the take: per sample, the best framing error with every other drone out
    of the image (px; inf where no clear pose was found) and without that requirement."""

    name: str
    clear_error_px: list[float] = field(default_factory=list)
    free_error_px: list[float] = field(default_factory=list)
    theta_m: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        clear = np.array(self.clear_error_px)
        finite = clear[np.isfinite(clear)]
        return {
            "clear_error_px_median": float(np.median(clear)) if clear.size else math.nan,
            "clear_error_px_max": float(np.max(clear)) if clear.size else math.nan,
            "clear_fraction": float(finite.size / clear.size) if clear.size else math.nan,
            "free_error_px_median": float(np.median(self.free_error_px))
            if self.free_error_px else math.nan,
        }


@dataclass
class FeasibilityReport:
    """The whole check: sample times (s), per-drone results and the conflicts found."""

    scenario: str
    tolerance_px: float
    times_s: list[float]
    drones: list[DroneFeasibility]
    conflicts: list[Conflict]

    @property
    def feasible(self) -> bool:
        return not self.conflicts

    def as_dict(self) -> dict[str, object]:
        """Plain JSON values; no clear pose (inf) becomes None."""
        return _finite_or_none({
            "scenario": self.scenario,
            "feasible": self.feasible,
            "tolerance_px": self.tolerance_px,
            "times_s": self.times_s,
            "drones": {d.name: {**d.summary(), "clear_error_px": d.clear_error_px,
                                "theta_m": d.theta_m} for d in self.drones},
            "conflicts": [dataclasses.asdict(c) for c in self.conflicts],
        })


def _finite_or_none(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_none(v) for v in value]
    return value


@lru_cache(maxsize=32)
def _pose_scorer(n_subjects: int, n_others: int, intrinsics: Intrinsics,
                 radius_m: float) -> ca.Function:
    """CasADi Function of one pose: (yaw, pitch, position (3), subjects (3K), targets
    (TARGET_SIZE K), others (5J: position, camera yaw, camera pitch)) -> (framing error px,
    distance error m, h of each other drone in this image (J), h of this drone in theirs (J))."""
    yaw, pitch = ca.SX.sym("yaw"), ca.SX.sym("pitch")
    position = ca.SX.sym("position", 3)
    subjects = ca.SX.sym("subjects", 3, n_subjects)
    targets = ca.SX.sym("targets", 5, n_subjects)
    others = ca.SX.sym("others", 5, n_others)
    rotation = camera_rotation_from_angles(yaw, pitch)
    weighted, weights, distance = 0, 0, 0
    for k in range(n_subjects):
        pixel, depth = project(rotation, position, subjects[:, k], intrinsics)
        error = ca.if_else(depth > 0, ca.norm_2(pixel - targets[0:2, k]), BEHIND_PX)
        weighted += targets[3, k] * error
        weights += targets[3, k]
        distance += targets[4, k] * ca.fabs(
            ca.norm_2(subjects[:, k] - position) - targets[2, k]
        )
    mine = [image_visibility_residual(rotation, position, others[0:3, j], intrinsics, radius_m)
            for j in range(n_others)]
    theirs = [
        image_visibility_residual(
            camera_rotation_from_angles(others[3, j], others[4, j]), others[0:3, j], position,
            intrinsics, radius_m,
        )
        for j in range(n_others)
    ]
    return ca.Function(
        "pose_scores", [yaw, pitch, position, ca.vec(subjects), ca.vec(targets), ca.vec(others)],
        [weighted / ca.fmax(weights, 1e-12), distance, ca.vertcat(*mine, ca.SX(0, 1)),
         ca.vertcat(*theirs, ca.SX(0, 1))],
    )


def aim(position: np.ndarray, subject: np.ndarray, pixel: tuple[float, float],
        intrinsics: Intrinsics) -> tuple[float, float]:
    """Camera yaw and pitch (rad, pitch positive down, unclipped) that put `subject` (world,
    m) on `pixel` from `position`: the pixel's ray has elevation -(sin p + m_y cos p)/|m| and
    azimuth atan2(-m_x, cos p - m_y sin p) in the level camera frame."""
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
    """Every pose drone i may take at one sample, with its scores."""

    theta: np.ndarray
    positions: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    framing_px: np.ndarray
    distance_m: np.ndarray


class _ShotTimeline:
    """Each drone's rail and framing targets at a time, following the scenario's events."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.rails = [VirtualRail(np.asarray(d.shot.rail_points)) for d in scenario.drones]
        self.framing = [d.shot.framing for d in scenario.drones]
        self._events = sorted(
            (e for e in scenario.events if isinstance(e, RailChange | FramingChange)),
            key=lambda e: e.time_s,
        )

    def advance(self, time_s: float) -> None:
        while self._events and self._events[0].time_s <= time_s + 1e-9:
            event = self._events.pop(0)
            if isinstance(event, RailChange):
                self.rails[event.drone] = VirtualRail(np.asarray(event.rail_points))
            else:
                self.framing[event.drone] = event.framing


def check_feasibility(
    scenario: Scenario, *, step_s: float = 0.5, tolerance_px: float = 10.0, seed: int = 0,
    rail_step_m: float = 0.25, rounds: int = 4, intrinsics: Intrinsics = BEBOP2_INTRINSICS,
    params: QuadrotorParams = DEFAULT_PARAMS,
) -> FeasibilityReport:
    """The feasibility report of `scenario` (random actors drawn with `seed`, as the env's
    reset does for that seed's first actor draw)."""
    if step_s <= 0 or tolerance_px <= 0 or rail_step_m <= 0:
        raise ValueError("step_s, tolerance_px and rail_step_m must be > 0")
    names = [d.name for d in scenario.drones]
    n_drones, n_subjects = len(names), len(scenario.actors)
    rng = np.random.default_rng(seed)
    actor_seeds = rng.integers(0, 2**31 - 1, size=n_subjects).tolist()
    motions = [make_actor_motion(spec, scenario, s)
               for spec, s in zip(scenario.actors, actor_seeds, strict=True)]
    timeline = _ShotTimeline(scenario)
    thetas = [rail.closest_theta(np.asarray(d.start_position))
              for rail, d in zip(timeline.rails, scenario.drones, strict=True)]
    scorer = _pose_scorer(n_subjects, n_drones - 1, intrinsics, params.bounding_radius_m)
    reach = params.max_horizontal_speed_m_s * step_s
    results = [DroneFeasibility(name) for name in names]
    raw: list[tuple[float, int, int, str, float]] = []
    times = []
    time_s = 0.0
    while time_s + step_s <= scenario.duration_s + 1e-9:
        for motion in motions:
            motion.step(step_s)
        time_s += step_s
        timeline.advance(time_s)
        times.append(round(time_s, 6))
        subjects = np.array([m.position for m in motions]).reshape(-1, 3).T
        candidates = [
            _candidates(scorer, timeline.rails[i], timeline.framing[i], thetas[i], reach,
                        rail_step_m, subjects, n_drones - 1, intrinsics, params)
            for i in range(n_drones)
        ]
        desired = [int(np.argmin(c.framing_px + _DISTANCE_TIE_PX_PER_M * c.distance_m))
                   for c in candidates]
        choice = list(desired)
        targets = [targets_array(timeline.framing[i], n_subjects) for i in range(n_drones)]
        for _ in range(rounds):
            for i in range(n_drones):
                choice[i] = _choose(scorer, candidates, choice, desired, i, subjects,
                                    targets[i], tolerance_px)
        clear_error = []
        for i in range(n_drones):
            mine, theirs = _visibility(scorer, candidates, choice, i, subjects, targets[i])
            k = choice[i]
            clear = not (np.any(mine[:, k] > 0) or np.any(theirs[:, k] > 0))
            clear_error.append(float(candidates[i].framing_px[k]) if clear else math.inf)
        for i in range(n_drones):
            c = candidates[i]
            thetas[i] = float(c.theta[choice[i]])
            result = results[i]
            result.clear_error_px.append(clear_error[i])
            result.free_error_px.append(float(np.min(c.framing_px)))
            result.theta_m.append(thetas[i])
            if clear_error[i] > tolerance_px and _framed(timeline.framing[i]):
                blocker, kind = _blocker(scorer, candidates, choice, i, subjects,
                                         targets_array(timeline.framing[i], n_subjects))
                framed = tuple(scenario.actors[t.subject].name for t in timeline.framing[i]
                               if t.image_weight > 0)
                raw.append((time_s, names[i], names[blocker], kind, framed, clear_error[i]))
    conflicts = _merge(raw, step_s)
    return FeasibilityReport(scenario.name, tolerance_px, times, results, conflicts)


def _choose(scorer: ca.Function, candidates: list[_Candidates], choice: list[int],
            desired: list[int], drone: int, subjects: np.ndarray, targets: np.ndarray,
            tolerance_px: float) -> int:
    """The drone's pose given the others': the best one clear of the others' current poses
    that also keeps out of their best-framing images, if it frames within tolerance; else the
    best clear one; else the one that intrudes least (framing as the tie-break)."""
    c = candidates[drone]
    score = c.framing_px + _DISTANCE_TIE_PX_PER_M * c.distance_m
    mine, theirs = _visibility(scorer, candidates, choice, drone, subjects, targets)
    clear = ~np.any(mine > 0, axis=0) & ~np.any(theirs > 0, axis=0)
    _, theirs_desired = _visibility(scorer, candidates, desired, drone, subjects, targets)
    polite = clear & ~np.any(theirs_desired > 0, axis=0) & (c.framing_px <= tolerance_px)
    for allowed in (polite, clear):
        if np.any(allowed):
            return int(np.flatnonzero(allowed)[np.argmin(score[allowed])])
    return int(np.argmin(score + _INTRUSION_PX * (mine.sum(axis=0) + theirs.sum(axis=0))))


def _framed(framing: tuple[FramingTarget, ...]) -> bool:
    return any(t.image_weight > 0 for t in framing)


def _candidates(
    scorer: ca.Function, rail: VirtualRail, framing: tuple[FramingTarget, ...], theta: float,
    reach_m: float, rail_step_m: float, subjects: np.ndarray, n_others: int,
    intrinsics: Intrinsics, params: QuadrotorParams,
) -> _Candidates:
    """The poses a drone can take: rail positions within reach, each with its aimed camera and
    the grid of offsets around it."""
    lo, hi = max(0.0, theta - reach_m), min(rail.length, theta + reach_m)
    grid = np.unique(np.clip(np.append(np.arange(lo, hi + 1e-9, rail_step_m), theta), lo, hi))
    positions = np.array([rail.point(t) for t in grid]).reshape(-1, 3)
    n_subjects = subjects.shape[1]
    targets = targets_array(framing, n_subjects)
    framed = [t for t in framing if t.image_weight > 0]
    pitch_lo, pitch_hi = params.gimbal_pitch_range_rad
    rows = []
    for index, position in enumerate(positions):
        aims = [aim(position, subjects[:, t.subject], t.pixel, intrinsics) for t in framed]
        if len(framed) > 1:
            centroid = np.mean([subjects[:, t.subject] for t in framed], axis=0)
            pixel = tuple(np.mean([t.pixel for t in framed], axis=0))
            aims.append(aim(position, centroid, pixel, intrinsics))
        if not aims:
            aims = [(0.0, 0.0)]
        for yaw0, pitch0 in aims:
            for d_yaw in _YAW_OFFSETS:
                for d_pitch in _PITCH_OFFSETS:
                    pitch = float(np.clip(pitch0 + d_pitch, pitch_lo, pitch_hi))
                    rows.append((index, yaw0 + d_yaw, pitch))
    index, yaw, pitch = (np.array(column) for column in zip(*rows, strict=True))
    n = len(index)
    framing_px, distance_m, _, _ = (
        np.array(v) for v in scorer.map(n)(
            yaw, pitch, positions[index].T, np.tile(subjects.T.reshape(-1, 1), n),
            np.tile(targets.T.reshape(-1, 1), n), np.zeros((5 * n_others, n)),
        )
    )
    if not framed:
        framing_px = np.zeros(n)
    return _Candidates(grid[index], positions[index], yaw, pitch, framing_px.ravel(),
                       distance_m.ravel())


def _others_rows(candidates: list[_Candidates], choice: list[int], drone: int) -> np.ndarray:
    """(5 (M-1),) the other drones' chosen poses: position, camera yaw, camera pitch."""
    rows = []
    for j, c in enumerate(candidates):
        if j != drone:
            k = choice[j]
            rows += [*c.positions[k], c.yaw[k], c.pitch[k]]
    return np.array(rows, float)


def _visibility(scorer: ca.Function, candidates: list[_Candidates], choice: list[int],
                drone: int, subjects: np.ndarray, targets: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """h of each other drone in each candidate's image, and of each candidate in theirs:
    two (M-1, n) arrays."""
    c = candidates[drone]
    n = len(c.yaw)
    others = np.tile(_others_rows(candidates, choice, drone).reshape(-1, 1), n)
    _, _, mine, theirs = scorer.map(n)(
        c.yaw, c.pitch, c.positions.T, np.tile(subjects.T.reshape(-1, 1), n),
        np.tile(targets.T.reshape(-1, 1), n), others,
    )
    return np.array(mine).reshape(-1, n), np.array(theirs).reshape(-1, n)


def _blocker(scorer: ca.Function, candidates: list[_Candidates], choice: list[int],
             drone: int, subjects: np.ndarray, targets: np.ndarray) -> tuple[int, str]:
    """The other drone (index) most in the way of `drone`'s best-framing pose, and how."""
    c = candidates[drone]
    best = int(np.argmin(c.framing_px))
    mine, theirs = _visibility(scorer, candidates, choice, drone, subjects, targets)
    others = [j for j in range(len(candidates)) if j != drone]
    row_mine, row_theirs = mine[:, best], theirs[:, best]
    if row_mine.size and max(row_mine.max(), row_theirs.max()) > 0:
        if row_mine.max() >= row_theirs.max():
            return others[int(np.argmax(row_mine))], "in_image"
        return others[int(np.argmax(row_theirs))], "in_their_image"
    clear_counts = np.sum(mine > 0, axis=1) + np.sum(theirs > 0, axis=1)
    return (others[int(np.argmax(clear_counts))] if others else drone), "in_image"


def _merge(raw: list[tuple[float, str, str, str, tuple[str, ...], float]], step_s: float
           ) -> list[Conflict]:
    """Consecutive samples with the same drone, blocker, kind and subjects as one conflict."""
    conflicts: list[Conflict] = []
    spans: dict[tuple[str, str, str, tuple[str, ...]], list[float]] = {}
    for time_s, drone, blocker, kind, subjects, error in sorted(raw, key=lambda r: r[0]):
        key = (drone, blocker, kind, subjects)
        span = spans.get(key)
        if span is not None and time_s - span[1] <= step_s + 1e-9:
            span[1], span[2] = time_s, max(span[2], error)
            continue
        if span is not None:
            conflicts.append(Conflict(*key, span[0], span[1], span[2]))
        spans[key] = [time_s, time_s, error]
    conflicts += [Conflict(*key, *span) for key, span in spans.items()]
    return sorted(conflicts, key=lambda c: (c.start_s, c.drone))
