"""The shot file's set: its obstacles (boxes, cylinders, houses) and its actors with their
motions, as pydantic models of `cinema_env.scene`'s dataclasses (`cinema_env.shotfile.schema`
has the rest of the file and says what a model checks). Positions world ENU (m); the angles
a person types are degrees in the file and radians in the scene.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, StrictBool, model_validator

from cinema_env import scene
from cinema_env.shotfile import limits
from cinema_env.shotfile.fields import (
    GroundOrBody,
    Name,
    NonNegative,
    NonNegativeList,
    Positive,
    PositiveVec2,
    PositiveVec3,
    Real,
    Rgba,
    Speed,
    SpeedList,
    StrictModel,
    Vec2,
    Vec3,
)


class BoxModel(StrictModel):
    """`scene.Box`: centre (m), half extents (m, > 0), yaw about z (degrees)."""

    type: Literal["box"]
    center: Vec3
    half_extents: PositiveVec3
    yaw_deg: Real = 0.0
    name: Name = scene.Box.name
    color: Rgba = scene.Box.color

    def to_scene(self) -> scene.Box:
        return scene.Box(
            center=self.center, half_extents=self.half_extents,
            yaw_rad=math.radians(self.yaw_deg), name=self.name, color=self.color,
        )


class CylinderModel(StrictModel):
    """`scene.Cylinder`: a pillar with base centre (m), radius (m, > 0), height (m, > 0)."""

    type: Literal["cylinder"]
    base_center: Vec3
    radius_m: Positive
    height_m: Positive
    name: Name = scene.Cylinder.name
    color: Rgba = scene.Cylinder.color

    def to_scene(self) -> scene.Cylinder:
        return scene.Cylinder(
            base_center=self.base_center, radius_m=self.radius_m, height_m=self.height_m,
            name=self.name, color=self.color,
        )


class HouseModel(StrictModel):
    """`scene.House`: floor centre (x, y, m), outer footprint (m), walls and a door (m)."""

    type: Literal["house"]
    origin: Vec2
    size: PositiveVec2
    height_m: Positive = scene.House.height_m
    wall_thickness_m: Positive = scene.House.wall_thickness_m
    door_width_m: Positive = scene.House.door_width_m
    door_height_m: Positive = scene.House.door_height_m
    door_side: Literal["south", "north", "east", "west"] = scene.House.door_side
    name: Name = scene.House.name

    @model_validator(mode="after")
    def _door_fits(self) -> HouseModel:
        if 2 * self.wall_thickness_m >= min(self.size):
            raise ValueError(
                f"walls {self.wall_thickness_m} m thick do not fit a {self.size} m footprint"
            )
        wall = self.size[0] if self.door_side in ("south", "north") else self.size[1]
        if self.door_width_m >= wall:
            raise ValueError(
                f"door_width_m {self.door_width_m} must be < the {self.door_side} wall's "
                f"length {wall} m"
            )
        if self.door_height_m >= self.height_m:
            raise ValueError(
                f"door_height_m {self.door_height_m} must be < height_m {self.height_m}"
            )
        return self

    def to_scene(self) -> scene.House:
        return scene.House(
            origin=self.origin, size=self.size, height_m=self.height_m,
            wall_thickness_m=self.wall_thickness_m, door_width_m=self.door_width_m,
            door_height_m=self.door_height_m, door_side=self.door_side, name=self.name,
        )


Obstacle = Annotated[BoxModel | CylinderModel | HouseModel, Field(discriminator="type")]


class WaypointsModel(StrictModel):
    """`scene.WaypointMotion`: a scripted walk; 2-D waypoints get z = half the actor height."""

    type: Literal["waypoints"]
    waypoints: Annotated[
        list[GroundOrBody], Field(min_length=1, max_length=limits.MAX_WAYPOINTS)
    ]
    speeds_m_s: SpeedList = list(scene.WaypointMotion.speeds_m_s)
    """Cruise speed per leg (m/s); one number (or a list of one) for every leg."""
    pauses_s: NonNegativeList = list(scene.WaypointMotion.pauses_s)
    """Wait at each waypoint (s); one number (or a list of one) for every waypoint."""
    loop: StrictBool = scene.WaypointMotion.loop
    start_time_s: NonNegative = scene.WaypointMotion.start_time_s

    @model_validator(mode="before")
    @classmethod
    def _scalars_as_lists(cls, data: object) -> object:
        if not isinstance(data, dict):
            return data
        return {
            key: [value] if key in ("speeds_m_s", "pauses_s") and not isinstance(value, list)
            else value
            for key, value in data.items()
        }

    def to_scene(self, actor_height_m: float) -> scene.WaypointMotion:
        points = tuple(
            (p[0], p[1], p[2] if len(p) == 3 else actor_height_m / 2) for p in self.waypoints
        )
        return scene.WaypointMotion(
            waypoints=points, speeds_m_s=tuple(self.speeds_m_s), pauses_s=tuple(self.pauses_s),
            loop=self.loop, start_time_s=self.start_time_s,
        )


class RandomModel(StrictModel):
    """`scene.RandomMotion`: a seeded random walk in a ground rectangle (m) at a speed (m/s)."""

    type: Literal["random"]
    region_min_xy: Vec2
    region_max_xy: Vec2
    speed_m_s: Speed = scene.RandomMotion.speed_m_s
    start_xy: Vec2 | None = None

    @model_validator(mode="after")
    def _region(self) -> RandomModel:
        if not all(lo < hi for lo, hi in zip(self.region_min_xy, self.region_max_xy, strict=True)):
            raise ValueError(
                f"region_min_xy {self.region_min_xy} must lie below region_max_xy "
                f"{self.region_max_xy} in x and y"
            )
        if self.start_xy is not None and not all(
            lo <= v <= hi
            for lo, v, hi in zip(self.region_min_xy, self.start_xy, self.region_max_xy, strict=True)
        ):
            raise ValueError(f"start_xy {self.start_xy} is outside the region")
        return self

    def to_scene(self) -> scene.RandomMotion:
        return scene.RandomMotion(
            region_min_xy=self.region_min_xy, region_max_xy=self.region_max_xy,
            speed_m_s=self.speed_m_s, start_xy=self.start_xy,
        )


Motion = Annotated[WaypointsModel | RandomModel, Field(discriminator="type")]


class ActorModel(StrictModel):
    """`scene.ActorSpec`: a subject's name, motion, body radius and height (m)."""

    name: Name
    motion: Motion
    radius_m: Positive = scene.ActorSpec.radius_m
    height_m: Positive = scene.ActorSpec.height_m
    color: Rgba = scene.ActorSpec.color

    def to_scene(self) -> scene.ActorSpec:
        motion = (
            self.motion.to_scene(self.height_m)
            if isinstance(self.motion, WaypointsModel)
            else self.motion.to_scene()
        )
        return scene.ActorSpec(
            name=self.name, motion=motion, radius_m=self.radius_m, height_m=self.height_m,
            color=self.color,
        )
