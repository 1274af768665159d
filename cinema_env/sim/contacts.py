"""Collision events: PyBullet contact points turned into "drone i hit <thing>" records.

One `getContactPoints()` call per physics step returns every contact of the world; only drones
are dynamic, so every contact involves at least one drone. A `ContactCollector` names the other
body, keeps the first event of each (drone, other body) pair within a control step and hands
the step's events back as a `StepContacts`. `ClearanceGeometry` is what the tick plugin tests
the drones against to skip that call in a physics step where no drone is near anything.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pybullet as pb

BodyKind = Literal["ground", "obstacle", "actor", "drone"]


@dataclass(frozen=True)
class BodyInfo:
    """What a PyBullet body is: its kind, its scenario name and its index among its kind."""

    kind: BodyKind
    name: str
    index: int


@dataclass(frozen=True, eq=False)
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

    def __eq__(self, other: object) -> bool:
        """Field by field, the contact point element-wise (the generated == would compare the
        arrays' truth value, an error)."""
        if not isinstance(other, CollisionEvent):
            return NotImplemented
        return self._key() == other._key() and bool(np.array_equal(self.position, other.position))

    def __hash__(self) -> int:
        return hash(self._key())

    def _key(self) -> tuple[int, str, str, float]:
        return (self.drone, self.other_kind, self.other_name, self.time_s)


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


CONTACT_CLEARANCE_M = 0.2
"""Margin (m) kept between a drone's bounding sphere and every other body before a physics step
counts as free of contacts: larger than Bullet's contact breaking threshold (0.02 m) and its
shapes' collision margins (0.04 m), within which it keeps contact points."""


@dataclass(frozen=True)
class ClearanceGeometry:
    """What the drones are tested against (world ENU, m).

    obstacle_boxes (S,6): each obstacle's axis-aligned bounding box (min xyz, max xyz).
    actor_boxes (K,6): each actor's bounding box about its centre (the actors keep an upright
    pose, so it only moves with them). drone_radius_m: the sphere about a drone's centre that
    holds its collision shape. ground_z_m: the ground plane's height. clearance_m: the margin.
    """

    obstacle_boxes: np.ndarray
    actor_boxes: np.ndarray
    drone_radius_m: float
    ground_z_m: float
    clearance_m: float = CONTACT_CLEARANCE_M


def clearance_geometry(client_id: int, obstacle_ids: tuple[int, ...],
                       actor_ids: tuple[int, ...], drone_radius_m: float,
                       ground_z_m: float) -> ClearanceGeometry:
    """The geometry of client `client_id`'s obstacles (static bodies) and actors (upright, read
    at their current poses) from PyBullet's bounding boxes."""
    def box(uid: int) -> np.ndarray:
        low, high = pb.getAABB(uid, -1, physicsClientId=client_id)
        return np.array([*low, *high], dtype=float)

    actor_boxes = np.zeros((len(actor_ids), 6))
    for k, uid in enumerate(actor_ids):
        centre, _ = pb.getBasePositionAndOrientation(uid, physicsClientId=client_id)
        actor_boxes[k] = box(uid) - np.tile(centre, 2)
    return ClearanceGeometry(
        np.array([box(uid) for uid in obstacle_ids], dtype=float).reshape(-1, 6),
        actor_boxes, float(drone_radius_m), float(ground_z_m),
    )
