"""Collision events: PyBullet contact points turned into "drone i hit <thing>" records.

One `getContactPoints()` call per physics step returns every contact of the world; only drones
are dynamic, so every contact involves at least one drone. A `ContactCollector` names the other
body, keeps the first event of each (drone, other body) pair within a control step and hands
the step's events back as a `StepContacts`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

BodyKind = Literal["ground", "obstacle", "actor", "drone"]


@dataclass(frozen=True)
class BodyInfo:
    """What a PyBullet body is: its kind, its scenario name and its index among its kind."""

    kind: BodyKind
    name: str
    index: int


@dataclass(frozen=True)
class CollisionEvent:
    """Drone `drone` touched a body of kind `other_kind` named `other_name`.

    `time_s` is the simulation time (s) at the end of the physics step that first reported the
    contact within the control step; `position` (3,) is the contact point on the drone's
    surface, world ENU (m).
    """

    drone: int
    other_kind: BodyKind
    other_name: str
    time_s: float
    position: np.ndarray


@dataclass(frozen=True)
class StepContacts:
    """The collision events of one control step, at most one per (drone, other body) pair."""

    events: tuple[CollisionEvent, ...]

    def for_drone(self, drone: int) -> tuple[CollisionEvent, ...]:
        """The events of one drone."""
        return tuple(e for e in self.events if e.drone == drone)

    @property
    def collided_drones(self) -> frozenset[int]:
        """Indices of the drones that touched anything in this control step."""
        return frozenset(e.drone for e in self.events)


NO_CONTACTS = StepContacts(())
"""The (immutable, shared) result of a control step without contacts."""


class ContactCollector:
    """Accumulates contact points over the physics steps of one control step.

    `bodies` maps PyBullet body unique ids to `BodyInfo`; drones are the bodies of kind
    ``"drone"``.
    """

    __slots__ = ("_bodies", "_drone_index", "_seen", "_events")

    def __init__(self, bodies: dict[int, BodyInfo]) -> None:
        self._bodies = bodies
        self._drone_index = {uid: b.index for uid, b in bodies.items() if b.kind == "drone"}
        self._seen: set[tuple[int, int]] = set()
        self._events: list[CollisionEvent] = []

    def add(self, contact_points: tuple[tuple, ...], time_s: float) -> None:
        """Record `getContactPoints()` output (PyBullet tuples) of a step ending at `time_s`."""
        drone_index = self._drone_index
        for point in contact_points:
            body_a, body_b = point[1], point[2]
            drone_a = drone_index.get(body_a)
            if drone_a is not None:
                self._record(drone_a, body_b, point[5], time_s)
            drone_b = drone_index.get(body_b)
            if drone_b is not None:
                self._record(drone_b, body_a, point[6], time_s)

    def _record(
        self, drone: int, other: int, position: tuple[float, float, float], time_s: float
    ) -> None:
        key = (drone, other)
        if key in self._seen:
            return
        self._seen.add(key)
        info = self._bodies[other]
        self._events.append(
            CollisionEvent(drone, info.kind, info.name, time_s, np.array(position))
        )

    def pop(self) -> StepContacts:
        """The events since the last `pop`, and start a new control step."""
        if not self._events:
            return NO_CONTACTS
        result = StepContacts(tuple(self._events))
        self._seen.clear()
        self._events.clear()
        return result
