"""Overlays on rendered frames: framing targets, subject projections, rails and planned horizons.

A `PinholeView` is a camera whose pose is known (world ENU position, R_c rotating world vectors
into the optical frame of `cinema_env.camera`), so 3-D points can be drawn where they appear
in its image. `overview_view_of` reproduces the overview camera of `cinema_env.render.Renderer`
(same centre, distance, heading, pitch and field of view), rendered here so that its pose is
known; `onboard_view_of` is a drone's camera at its lens.

`ShotFrames` composes the director's frame of an env: the overview (rails, each drone's planned
horizon, drones and actors) and every drone's onboard view (each framing target as a crosshair,
each subject's projection as a ring, joined by a line), plus a text panel in a spare grid cell,
tiled with `cinema_env.render.tile`. It is a viewer: it reads the simulator's true poses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from cinema_env.camera import Intrinsics, camera_rotation
from cinema_env.render import OVERVIEW_MIN_DISTANCE_M, OVERVIEW_PITCH_RAD, Renderer, tile
from cinema_env.sim.cameras import render_view

OVERVIEW_YAW_RAD = math.radians(60.0)
"""Heading of the overview camera's viewing direction (as in `Renderer.overview`)."""
OVERVIEW_SPREAD_FACTOR = 2.5
"""Overview distance per metre of spread of the drones and actors (as in `Renderer.overview`)."""
OVERVIEW_VERTICAL_FOV_RAD = math.radians(60.0)
"""Vertical field of view of the overview (`cinema_env.sim.cameras.overview_view`'s default)."""
NEAR_M = 0.05
"""Points closer than this in front of a camera are not drawn (m)."""
RAIL_SAMPLE_M = 0.25
"""Spacing of the points a rail is drawn through (m of arc length)."""

DRONE_COLORS = ((255, 215, 0), (0, 220, 255), (255, 80, 200), (120, 255, 90), (255, 140, 0))
"""Per-drone colours (RGB), cycled."""


@dataclass(frozen=True)
class PinholeView:
    """A camera with a known pose: optical centre `position` (3,) world ENU (m), `rotation`
    R_c (3,3) world -> optical (z out of the lens, x right, y down) and pixel `intrinsics`."""

    position: np.ndarray
    rotation: np.ndarray
    intrinsics: Intrinsics

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) and depths (n,) (m along the optical axis) of world points (n, 3)."""
        rays = (np.asarray(points, dtype=float).reshape(-1, 3) - self.position) @ self.rotation.T
        depth = rays[:, 2]
        safe = np.where(np.abs(depth) > 1e-9, depth, 1e-9)
        k = self.intrinsics
        pixels = np.column_stack([k.fx * rays[:, 0] / safe + k.cx, k.fy * rays[:, 1] / safe + k.cy])
        return pixels, depth

    def render(self, client: Any) -> np.ndarray:
        """The camera's rgb image uint8 (H, W, 3) from a Bullet client."""
        k = self.intrinsics
        rgb, _ = render_view(
            client, self.position, self.rotation.T, k.fx, k.fy, k.cx, k.cy, k.width_px,
            k.height_px, NEAR_M, 200.0,
        )
        return rgb


def overview_view_of(
    drone_positions: np.ndarray, actor_positions: np.ndarray, width_px: int, height_px: int
) -> PinholeView:
    """The overview camera `Renderer.overview` uses for these drones (M, 3) and actors (K, 3):
    looking at their centroid from max(10 m, 2.5 x spread), heading 60 deg, 35 deg down."""
    points = np.vstack([drone_positions, actor_positions]) if len(actor_positions) else (
        np.asarray(drone_positions, dtype=float)
    )
    center = points.mean(axis=0)
    spread = float(np.max(np.linalg.norm(points - center, axis=1), initial=0.0))
    distance = max(OVERVIEW_MIN_DISTANCE_M, OVERVIEW_SPREAD_FACTOR * spread)
    cp, sp = math.cos(OVERVIEW_PITCH_RAD), math.sin(OVERVIEW_PITCH_RAD)
    cy, sy = math.cos(OVERVIEW_YAW_RAD), math.sin(OVERVIEW_YAW_RAD)
    forward = np.array([cp * cy, cp * sy, -sp])
    right = np.array([sy, -cy, 0.0])
    down = np.cross(forward, right)
    f = (height_px / 2) / math.tan(OVERVIEW_VERTICAL_FOV_RAD / 2)
    intrinsics = Intrinsics(width_px, height_px, f, f, width_px / 2, height_px / 2)
    rotation = np.vstack([right, down, forward])
    return PinholeView(center - distance * forward, rotation, intrinsics)


def onboard_view_of(state: np.ndarray, lens_position: np.ndarray, intrinsics: Intrinsics) -> (
    PinholeView
):
    """A drone's camera: model state (10,), lens position (3,) world, intrinsics (scaled)."""
    return PinholeView(
        np.asarray(lens_position, dtype=float), np.asarray(camera_rotation(state)), intrinsics
    )


def _rgb(color: Sequence[float]) -> tuple[int, int, int]:
    """An RGB(A) colour in [0, 1] as 8-bit RGB."""
    return (int(255 * color[0]), int(255 * color[1]), int(255 * color[2]))


def draw_polyline(
    draw: ImageDraw.ImageDraw, camera: PinholeView, points: np.ndarray,
    color: tuple[int, int, int], width: int = 2, dots: bool = False,
) -> None:
    """World points (n, 3) as a polyline; segments with an end behind the camera are left out."""
    pixels, depth = camera.project(points)
    visible = depth > NEAR_M
    for a in range(len(pixels) - 1):
        if visible[a] and visible[a + 1]:
            draw.line([tuple(pixels[a]), tuple(pixels[a + 1])], fill=color, width=width)
    if dots:
        for (u, v), seen in zip(pixels, visible, strict=True):
            if seen:
                draw.ellipse([u - 1.5, v - 1.5, u + 1.5, v + 1.5], fill=color)


def draw_onboard(
    image: np.ndarray, camera: PinholeView, subjects: np.ndarray,
    targets: Sequence[Any], full_intrinsics: Intrinsics, subject_colors: Sequence[Sequence[float]],
) -> np.ndarray:
    """An onboard image (H, W, 3) with each framing target (pixel given at the full resolution
    of `full_intrinsics`) as a crosshair and each subject (K, 3) world as a ring at its
    projection, a line joining a framed subject to its target."""
    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    scale = camera.intrinsics.width_px / full_intrinsics.width_px
    pixels, depth = camera.project(subjects)
    r = max(3.0, camera.intrinsics.width_px / 80)
    for target in targets:
        color = _rgb(subject_colors[target.subject])
        u, v = target.pixel[0] * scale, target.pixel[1] * scale
        draw.line([(u - 2 * r, v), (u + 2 * r, v)], fill=color, width=2)
        draw.line([(u, v - 2 * r), (u, v + 2 * r)], fill=color, width=2)
        if depth[target.subject] > NEAR_M:
            draw.line([(u, v), tuple(pixels[target.subject])], fill=color, width=1)
    for k, ((u, v), d) in enumerate(zip(pixels, depth, strict=True)):
        if d > NEAR_M:
            draw.ellipse([u - r, v - r, u + r, v + r], outline=_rgb(subject_colors[k]), width=2)
    return np.asarray(canvas)


def draw_overview(
    image: np.ndarray, camera: PinholeView, rails: Sequence[np.ndarray],
    plans: Sequence[np.ndarray | None], drone_positions: np.ndarray, labels: Sequence[str],
) -> np.ndarray:
    """The overview (H, W, 3) with each drone's rail (sampled points (n, 3) world) as a thin
    line, its planned horizon (N+1, 3) as a dotted thick line and a labelled ring on it."""
    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default()
    for i, rail in enumerate(rails):
        draw_polyline(draw, camera, rail, DRONE_COLORS[i % len(DRONE_COLORS)], width=1)
    for i, plan in enumerate(plans):
        if plan is not None:
            draw_polyline(draw, camera, plan, DRONE_COLORS[i % len(DRONE_COLORS)], 3, dots=True)
    pixels, depth = camera.project(drone_positions)
    for i, ((u, v), d) in enumerate(zip(pixels, depth, strict=True)):
        if d > NEAR_M:
            color = DRONE_COLORS[i % len(DRONE_COLORS)]
            draw.ellipse([u - 6, v - 6, u + 6, v + 6], outline=color, width=2)
            draw.text((u + 8, v - 8), labels[i], fill=color, font=font)
    return np.asarray(canvas)


def text_panel(height_px: int, width_px: int, lines: Sequence[str]) -> np.ndarray:
    """A black image (H, W, 3) with lines of white text."""
    canvas = Image.new("RGB", (width_px, height_px))
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default()
    for n, line in enumerate(lines):
        draw.text((6, 4 + 12 * n), line, fill=(235, 235, 235), font=font)
    return np.asarray(canvas)


def actor_positions(world: Any) -> np.ndarray:
    """The actors' bodies (K, 3) world ENU (m) as the simulator poses them (a viewer's read)."""
    return np.array(
        [world.client.getBasePositionAndOrientation(uid)[0] for uid in world.actor_body_ids]
    ).reshape(-1, 3)


def rail_samples(rail: Any) -> np.ndarray:
    """Points (n, 3) along a `VirtualRail`, every `RAIL_SAMPLE_M` of arc length and its ends."""
    n = max(2, int(math.ceil(rail.length / RAIL_SAMPLE_M)) + 1)
    return np.asarray(rail.point(np.linspace(0.0, rail.length, n))).reshape(n, 3)


class ShotFrames:
    """The director's frame of a running `CinemaParallelEnv`: overview plus onboard views with
    overlays, each view `width_px` wide; `policy` supplies planned horizons via ``plans()``."""

    def __init__(self, env: Any, width_px: int = 320, policy: Any = None) -> None:
        self.env = env
        self.policy = policy
        self.renderer = Renderer(env.world, env.intrinsics, width_px)
        self.subject_colors = [a.color for a in env.scenario.actors]

    def plans(self) -> list[np.ndarray | None]:
        """Each drone's planned positions (N+1, 3) world, None where the policy has none."""
        plans = self.policy.plans() if hasattr(self.policy, "plans") else {}
        return [plans.get(agent) for agent in self.env.possible_agents]

    def frame(self, lines: Sequence[str] = ()) -> np.ndarray:
        """uint8 (H, W, 3): overview, each onboard view, then `lines` of text in a spare cell."""
        env, world = self.env, self.env.world
        states = world.drone_states()
        actors = actor_positions(world)
        k = self.renderer.intrinsics
        camera = overview_view_of(states[:, :3], actors, k.width_px, k.height_px)
        shots = [env.shot(agent) for agent in env.possible_agents]
        views = [
            draw_overview(
                camera.render(world.client), camera, [rail_samples(s.rail) for s in shots],
                self.plans(), states[:, :3], env.possible_agents,
            )
        ]
        zooms = env.zoom_factors
        for i, shot in enumerate(shots):
            zoom = float(zooms[i])
            onboard = onboard_view_of(states[i], world.lens_position(i), k.at_zoom(zoom))
            views.append(
                draw_onboard(
                    self.renderer.onboard(states, i, zoom).rgb, onboard, actors, shot.framing,
                    env.intrinsics, self.subject_colors,
                )
            )
        columns = math.ceil(math.sqrt(len(views)))
        if lines and len(views) % columns:
            views.append(text_panel(k.height_px, k.width_px, lines))
        return tile(views)
