"""`cinema run` outputs: the video decodes with the expected frames, the rerun recording holds
the expected entities, the report is written; the overlays' cameras match the rendered views."""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import numpy as np
import rerun as rr

from cinema_env.camera import BEBOP2_INTRINSICS
from cinema_env.env import CinemaParallelEnv
from cinema_env.overlays import actor_positions, onboard_view_of, overview_view_of
from cinema_env.render import Renderer
from scenarios.cli import main

WIDTH_PX = 96
STEPS = 12


def test_cinema_run_writes_video_recording_and_report(tmp_path: Path) -> None:
    video, record, report = tmp_path / "v.mp4", tmp_path / "r.rrd", tmp_path / "rep.png"
    code = main([
        "run", "house", "--policy", "heuristic", "--video", str(video), "--record", str(record),
        "--report", str(report), "--width", str(WIDTH_PX), "--record-width", "64",
        "--max-steps", str(STEPS),
    ])
    assert code == 0
    # Frame: overview + 2 onboard views + text panel in a 2 x 2 grid of 96 px wide views
    # whose height keeps the camera's 856:480 aspect ratio: round(480 * 96 / 856) = 54 px.
    view_h = round(BEBOP2_INTRINSICS.height_px * WIDTH_PX / BEBOP2_INTRINSICS.width_px)
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8) for f in reader]
    assert meta["size"] == (2 * WIDTH_PX, 2 * view_h)
    assert meta["codec"] == "h264" and meta["fps"] == 30.0
    assert len(frames) == STEPS
    assert all(f.size == 2 * WIDTH_PX * 2 * view_h * 3 for f in frames)
    assert np.std(frames[-1]) > 10  # an image, not a blank
    store = rr.chunk.RrdReader(record).stream().collect()
    entities = {chunk.entity_path for chunk in store.stream()}
    expected = {
        "/world/obstacles/boxes", "/world/actors", "/world/rails/drone_0",
        "/world/rails/drone_1", "/world/drones/drone_0", "/world/drones/drone_1/body",
        "/world/cameras/drone_0", "/world/cameras/drone_0/image", "/world/cameras/drone_1/image",
        "/costs/drone_0/total", "/costs/drone_1/image", "/framing_error_px/drone_0/subject_0",
    }
    assert expected <= entities
    costs = [c for c in store.stream() if c.entity_path == "/costs/drone_0/total"]
    assert sum(c.num_rows for c in costs) == STEPS
    assert all(c.timeline_names == ["sim_time"] for c in costs)
    for suffix in (".png", ".pdf"):
        assert report.with_suffix(suffix).stat().st_size > 10_000


def test_overlay_cameras_project_onto_the_rendered_bodies() -> None:
    """The overview camera of the overlays renders the very image of `Renderer.overview`, and
    an actor's projected centre lands on that actor's pixels in the overview and onboard (at
    320 px wide, where an actor in the overview of `house` is about 4 px wide)."""
    env = CinemaParallelEnv("house")
    env.reset(seed=0)
    world = env.world
    renderer = Renderer(world, env.intrinsics, 320)
    states = world.drone_states()
    actors = actor_positions(world)
    k = renderer.intrinsics
    overview = renderer.overview(states, actors)
    camera = overview_view_of(states[:, :3], actors, k.width_px, k.height_px)
    np.testing.assert_array_equal(camera.render(world.client), overview.rgb)
    pixels, depth = camera.project(actors)
    for uid, (u, v), d in zip(world.actor_body_ids, pixels, depth, strict=True):
        assert d > 0 and overview.segmentation[int(v), int(u)] == uid
    onboard = onboard_view_of(states[1], world.lens_position(1), k)
    seen = renderer.onboard(states, 1).segmentation
    (u, v), = onboard.project(actors[:1])[0]
    assert seen[int(v), int(u)] == world.actor_body_ids[0]
    env.close()
