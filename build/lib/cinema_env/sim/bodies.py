"""Builders of the world's PyBullet bodies from the scenario and model.py (no URDF files).

Every number comes from `cinema_env.model.QuadrotorParams` or the scenario's dataclasses; the
builders only translate them into collision and visual shapes. All bodies are created at the
origin or at their fixed pose; the World poses the movable ones on every reset.
"""

from __future__ import annotations

import math

import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from cinema_env.model import QuadrotorParams
from cinema_env.scene import ActorSpec, Box, Cylinder

GROUND_HEIGHT_M = 0.0
"""Height of the ground plane (m, world)."""
GROUND_COLOR = (0.45, 0.55, 0.40, 1.0)
DRONE_COLOR = (0.15, 0.15, 0.18, 1.0)
ROTOR_DISC_SEGMENTS = 12
"""Polygon sides of the visual rotor discs (a mesh; PyBullet's tessellated cylinders cost about
a millisecond per body to create)."""


# Collision filter groups: only pairs that involve a drone are ever tested, so actors walking
# through each other, the ground or a wall cost nothing (pairs collide when group & mask both ways).
_STATIC_GROUP, _ACTOR_GROUP, _DRONE_GROUP = 0b001, 0b010, 0b100
_ALL_GROUPS = _STATIC_GROUP | _ACTOR_GROUP | _DRONE_GROUP


def _filter(client: BulletClient, body: int, group: int, mask: int) -> int:
    client.setCollisionFilterGroupMask(body, -1, group, mask)
    return body


def _no_sleep_no_damping(client: BulletClient, body: int) -> None:
    client.changeDynamics(
        body, -1, linearDamping=0.0, angularDamping=0.0,
        activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
    )


def build_ground(client: BulletClient) -> int:
    """The ground: an infinite static plane z = `GROUND_HEIGHT_M` with normal +z."""
    collision = client.createCollisionShape(pb.GEOM_PLANE, planeNormal=[0, 0, 1])
    visual = client.createVisualShape(
        pb.GEOM_BOX, halfExtents=[50.0, 50.0, 0.001], visualFramePosition=[0, 0, -0.001],
        rgbaColor=GROUND_COLOR,
    )
    body = client.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
        basePosition=[0.0, 0.0, GROUND_HEIGHT_M],
    )
    return _filter(client, body, _STATIC_GROUP, _DRONE_GROUP)


def build_obstacle(client: BulletClient, obstacle: Box | Cylinder) -> int:
    """A static box (centre, half extents, yaw) or vertical cylinder (base centre, radius,
    height), world ENU."""
    if isinstance(obstacle, Box):
        collision = client.createCollisionShape(pb.GEOM_BOX, halfExtents=obstacle.half_extents)
        visual = client.createVisualShape(
            pb.GEOM_BOX, halfExtents=obstacle.half_extents, rgbaColor=obstacle.color
        )
        position = obstacle.center
        orientation = client.getQuaternionFromEuler([0.0, 0.0, obstacle.yaw_rad])
    else:
        collision = client.createCollisionShape(
            pb.GEOM_CYLINDER, radius=obstacle.radius_m, height=obstacle.height_m
        )
        visual = client.createVisualShape(
            pb.GEOM_CYLINDER, radius=obstacle.radius_m, length=obstacle.height_m,
            rgbaColor=obstacle.color,
        )
        x, y, z = obstacle.base_center
        position = (x, y, z + obstacle.height_m / 2)
        orientation = (0.0, 0.0, 0.0, 1.0)
    body = client.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
        basePosition=position, baseOrientation=orientation,
    )
    return _filter(client, body, _STATIC_GROUP, _DRONE_GROUP)


def build_actor(client: BulletClient, actor: ActorSpec) -> int:
    """A kinematic (mass 0) vertical capsule of the actor's radius and total height, centred
    on the body frame (the actor's body centre, the point `cinema_env.actors` reports)."""
    r = actor.radius_m
    length = max(actor.height_m - 2 * r, 0.0)
    collision = client.createCollisionShape(pb.GEOM_CAPSULE, radius=r, height=length)
    visual = client.createVisualShape(
        pb.GEOM_CAPSULE, radius=r, length=length, rgbaColor=actor.color
    )
    body = client.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual
    )
    client.changeDynamics(body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING)
    return _filter(client, body, _ACTOR_GROUP, _DRONE_GROUP)


def _drone_mesh(params: QuadrotorParams) -> tuple[list[list[float]], list[int]]:
    """Vertices (body FLU, m) and triangle indices of the drone's look: a flat hull box and four
    rotor discs on the X arms, both faces of each disc. The hull is inset by the rotor radius
    so that hull and discs together fill the collision box's footprint."""
    hx, hy, hz = params.body_half_extents_m
    d = params.arm_length_m / math.sqrt(2.0)
    radius = min(hx, hy) - d
    ix, iy, iz = hx - radius, hy - radius, hz / 2
    vertices = [[sx * ix, sy * iy, sz * iz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    # Box faces as pairs of triangles, counter-clockwise seen from outside (vertex = 4x+2y+z).
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    indices = [i for a, b, c, e in faces for i in (a, b, c, a, c, e)]
    for x, y in ((d, d), (d, -d), (-d, -d), (-d, d)):
        centre = len(vertices)
        vertices.append([x, y, hz])
        vertices.extend(
            [x + radius * math.cos(a), y + radius * math.sin(a), hz]
            for a in (2 * math.pi * k / ROTOR_DISC_SEGMENTS for k in range(ROTOR_DISC_SEGMENTS))
        )
        for k in range(ROTOR_DISC_SEGMENTS):
            rim_a = centre + 1 + k
            rim_b = centre + 1 + (k + 1) % ROTOR_DISC_SEGMENTS
            indices.extend((centre, rim_a, rim_b, centre, rim_b, rim_a))
    return vertices, indices


def drone_bounding_radius_m(params: QuadrotorParams) -> float:
    """Radius (m) of the sphere about a drone's centre that holds its collision box (the
    shape `drone_shapes` makes) at any attitude."""
    return math.hypot(*params.body_half_extents_m)


def drone_shapes(client: BulletClient, params: QuadrotorParams) -> tuple[int, int]:
    """Collision shape (a box of `body_half_extents_m`) and visual mesh shared by all drones."""
    collision = client.createCollisionShape(
        pb.GEOM_BOX, halfExtents=list(params.body_half_extents_m)
    )
    vertices, indices = _drone_mesh(params)
    visual = client.createVisualShape(
        pb.GEOM_MESH, vertices=vertices, indices=indices, rgbaColor=DRONE_COLOR
    )
    return collision, visual


def build_drone(client: BulletClient, params: QuadrotorParams, shapes: tuple[int, int]) -> int:
    """A drone body from `drone_shapes`: the model's mass and principal inertia at the centre of
    the box (body FLU), no damping, never sleeping."""
    collision, visual = shapes
    body = client.createMultiBody(
        baseMass=params.mass_kg, baseCollisionShapeIndex=collision,
        baseVisualShapeIndex=visual, baseInertialFramePosition=[0.0, 0.0, 0.0],
    )
    client.changeDynamics(body, -1, localInertiaDiagonal=list(params.inertia_kg_m2))
    _no_sleep_no_damping(client, body)
    return _filter(client, body, _DRONE_GROUP, _ALL_GROUPS)
