"""A rerun (.rrd) recording of an episode: the 3-D set, the drones' cameras and cost time series.

Entities (world ENU, metres; one timeline ``sim_time``, seconds since reset):

- ``world/obstacles/boxes``, ``world/obstacles/cylinders``: the set (static).
- ``world/actors``: the actors as capsules at their true poses.
- ``world/drones/<agent>``: each drone's pose (Transform3D) with its body as a box.
- ``world/rails/<agent>``: each drone's live rail (line strip, logged again when it changes).
- ``world/plans/<agent>``: each drone's planned horizon, when the policy has ``plans()``.
- ``world/cameras/<agent>`` (Transform3D: lens position, world-from-optical rotation) and
  ``world/cameras/<agent>/image`` (Pinhole with the scaled intrinsics, RDF optical axes, and
  the onboard image as JPEG).
- ``costs/<agent>/<term>``: the env's cost terms (image, distance, rail, visibility, input,
  total); ``framing_error_px/<agent>/subject_<k>``; ``solve_ms/<agent>`` when reported.

The recorder is a viewer: it reads the simulator's true poses through the world's client.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from PIL import Image

from cinema_env.camera import camera_rotation
from cinema_env.overlays import DRONE_COLORS, actor_positions, rail_samples
from cinema_env.render import Renderer
from cinema_env.scene import Box, Cylinder, primitive_obstacles

TIMELINE = "sim_time"
JPEG_QUALITY = 80


def _rgba(color: tuple[float, ...]) -> list[int]:
    return [int(255 * c) for c in color[:3]] + [255]


def _jpeg(rgb: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="JPEG", quality=JPEG_QUALITY)
    return buffer.getvalue()


class EpisodeRecording:
    """Writes one episode of a `CinemaParallelEnv` to an .rrd file at `path`.

    Call `log_step` after `reset` (time 0) and after every `env.step`; `close` flushes the
    file. Onboard images are rendered at `image_width_px` (0: no images).
    """

    def __init__(self, path: str | Path, env: Any, image_width_px: int = 160) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.env = env
        self.stream = rr.RecordingStream("cinema_env", recording_id=f"{env.scenario.name}")
        self.stream.save(self.path)
        self.stream.set_log_time_enabled(False)
        self.stream.set_log_tick_enabled(False)
        self.renderer = (
            Renderer(env.world, env.intrinsics, image_width_px) if image_width_px > 0 else None
        )
        self._rails: dict[str, np.ndarray] = {}
        self._log_static()

    def _log_static(self) -> None:
        s, scenario = self.stream, self.env.scenario
        s.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        primitives = primitive_obstacles(scenario.obstacles)
        boxes = [o for o in primitives if isinstance(o, Box)]
        cylinders = [o for o in primitives if isinstance(o, Cylinder)]
        if boxes:
            s.log("world/obstacles/boxes", rr.Boxes3D(
                centers=[b.center for b in boxes], half_sizes=[b.half_extents for b in boxes],
                rotation_axis_angles=[rr.RotationAxisAngle([0, 0, 1], radians=b.yaw_rad)
                                      for b in boxes],
                colors=[_rgba(b.color) for b in boxes], labels=[b.name for b in boxes],
                fill_mode="solid",
            ), static=True)
        if cylinders:
            s.log("world/obstacles/cylinders", rr.Cylinders3D(
                lengths=[c.height_m for c in cylinders], radii=[c.radius_m for c in cylinders],
                centers=[(c.base_center[0], c.base_center[1], c.base_center[2] + c.height_m / 2)
                         for c in cylinders],
                colors=[_rgba(c.color) for c in cylinders], labels=[c.name for c in cylinders],
                fill_mode="solid",
            ), static=True)
        half = self.env.params.body_half_extents_m
        k = self.renderer.intrinsics if self.renderer is not None else self.env.intrinsics
        for i, agent in enumerate(self.env.possible_agents):
            color = [*DRONE_COLORS[i % len(DRONE_COLORS)], 255]
            s.log(f"world/drones/{agent}/body", rr.Boxes3D(
                half_sizes=[half], colors=[color], labels=[agent]), static=True)
            s.log(f"world/cameras/{agent}/image", rr.Pinhole(
                image_from_camera=[[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
                resolution=[k.width_px, k.height_px], camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=1.0,
            ), static=True)

    def log_step(self, time_s: float, infos: dict[str, dict[str, Any]] | None = None,
                 plans: dict[str, np.ndarray] | None = None,
                 solve_times_s: dict[str, float] | None = None) -> None:
        """Everything at simulation time `time_s` (s): poses, rails, plans, images, and the
        costs and framing errors of `infos` (the env's per-agent infos; None at reset)."""
        s, env = self.stream, self.env
        world = env.world
        s.set_time(TIMELINE, duration=time_s)
        states = world.drone_states()
        quaternions = [world.client.getBasePositionAndOrientation(uid)[1]
                       for uid in world.drone_body_ids]
        actors = actor_positions(world)
        specs = env.scenario.actors
        if len(specs):
            lengths = np.array([max(a.height_m - 2 * a.radius_m, 0.0) for a in specs])
            s.log("world/actors", rr.Capsules3D(
                lengths=lengths, radii=[a.radius_m for a in specs],
                translations=actors - np.column_stack([np.zeros((len(specs), 2)), lengths / 2]),
                colors=[_rgba(a.color) for a in specs], labels=[a.name for a in specs],
            ))
        for i, agent in enumerate(env.possible_agents):
            s.log(f"world/drones/{agent}", rr.Transform3D(
                translation=states[i, :3], quaternion=rr.Quaternion(xyzw=quaternions[i])))
            rail = env.shot(agent).rail
            if agent not in self._rails or not np.array_equal(self._rails[agent], rail.points):
                self._rails[agent] = np.array(rail.points)
                s.log(f"world/rails/{agent}", rr.LineStrips3D(
                    [rail_samples(rail)], colors=[[*DRONE_COLORS[i % len(DRONE_COLORS)], 255]],
                    radii=0.02))
            plan = (plans or {}).get(agent)
            if plan is not None:
                s.log(f"world/plans/{agent}", rr.LineStrips3D(
                    [plan], colors=[[*DRONE_COLORS[i % len(DRONE_COLORS)], 255]], radii=0.05))
            s.log(f"world/cameras/{agent}", rr.Transform3D(
                translation=world.lens_position(i),
                mat3x3=np.asarray(camera_rotation(states[i])).T))
            if self.renderer is not None:
                rgb = self.renderer.onboard(states, i).rgb
                s.log(f"world/cameras/{agent}/image", rr.EncodedImage(
                    contents=_jpeg(rgb), media_type="image/jpeg"))
        for agent, info in (infos or {}).items():
            for term, value in info["costs"].items():
                s.log(f"costs/{agent}/{term}", rr.Scalars(float(value)))
            metrics = info["metrics"]
            for k, error in enumerate(np.asarray(metrics["framing_error_px"], float)):
                if metrics["framed"][k]:
                    s.log(f"framing_error_px/{agent}/subject_{k}", rr.Scalars(float(error)))
        for agent, seconds in (solve_times_s or {}).items():
            s.log(f"solve_ms/{agent}", rr.Scalars(1e3 * seconds))

    def close(self) -> None:
        """Flush everything to the file and detach the sink."""
        self.stream.flush()
        self.stream.disconnect()
