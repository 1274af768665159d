"""Frames of the set: every drone's onboard view and an overview, tiled into one image.

Rendering runs PyBullet's CPU TinyRenderer (OpenGL in the GUI) and is paid only when a frame is
asked for. Onboard views use the drone's pinhole intrinsics scaled to `width_px`, from the
lens position with the stabilised camera orientation R_c(x)^T (world from optical).
Segmentation masks hold PyBullet body ids; `World.bodies` names them, so metrics can tell from
pixels whether a subject is in frame or another drone is in view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cinema_env.camera import Intrinsics, camera_rotation
from cinema_env.sim import World
from cinema_env.sim.cameras import overview_view, render_view

OVERVIEW_PITCH_RAD = math.radians(35.0)
OVERVIEW_MIN_DISTANCE_M = 10.0


@dataclass(frozen=True)
class View:
    """One rendered image: rgb uint8 (H, W, 3) and segmentation body ids int32 (H, W)."""

    rgb: np.ndarray
    segmentation: np.ndarray


class Renderer:
    """Renders a World's onboard views and overview; tiles them into one frame."""

    def __init__(self, world: World, intrinsics: Intrinsics, width_px: int = 320) -> None:
        self.world = world
        self.intrinsics = intrinsics.scaled(width_px)

    def onboard(self, states: np.ndarray, drone: int, zoom: float = 1.0) -> View:
        """Drone `drone`'s camera image for model states (M, 10) at its zoom factor."""
        k = self.intrinsics.at_zoom(float(zoom))
        rotation = camera_rotation(states[drone]).T
        rgb, seg = render_view(
            self.world.client, self.world.lens_position(drone), rotation,
            k.fx, k.fy, k.cx, k.cy, k.width_px, k.height_px,
        )
        return View(rgb, seg)

    def overview(self, states: np.ndarray, actor_positions: np.ndarray | None = None) -> View:
        """A third-person view centred on the drones (and actors), looking north-east-down."""
        points = states[:, :3]
        if actor_positions is not None and len(actor_positions):
            points = np.vstack([points, actor_positions])
        center = points.mean(axis=0)
        spread = float(np.max(np.linalg.norm(points - center, axis=1), initial=0.0))
        distance = max(OVERVIEW_MIN_DISTANCE_M, 2.5 * spread)
        k = self.intrinsics
        rgb, seg = overview_view(
            self.world.client, center, distance, math.radians(60.0), OVERVIEW_PITCH_RAD,
            k.width_px, k.height_px,
        )
        return View(rgb, seg)

    def frame(self, states: np.ndarray, actor_positions: np.ndarray | None = None,
              zooms: np.ndarray | None = None) -> np.ndarray:
        """uint8 (H, W, 3): overview first, then each onboard view (at its zoom factor in
        `zooms` (M,), default 1), in a near-square grid."""
        views = [self.overview(states, actor_positions).rgb]
        factors = np.ones(len(states)) if zooms is None else np.asarray(zooms, dtype=float)
        views += [self.onboard(states, i, factors[i]).rgb for i in range(len(states))]
        return tile(views)


def tile(images: list[np.ndarray]) -> np.ndarray:
    """Same-sized images (H, W, 3) in a grid of ceil(sqrt(n)) columns, black where empty."""
    h, w, _ = images[0].shape
    columns = math.ceil(math.sqrt(len(images)))
    rows = math.ceil(len(images) / columns)
    canvas = np.zeros((rows * h, columns * w, 3), dtype=np.uint8)
    for n, image in enumerate(images):
        r, c = divmod(n, columns)
        canvas[r * h : (r + 1) * h, c * w : (c + 1) * w] = image
    return canvas
