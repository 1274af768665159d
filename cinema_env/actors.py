"""Actor motion scripts (seeded): scripted waypoint walks and random walks.

Frames and units: world ENU, metres, seconds. An actor's position is its body centre (the point
the cameras frame), at the waypoints' z or at `height_m` above the ground for 2-D input; its
velocity is horizontal for the random walker and along the path for the waypoint walker.

Both walkers follow the `ActorMotion` protocol: ``reset(seed)`` restarts the motion at time 0,
``step(dt_s)`` advances it, and the ``position`` / ``velocity`` properties give the current
world position and velocity, shape (3,). `WaypointWalker` is a pure function of time as well
(`WaypointWalker.position_at`). `make_actor_motion` builds an actor's motion from its
scenario description. The subjects' Kalman filter is `cinema_env.kalman`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cinema_env.scene import ActorSpec, RandomMotion, Scenario, primitive_obstacles

DEFAULT_ACTOR_HEIGHT_M = 0.9
"""Height of the body centre of a standing adult (m), used for 2-D waypoints and random walks."""
RANDOM_WALK_CLEARANCE_M = 0.1
"""A random walker keeps this far (m) beyond its body radius from every obstacle."""


class ActorMotion(Protocol):
    """A subject's motion: restartable, advanced in steps, with world position/velocity (3,)."""

    def reset(self, seed: int | None = None) -> None:
        """Restart at time 0; `seed` reseeds a random motion (ignored by scripted ones)."""
        ...

    def step(self, dt_s: float) -> None:
        """Advance the motion by `dt_s` seconds."""
        ...

    @property
    def position(self) -> np.ndarray:
        """Current body-centre position (3,), world ENU, m."""
        ...

    @property
    def velocity(self) -> np.ndarray:
        """Current velocity (3,), world ENU, m/s."""
        ...


@dataclass(frozen=True)
class _Phase:
    """A piece of motion with constant acceleration along a straight line (or a pause)."""

    start_time_s: float
    start_point: np.ndarray
    """(3,) world position at the phase's start, m."""
    direction: np.ndarray
    """(3,) unit vector of travel (zero during a pause)."""
    start_speed_m_s: float
    accel_m_s2: float

    def distance(self, tau: float) -> float:
        return self.start_speed_m_s * tau + 0.5 * self.accel_m_s2 * tau * tau

    def speed(self, tau: float) -> float:
        return self.start_speed_m_s + self.accel_m_s2 * tau


def _per_item(name: str, value: float | Sequence[float], count: int) -> np.ndarray:
    """`value` broadcast to `count` items: a scalar or a 1-sequence repeats, else lengths match."""
    array = np.atleast_1d(np.asarray(value, dtype=float))
    if array.ndim != 1 or array.size not in (1, count):
        raise ValueError(f"{name} must be a number or a sequence of {count}, got {value!r}")
    return np.broadcast_to(array, (count,)).copy()


class WaypointWalker:
    """A scripted walk through waypoints with per-leg speeds, pauses and bounded acceleration.

    The actor starts at rest on the first waypoint. At `start_time_s` it waits ``pauses_s[0]``,
    then walks leg 0 (waypoint 0 to 1) at up to ``speeds_m_s[0]``, waits ``pauses_s[1]`` at
    waypoint 1, and so on. It stops (speed 0) at every waypoint where it pauses, at the first
    waypoint and at the last one; through the other waypoints it walks without stopping,
    turning on the spot at a speed of at most ``min(v_in, v_out) (1 + cos α) / 2`` for a turn
    by α (full speed straight on, half speed at a right angle, a stop to walk back). Along the
    path the speed changes with ``|dv/dt| = max_accel_m_s2`` (trapezoidal profile,
    time-optimal under these caps), so the speed is continuous; only the direction jumps at a
    corner passed at speed. With ``loop=True`` a
    closing leg (last waypoint back to the first, ``speeds_m_s[-1]``) makes the path periodic,
    and the actor stops at the first waypoint on every lap; without it the actor stays on the
    last waypoint once there.

    Parameters:
        waypoints: (n, 3) world positions of the body centre (m), or (n, 2) ground points whose
            z becomes `height_m`.
        speeds_m_s: cruise speed, one for all legs or one per leg (n - 1 legs, n with `loop`).
        pauses_s: waiting time at each waypoint, one for all or one per waypoint (s).
        loop: walk the closed polygon forever.
        start_time_s: the actor stands on the first waypoint until this time (s).
        max_accel_m_s2: bound on the along-path acceleration (m/s^2).
        height_m: body-centre height for 2-D waypoints (m).
    """

    def __init__(
        self,
        waypoints: np.ndarray | Sequence[Sequence[float]],
        speeds_m_s: float | Sequence[float] = 1.0,
        pauses_s: float | Sequence[float] = 0.0,
        loop: bool = False,
        start_time_s: float = 0.0,
        max_accel_m_s2: float = 1.0,
        height_m: float = DEFAULT_ACTOR_HEIGHT_M,
    ) -> None:
        points = np.asarray(waypoints, dtype=float)
        if points.ndim != 2 or points.shape[1] not in (2, 3) or points.shape[0] < 1:
            raise ValueError(f"waypoints must have shape (n, 2) or (n, 3), got {points.shape}")
        if points.shape[1] == 2:
            points = np.column_stack([points, np.full(len(points), height_m)])
        if not max_accel_m_s2 > 0:
            raise ValueError(f"max_accel_m_s2 must be positive, got {max_accel_m_s2}")
        n = len(points)
        n_legs = n if loop and n > 1 else n - 1
        speeds = _per_item("speeds_m_s", speeds_m_s, max(n_legs, 1))[:n_legs]
        pauses = _per_item("pauses_s", pauses_s, n)
        if np.any(speeds <= 0):
            raise ValueError(f"speeds_m_s must be positive, got {speeds_m_s!r}")
        if np.any(pauses < 0):
            raise ValueError(f"pauses_s must be non-negative, got {pauses_s!r}")
        ends = [points[(i + 1) % n] for i in range(n_legs)]
        lengths = np.array([np.linalg.norm(ends[i] - points[i]) for i in range(n_legs)])
        if np.any(lengths <= 0):
            raise ValueError("waypoints must not repeat: a leg has zero length")
        self.waypoints = points
        """(n, 3) world positions the actor walks through, m."""
        self.loop = loop and n > 1
        self.start_time_s = float(start_time_s)
        self.max_accel_m_s2 = float(max_accel_m_s2)
        self._phases, self.arrival_times_s, self.period_s = self._plan(
            points, speeds, pauses, lengths
        )
        self._phase_starts = [p.start_time_s for p in self._phases]
        self._t = 0.0
        self._current: tuple[float, _Phase, float] | None = None
        """(time, phase, time in phase) of the last `position` / `velocity` read."""

    def _plan(
        self, points: np.ndarray, speeds: np.ndarray, pauses: np.ndarray, lengths: np.ndarray
    ) -> tuple[list[_Phase], np.ndarray, float]:
        """Phases of one pass (one lap with `loop`), arrival time at each waypoint, duration."""
        n, n_legs, accel = len(points), len(lengths), self.max_accel_m_s2
        # Speed at the end of each leg: zero where the actor stops, else capped by both legs'
        # speeds scaled by the turn, and by what acceleration allows from the previous and to
        # the next stop.
        stops = [pauses[(i + 1) % n] > 0 or i == n_legs - 1 for i in range(n_legs)]
        directions = [(points[(i + 1) % n] - points[i]) / lengths[i] for i in range(n_legs)]
        boundary = np.zeros(n_legs + 1)
        for i in range(n_legs):
            if stops[i]:
                continue
            turn = (1.0 + float(directions[i] @ directions[i + 1])) / 2
            cap = turn * min(speeds[i], speeds[i + 1])
            boundary[i + 1] = min(cap, math.sqrt(boundary[i] ** 2 + 2 * accel * lengths[i]))
        for i in range(n_legs - 1, 0, -1):
            reach = math.sqrt(boundary[i + 1] ** 2 + 2 * accel * lengths[i])
            boundary[i] = min(boundary[i], reach)
        phases: list[_Phase] = []
        arrivals = np.zeros(n)
        t = self.start_time_s
        for i in range(n_legs):
            arrivals[i] = t
            if pauses[i] > 0:
                phases.append(_Phase(t, points[i], np.zeros(3), 0.0, 0.0))
                t += pauses[i]
            t = self._plan_leg(
                phases, t, points[i], directions[i], lengths[i], speeds[i],
                boundary[i], boundary[i + 1],
            )
        if not self.loop:
            arrivals[n - 1] = t
            phases.append(_Phase(t, points[n - 1], np.zeros(3), 0.0, 0.0))
        return phases, arrivals, t - self.start_time_s

    def _plan_leg(
        self, phases: list[_Phase], t: float, start: np.ndarray, direction: np.ndarray,
        length: float, cruise: float, v_in: float, v_out: float,
    ) -> float:
        """Append the accelerate / cruise / decelerate phases of one leg; its end time."""
        accel = self.max_accel_m_s2
        peak = min(cruise, math.sqrt((2 * accel * length + v_in**2 + v_out**2) / 2))
        d_up = (peak**2 - v_in**2) / (2 * accel)
        d_down = (peak**2 - v_out**2) / (2 * accel)
        distance = 0.0
        for speed_from, a, duration in (
            (v_in, accel, (peak - v_in) / accel),
            (peak, 0.0, (length - d_up - d_down) / peak),
            (peak, -accel, (peak - v_out) / accel),
        ):
            if duration <= 0:
                continue
            phases.append(_Phase(t, start + distance * direction, direction, speed_from, a))
            distance += phases[-1].distance(duration)
            t += duration
        return t

    def _phase_at(self, t: float) -> tuple[_Phase, float]:
        """The phase at time `t` (s) and the time elapsed in it."""
        if self.loop and t >= self.start_time_s + self.period_s:
            t = self.start_time_s + math.fmod(t - self.start_time_s, self.period_s)
        index = bisect.bisect_right(self._phase_starts, t) - 1
        if index < 0:
            return _Phase(t, self.waypoints[0], np.zeros(3), 0.0, 0.0), 0.0
        phase = self._phases[index]
        return phase, t - phase.start_time_s

    def phase_table(self) -> np.ndarray:
        """The walk as one float64 array, for compiled evaluation (`cinema_env.step_kernel`):
        [phase count P, loop (0/1), start time (s), period (s), first waypoint (3, m)], then
        per phase [start time (s), start point (3, m), direction (3), start speed (m/s),
        acceleration (m/s^2)]; `position_at` and `velocity_at` are the reference."""
        head = [len(self._phases), float(self.loop), self.start_time_s, self.period_s,
                *self.waypoints[0].tolist()]
        rows = [
            [p.start_time_s, *p.start_point.tolist(), *p.direction.tolist(), p.start_speed_m_s,
             p.accel_m_s2]
            for p in self._phases
        ]
        return np.array(head + [v for row in rows for v in row], dtype=float)

    def position_at(self, t_s: float) -> np.ndarray:
        """Body-centre position (3,) at time `t_s` (s), world ENU, m."""
        phase, tau = self._phase_at(t_s)
        return phase.start_point + phase.distance(tau) * phase.direction

    def velocity_at(self, t_s: float) -> np.ndarray:
        """Velocity (3,) at time `t_s` (s), world ENU, m/s."""
        phase, tau = self._phase_at(t_s)
        return phase.speed(tau) * phase.direction

    def reset(self, seed: int | None = None) -> None:
        """Restart the clock at 0 s (the script is deterministic: `seed` is not used)."""
        del seed
        self._t = 0.0

    def step(self, dt_s: float) -> None:
        """Advance the clock by `dt_s` seconds."""
        self._t += dt_s

    @property
    def time_s(self) -> float:
        """Time since the last reset (s)."""
        return self._t

    def _current_phase(self) -> tuple[_Phase, float]:
        """`_phase_at` the current time, looked up once per time."""
        current = self._current
        if current is None or current[0] != self._t:
            current = self._current = (self._t, *self._phase_at(self._t))
        return current[1], current[2]

    @property
    def position(self) -> np.ndarray:
        """Current position (3,), world ENU, m."""
        phase, tau = self._current_phase()
        return phase.start_point + phase.distance(tau) * phase.direction

    @property
    def velocity(self) -> np.ndarray:
        """Current velocity (3,), world ENU, m/s."""
        phase, tau = self._current_phase()
        return phase.speed(tau) * phase.direction


class RandomWalker:
    """An unpredictable subject: a seeded random walk at constant speed inside a region.

    The actor walks at `speed_m_s` with a yaw rate redrawn uniformly from
    ``[-max_turn_rate_rad_s, max_turn_rate_rad_s]`` every `turn_interval_s`, so its path is a
    chain of circular arcs. It never leaves the rectangle ``[region_min_xy, region_max_xy]``
    and never enters a point for which `blocked` (an xy point, m) returns True: each step is cut
    into sub-steps of at most `max_substep_m`, and a sub-step whose end is outside the region or
    blocked is replaced by one along a fresh random heading; when none of
    `heading_tries` headings works, the actor stands still for that sub-step. The start point is
    `start_xy`, or a point drawn uniformly in the free part of the region.

    Seeding follows Gymnasium: the constructor's `seed` seeds the generator; ``reset(seed)``
    reseeds it when `seed` is an int and otherwise continues the same random stream.
    """

    def __init__(
        self,
        region_min_xy: Sequence[float],
        region_max_xy: Sequence[float],
        speed_m_s: float = 1.0,
        seed: int | None = None,
        blocked: Callable[[np.ndarray], bool] | None = None,
        height_m: float = DEFAULT_ACTOR_HEIGHT_M,
        turn_interval_s: float = 2.0,
        max_turn_rate_rad_s: float = math.radians(45.0),
        start_xy: Sequence[float] | None = None,
        max_substep_m: float = 0.05,
        heading_tries: int = 32,
    ) -> None:
        self.region_min_xy = np.asarray(region_min_xy, dtype=float)
        self.region_max_xy = np.asarray(region_max_xy, dtype=float)
        if self.region_min_xy.shape != (2,) or self.region_max_xy.shape != (2,):
            raise ValueError("region_min_xy and region_max_xy must be (x, y) pairs")
        if np.any(self.region_min_xy >= self.region_max_xy):
            raise ValueError(
                f"region_min_xy {region_min_xy!r} must lie below region_max_xy {region_max_xy!r}"
            )
        if not speed_m_s >= 0:
            raise ValueError(f"speed_m_s must be non-negative, got {speed_m_s}")
        if not turn_interval_s > 0:
            raise ValueError(f"turn_interval_s must be positive, got {turn_interval_s}")
        self.speed_m_s = float(speed_m_s)
        self.blocked = blocked
        self.height_m = float(height_m)
        self.turn_interval_s = float(turn_interval_s)
        self.max_turn_rate_rad_s = float(max_turn_rate_rad_s)
        self.max_substep_m = float(max_substep_m)
        self.heading_tries = int(heading_tries)
        self._start_xy = None if start_xy is None else np.asarray(start_xy, dtype=float)
        if self._start_xy is not None and not self._admissible(self._start_xy):
            raise ValueError(f"start_xy {start_xy!r} is outside the region or blocked")
        self._rng = np.random.default_rng(seed)
        self.reset()

    def _admissible(self, xy: np.ndarray) -> bool:
        inside = bool(np.all(xy >= self.region_min_xy) and np.all(xy <= self.region_max_xy))
        return inside and not (self.blocked is not None and self.blocked(xy))

    def reset(self, seed: int | None = None) -> None:
        """Restart the walk: reseed when `seed` is given, draw start (if not fixed) and heading."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        if self._start_xy is not None:
            self._xy = self._start_xy.copy()
        else:
            self._xy = self._draw_free_point()
        self._heading = float(self._rng.uniform(-math.pi, math.pi))
        self._new_turn()
        self._moving = self.speed_m_s > 0

    def _draw_free_point(self, tries: int = 10_000) -> np.ndarray:
        for _ in range(tries):
            xy = self._rng.uniform(self.region_min_xy, self.region_max_xy)
            if self._admissible(xy):
                return xy
        raise ValueError(f"no free start point found in the region after {tries} draws")

    def _new_turn(self) -> None:
        rate = self.max_turn_rate_rad_s
        self._turn_rate = float(self._rng.uniform(-rate, rate))
        self._turn_timer_s = self.turn_interval_s

    def step(self, dt_s: float) -> None:
        """Walk for `dt_s` seconds (in sub-steps of at most `max_substep_m`)."""
        if self.speed_m_s == 0 or dt_s <= 0:
            return
        n_sub = max(1, math.ceil(self.speed_m_s * dt_s / self.max_substep_m))
        h = dt_s / n_sub
        for _ in range(n_sub):
            self._turn_timer_s -= h
            if self._turn_timer_s <= 0:
                self._new_turn()
            self._heading += self._turn_rate * h
            self._moving = self._advance(h)

    def _advance(self, h: float) -> bool:
        """Move one sub-step of `h` seconds; False when every tried heading was inadmissible."""
        for attempt in range(self.heading_tries + 1):
            if attempt > 0:
                self._heading = float(self._rng.uniform(-math.pi, math.pi))
                self._new_turn()
            step = self.speed_m_s * h * np.array([math.cos(self._heading), math.sin(self._heading)])
            if self._admissible(self._xy + step):
                self._xy = self._xy + step
                return True
        return False

    @property
    def position(self) -> np.ndarray:
        """Current body-centre position (3,), world ENU, m (z = `height_m`)."""
        return np.array([self._xy[0], self._xy[1], self.height_m])

    @property
    def velocity(self) -> np.ndarray:
        """Current velocity (3,), world ENU, m/s: horizontal, zero while stuck."""
        if not self._moving:
            return np.zeros(3)
        c, s = math.cos(self._heading), math.sin(self._heading)
        return np.array([self.speed_m_s * c, self.speed_m_s * s, 0.0])


def make_actor_motion(spec: ActorSpec, scenario: Scenario, seed: int) -> ActorMotion:
    """The seeded motion generator of an actor (random walks avoid the scenario's obstacles)."""
    motion = spec.motion
    if isinstance(motion, RandomMotion):
        obstacles = primitive_obstacles(scenario.obstacles)
        margin = spec.radius_m + RANDOM_WALK_CLEARANCE_M

        def blocked(xy: np.ndarray) -> bool:
            return any(o.contains_xy(xy, margin) for o in obstacles)

        try:
            return RandomWalker(
                motion.region_min_xy, motion.region_max_xy, motion.speed_m_s, seed=seed,
                blocked=blocked, height_m=spec.height_m / 2, start_xy=motion.start_xy,
            )
        except ValueError as error:
            raise ValueError(f"actor {spec.name!r}: {error}") from None
    return WaypointWalker(
        np.asarray(motion.waypoints, dtype=float), motion.speeds_m_s, motion.pauses_s,
        loop=motion.loop, start_time_s=motion.start_time_s, height_m=spec.height_m / 2,
    )
