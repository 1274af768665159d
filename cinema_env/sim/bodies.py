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

GROUND_COLOR = (0.45, 0.55, 0.40, 1.0)
DRONE_COLOR = (0.15, 0.15, 0.18, 1.0)
ROTOR_DISC_THICKNESS_M = 0.005
"""Thickness of the visual rotor discs (visual only; they have no collision shape)."""


def _no_sleep_no_damping(client: BulletClient, body: int) -> None:
    client.changeDynamics(
        body, -1, linearDamping=0.0, angularDamping=0.0,
        activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
    )


def build_ground(client: BulletClient) -> int:
    """The ground: an infinite static plane z = 0 with normal +z."""
    collision = client.createCollisionShape(pb.GEOM_PLANE, planeNormal=[0, 0, 1])
    visual = client.createVisualShape(
        pb.GEOM_BOX, halfExtents=[50.0, 50.0, 0.001], visualFramePosition=[0, 0, -0.001],
        rgbaColor=GROUND_COLOR,
    )
    return client.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual
    )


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
    return client.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
        basePosition=position, baseOrientation=orientation,
    )


def build_actor(client: BulletClient, actor: ActorSpec) -> int:
    """A kinematic (mass 0) capsule of the actor's radius and total height.

    The body frame sits at the actor's base point (the centre of its footprint on the ground),
    so the capsule spans z in [0, height_m] of that frame.
    """
    r, h = actor.radius_m, actor.height_m
    length = max(h - 2 * r, 0.0)
    offset = [0.0, 0.0, h / 2]
    collision = client.createCollisionShape(
        pb.GEOM_CAPSULE, radius=r, height=length, collisionFramePosition=offset
    )
    visual = client.createVisualShape(
        pb.GEOM_CAPSULE, radius=r, length=length, visualFramePosition=offset,
        rgbaColor=actor.color,
    )
    body = client.createMultiBody(
        baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual
    )
    client.changeDynamics(body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING)
    return body


def build_drone(client: BulletClient, params: QuadrotorParams) -> int:
    """A drone: a box of `body_half_extents_m` with the model's mass and principal inertia at
    its centre (body FLU), and four visual rotor discs on the X arms (no collision)."""
    hx, hy, hz = params.body_half_extents_m
    collision = client.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz])
    d = params.arm_length_m / math.sqrt(2.0)
    rotor_radius = min(hx, hy) - d
    rotors = [(d, d), (d, -d), (-d, -d), (-d, d)]
    visual = client.createVisualShapeArray(
        shapeTypes=[pb.GEOM_BOX] + [pb.GEOM_CYLINDER] * 4,
        halfExtents=[[hx - rotor_radius, hy - rotor_radius, hz / 2]] + [[0.0, 0.0, 0.0]] * 4,
        radii=[0.0] + [rotor_radius] * 4,
        lengths=[0.0] + [ROTOR_DISC_THICKNESS_M] * 4,
        visualFramePositions=[[0.0, 0.0, 0.0]] + [[x, y, hz] for x, y in rotors],
    )
    body = client.createMultiBody(
        baseMass=params.mass_kg, baseCollisionShapeIndex=collision,
        baseVisualShapeIndex=visual, baseInertialFramePosition=[0.0, 0.0, 0.0],
    )
    client.changeDynamics(body, -1, localInertiaDiagonal=list(params.inertia_kg_m2))
    client.changeVisualShape(body, -1, rgbaColor=DRONE_COLOR)
    _no_sleep_no_damping(client, body)
    return body
