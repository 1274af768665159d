"""Occlusion in `cinema check`: how much of the take a drone must lose its subject's sight line.

Per drone and framed subject, `SightTrack` collects, at each sample of the check, which rail
positions (a theta grid, m along the rail) see the subject past every obstacle
(`cinema_env.occlusion.sight_blocked`, the exact test of the metric
`subject_unoccluded_fraction`), a position outside the distance tolerance counting as not
seeing. `hidden` then finds, by dynamic programming over the grid (Viterbi), a path along the
rail that moves at most `speed_m_s` times the time between samples (from the drone's start)
and sees the subject at the most samples, and returns at which samples that best path is
hidden: no planner flying within the speed limit sees it more often (up to the grid and the
sampling). A rail change (an event) lets the path restart anywhere on the new rail.
Units: s, m; world ENU.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cinema_env.costs import targets_array
from cinema_env.occlusion import sight_blocked
from cinema_env.rails import VirtualRail
from cinema_env.scene import FramingTarget


def seeing_positions(obstacles: np.ndarray, rail: VirtualRail, grid: np.ndarray,
                     framing: tuple[FramingTarget, ...], subjects: np.ndarray,
                     distance_tolerance_m: float) -> dict[int, np.ndarray]:
    """Per framed subject index: (len(grid),) bool, True where the rail position at theta
    `grid` (m) sees the subject (subjects (3, K) world, m) past the obstacle rows and its
    distance error is within `distance_tolerance_m` of the smallest on the grid."""
    places = np.array([rail.point(t) for t in grid]).reshape(-1, 3)
    targets = targets_array(framing, subjects.shape[1])
    ranges = np.linalg.norm(places[:, :, None] - subjects[None, :, :], axis=1)
    errors = np.abs(ranges - targets[2]) @ targets[4]
    allowed = errors <= np.min(errors) + distance_tolerance_m
    return {
        t.subject: np.array([bool(ok) and not sight_blocked(p, subjects[:, t.subject], obstacles)
                             for p, ok in zip(places, allowed, strict=True)])
        for t in framing if t.image_weight > 0
    }


@dataclass
class SightTrack:
    """One drone's samples: time (s), theta grid (m), whether the path may restart anywhere
    (rail change), and per framed subject the seeing positions."""

    start_theta_m: float
    speed_m_s: float
    samples: list[tuple[float, np.ndarray, bool, dict[int, np.ndarray]]] = field(
        default_factory=list)

    def add(self, time_s: float, grid: np.ndarray, restart: bool,
            seeing: dict[int, np.ndarray]) -> None:
        self.samples.append((time_s, np.asarray(grid, float), restart, seeing))

    def hidden(self, subject: int) -> list[bool]:
        """At each sample that frames `subject`: whether the best path (module docstring) is
        hidden from it there."""
        time_prev, grid_prev = 0.0, np.array([self.start_theta_m])
        score = np.zeros(1)
        pointers: list[np.ndarray] = []
        flags: list[np.ndarray] = []
        restart = False
        for time_s, grid, moved, seeing in self.samples:
            restart = restart or moved
            if subject not in seeing:
                continue
            reach = self.speed_m_s * (time_s - time_prev) + 1e-9
            allowed = np.abs(grid[:, None] - grid_prev[None, :]) <= reach
            if restart:
                allowed[:] = True
            candidates = np.where(allowed, score[None, :], -np.inf)
            if not np.isfinite(candidates).any():  # no grid point within reach: anywhere
                candidates[:] = score[None, :]
            pointer = np.argmax(candidates, axis=1)
            score = candidates[np.arange(len(grid)), pointer] + seeing[subject]
            pointers.append(pointer)
            flags.append(seeing[subject])
            time_prev, grid_prev, restart = time_s, grid, False
        if not flags:
            return []
        index = int(np.argmax(score))
        hidden = []
        for pointer, seen in zip(reversed(pointers), reversed(flags), strict=True):
            hidden.append(not seen[index])
            index = int(pointer[index])
        return hidden[::-1]
