"""The bounded value types of the shot-file models (`cinema_env.shotfile.schema`).

Numbers are strict (not read from strings; booleans are not numbers) and bounded by
`cinema_env.shotfile.limits`; lists have bounded lengths. Units: SI; positions world ENU (m).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, Strict

from cinema_env.shotfile import limits

_BOUND = limits.MAX_MAGNITUDE
Real = Annotated[float, Strict(), Field(ge=-_BOUND, le=_BOUND)]
Positive = Annotated[float, Strict(), Field(gt=0, le=_BOUND)]
NonNegative = Annotated[float, Strict(), Field(ge=0, le=_BOUND)]
Unit = Annotated[float, Strict(), Field(ge=0, le=1)]
Index = Annotated[int, Strict(), Field(ge=0, le=_BOUND)]
Name = Annotated[str, Strict(), Field(max_length=limits.MAX_NAME_CHARS)]
Vec2 = tuple[Real, Real]
Vec3 = tuple[Real, Real, Real]
PositiveVec2 = tuple[Positive, Positive]
PositiveVec3 = tuple[Positive, Positive, Positive]
Rgba = tuple[Unit, Unit, Unit, Unit]
Rail = Annotated[list[Vec3], Field(min_length=2, max_length=limits.MAX_RAIL_POINTS)]
"""Virtual-rail points (world ENU, m); that >= 2 of them are distinct is checked by the loader
through `cinema_env.rails.VirtualRail`."""
Speed = Annotated[float, Strict(), Field(gt=0, le=limits.MAX_ACTOR_SPEED_M_S)]
SpeedList = Annotated[list[Speed], Field(min_length=1, max_length=limits.MAX_WAYPOINTS)]
NonNegativeList = Annotated[
    list[NonNegative], Field(min_length=1, max_length=limits.MAX_WAYPOINTS)
]
GroundOrBody = Annotated[list[Real], Field(min_length=2, max_length=3)]
"""A waypoint: (x, y) on the ground, or (x, y, z) of the body centre (world ENU, m)."""


class StrictModel(BaseModel):
    """A frozen model that rejects unknown keys, infinities and NaN."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
