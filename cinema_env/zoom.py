"""Digital zoom as a camera state with a rate-limited input, per drone where its shot enables it.

The Bebop 2 films through a 180-degree fisheye on a 4096 x 3072 px sensor and streams a
de-warped, stabilised crop of it (856 x 480 px, 80 degrees wide at its widest: the
`cinema_env.camera.BEBOP2_INTRINSICS`). Narrowing that crop is a digital zoom: the pinhole of
the stream keeps its size and principal point and its focal lengths grow by the zoom factor

    z = f / f_wide,    f_wide = 510.1 px (856 px over 80 degrees),
    horizontal field of view = 2 atan(428 / (z f_wide)).

The state of a zooming drone's camera is z (dimensionless, 1 = widest); its input is the
normalised zoom rate a in [-1, 1]: dz/dt = a `ZoomSpec.rate_per_s`, the action's seventh entry
(`zoom_rate`, the one definition the env's camera and the MPCC's model both use); the env
holds z inside the shot's range, the planner bounds it there.

Where the crop bounds the zoom (`BEBOP2_ZOOM`): an equidistant fisheye spreading 180 degrees
over the sensor's 4096 px width puts 4096 / pi = 1304 px on a radian at the image centre; the
de-warped stream needs z f_wide px per radian there, so it stays at or under the sensor's
resolution (no up-sampling at the centre) up to z = 1304 / 510.1 = 2.56 (31.9 degrees wide).
The sensor, lens and stream figures are Parrot's Bebop 2 specifications; the equidistant
projection is this module's model of the lens. A shot's zoom range must lie inside
[1, `BEBOP2_ZOOM.max_factor`] (the loader refuses one that does not, by field path).

The rate limit (`BEBOP2_ZOOM.max_rate_per_s`) is a filming choice, not a firmware figure: the
Bebop 2's crop is set in software at any rate; one zoom factor per second crosses the whole
range in 1.6 s, about as fast as a camera operator racks a zoom in a shot. Hardware links
send the camera the zoom level the env's state reaches (`cinema_env.hardware`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.model import INPUT_DIM

SENSOR_WIDTH_PX = 4096
"""Bebop 2 sensor width (Parrot spec: 14 Mpx, 4096 x 3072 px)."""
FISHEYE_FOV_RAD = math.pi
"""Bebop 2 lens: 180-degree fisheye (Parrot spec), modelled as equidistant over the width."""
ZOOM_ACTION_INDEX = INPUT_DIM
"""Where a zooming drone's action carries the normalised zoom rate: after the six of
`cinema_env.model` (action size 7)."""


@dataclass(frozen=True)
class ZoomLimits:
    """What a camera's digital zoom can do: the largest zoom factor (dimensionless, 1 =
    widest) and the fastest zoom rate (zoom factor per second)."""

    max_factor: float
    max_rate_per_s: float


def crop_zoom_limit(intrinsics: Intrinsics = BEBOP2_INTRINSICS) -> float:
    """The largest zoom factor at which a de-warped crop of `intrinsics` (at zoom 1) needs no
    more pixels per radian at the image centre than the equidistant fisheye sensor has."""
    sensor_px_per_rad = SENSOR_WIDTH_PX / FISHEYE_FOV_RAD
    return sensor_px_per_rad / float(intrinsics.fx)


BEBOP2_ZOOM = ZoomLimits(max_factor=crop_zoom_limit(), max_rate_per_s=1.0)
"""The Bebop 2's crop zoom: up to 2.56 times (the module docstring), at most 1 /s."""


@dataclass(frozen=True)
class ZoomSpec:
    """A drone's zoom in its shot: the range of zoom factors it may use, the rate its full
    input gives (zoom factor per second) and the factor it starts at."""

    min_factor: float = 1.0
    max_factor: float = BEBOP2_ZOOM.max_factor
    rate_per_s: float = BEBOP2_ZOOM.max_rate_per_s
    start_factor: float = 1.0

    def check(self, limits: ZoomLimits = BEBOP2_ZOOM) -> list[tuple[str, str]]:
        """Every (field, complaint) of this spec against the camera's `limits` (empty: fine)."""
        problems = []
        if not 1.0 <= self.min_factor <= self.max_factor <= limits.max_factor + 1e-9:
            problems.append((
                "range",
                f"[{self.min_factor}, {self.max_factor}] is outside the camera's zoom range "
                f"[1, {limits.max_factor:.3f}] (or not increasing)",
            ))
        if not 0.0 < self.rate_per_s <= limits.max_rate_per_s + 1e-9:
            problems.append((
                "rate_per_s",
                f"{self.rate_per_s} is outside the camera's (0, {limits.max_rate_per_s}] per s",
            ))
        if not self.min_factor <= self.start_factor <= self.max_factor:
            problems.append((
                "start",
                f"{self.start_factor} is outside the range [{self.min_factor}, "
                f"{self.max_factor}]",
            ))
        return problems


def zoom_rate(action: Any, spec: ZoomSpec) -> Any:
    """dz/dt (1/s) of the normalised zoom action (a number, an array or a CasADi symbol):
    the rate limit, defined once for the env's camera and the planner's model."""
    return action * spec.rate_per_s


def zoom_step(zoom: np.ndarray, action: np.ndarray, dt_s: float, specs: Sequence[ZoomSpec | None]
              ) -> np.ndarray:
    """Zoom factors (M,) after `dt_s` seconds at the clipped actions (M,), held inside each
    spec's range (a drone without a spec: `specs` holds None, its factor stays)."""
    out = np.array(zoom, dtype=float)
    for i, spec in enumerate(specs):
        if spec is not None:
            rate = zoom_rate(float(np.clip(action[i], -1.0, 1.0)), spec)
            out[i] = min(max(out[i] + dt_s * rate, spec.min_factor), spec.max_factor)
    return out


def field_of_view_deg(zoom: float, intrinsics: Intrinsics = BEBOP2_INTRINSICS) -> float:
    """Horizontal field of view (degrees) of `intrinsics` at zoom factor `zoom`."""
    return math.degrees(intrinsics.at_zoom(zoom).horizontal_fov_rad)


class ZoomBank:
    """The team's zoom states: factors (M,) and the last clipped zoom actions (M,), float64
    arrays owned here and read in place by the reward; drones without zoom stay at 1 with 0.

    `take` splits a step's actions into the six-entry ones every drone flies and the zoom
    entries; `advance` integrates the zoom over a control step.
    """

    def __init__(self, specs: Sequence[ZoomSpec | None], agents: Sequence[str]) -> None:
        self.specs = tuple(specs)
        self.agents = tuple(agents)
        self.enabled = tuple(spec is not None for spec in self.specs)
        self.any = any(self.enabled)
        self.factors = np.ones(len(self.specs))
        self.actions = np.zeros(len(self.specs))

    def action_size(self, drone: int) -> int:
        """The action length of drone `drone`: 7 with zoom, else 6."""
        return INPUT_DIM + int(self.enabled[drone])

    def reset(self) -> None:
        """Every zooming drone at its start factor, every zoom action 0."""
        self.factors[:] = [1.0 if s is None else s.start_factor for s in self.specs]
        self.actions[:] = 0.0

    def take(self, actions: Mapping[str, Any]) -> dict[str, Any]:
        """`actions` with each zooming drone's seventh entry stored (clipped) in `actions`
        and removed; ValueError naming the agent whose action has not its 7 entries or a
        non-finite zoom entry. Other agents' actions pass through unchanged (the env checks
        them)."""
        out = dict(actions)
        for i, agent in enumerate(self.agents):
            if not self.enabled[i] or agent not in actions:
                continue
            value = np.asarray(actions[agent])
            if value.shape != (INPUT_DIM + 1,) or value.dtype.kind not in "fiu":
                raise ValueError(
                    f"action for {agent!r} must be {INPUT_DIM + 1} numbers (its shot zooms: the "
                    f"last is the zoom rate), got shape {value.shape} of {value.dtype}"
                )
            rate = float(value[ZOOM_ACTION_INDEX])
            if not math.isfinite(rate):
                raise ValueError(f"action for {agent!r}: zoom rate {rate} is not finite")
            self.actions[i] = min(max(rate, -1.0), 1.0)
            out[agent] = value[:INPUT_DIM]
        return out

    def advance(self, dt_s: float) -> None:
        """Integrate every zooming drone's factor over `dt_s` seconds at its zoom action."""
        self.factors[:] = zoom_step(self.factors, self.actions, dt_s, self.specs)

    def extend(self, agent_rows: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Observations with each zooming drone's zoom factor appended (its layout's
        `zoom` field, `cinema_env.observation`)."""
        out = dict(agent_rows)
        for i, agent in enumerate(self.agents):
            if self.enabled[i] and agent in out:
                out[agent] = np.append(out[agent], np.float32(self.factors[i]))
        return out
