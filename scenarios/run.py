"""Fly one episode of a shot with a policy; write its video, rerun recording and report.

``cinema run SCENARIO --policy NAME [--video out.mp4] [--record out.rrd] [--report out.png]``

The video is a real-time cut: one frame per control step at fps = the shot's control rate, each
frame the overview (rails, planned horizons) and every drone's onboard view (framing targets,
subject projections) of `cinema_env.overlays.ShotFrames`, encoded with libx264 by
imageio-ffmpeg. The recording is `cinema_env.recording.EpisodeRecording`; the report is
`scenarios.episode_report.plot_episode` (PNG and PDF). The policy is flown through a
`cinema_env.director.Director`; with ``--gui`` (a display is needed) PyBullet's GUI shows the
set and its sliders and keys direct the shot live (`cinema_env.director_gui.GuiControls`).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from scenarios.cli_options import (
    CommandError,
    add_progress,
    add_trusted,
    check_policies,
    int_at_least,
    progress_enabled,
    require,
)
from scenarios.policies import POLICY_NAMES

if TYPE_CHECKING:
    import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema run``."""
    parser.add_argument("scenario", help="library shot name or YAML path (e.g. house)")
    parser.add_argument("--policy", default="mpcc",
                        help=f"one of {', '.join(POLICY_NAMES)} or rl:PATH")
    parser.add_argument("--video", type=Path, help="write the director's cut to this .mp4")
    parser.add_argument("--record", type=Path, help="write a rerun recording to this .rrd")
    parser.add_argument("--report", type=Path, help="write the episode figure (.png and .pdf)")
    parser.add_argument("--seed", type=int, default=0, help="seed of noise and random actors")
    parser.add_argument("--width", type=int_at_least(16), default=320,
                        help="width of each view in the video (px)")
    parser.add_argument("--record-width", type=int_at_least(0), default=160,
                        help="width of the onboard images in the recording (px, 0: none)")
    parser.add_argument("--max-steps", type=int_at_least(1),
                        help="stop after this many control steps")
    parser.add_argument("--gui", action="store_true",
                        help="PyBullet GUI with the director's sliders (needs a display)")
    add_trusted(parser)
    add_progress(parser)


def required_modules(args: argparse.Namespace) -> list[str]:
    """The optional modules the requested outputs need (see `cli_options.EXTRA_OF_MODULE`)."""
    return [module for wanted, module in ((args.video, "imageio_ffmpeg"),
                                          (args.record, "rerun"), (args.report, "matplotlib"))
            if wanted is not None]


class VideoWriter:
    """An H.264 (libx264, yuv420p) .mp4 at `fps` frames per second; frames are padded with
    black to even sizes, as yuv420p needs."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = path
        self.fps = fps
        self.frames = 0
        self._writer: Any = None

    def append(self, frame: np.ndarray) -> None:
        """Add one uint8 (H, W, 3) frame (every frame must have the first one's size)."""
        import numpy as np

        h, w, _ = frame.shape
        padded = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)))
        if self._writer is None:
            import imageio_ffmpeg

            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = imageio_ffmpeg.write_frames(
                str(self.path), (padded.shape[1], padded.shape[0]), fps=self.fps,
                codec="libx264", macro_block_size=2, ffmpeg_log_level="error",
            )
            self._writer.send(None)
        self._writer.send(np.ascontiguousarray(padded))
        self.frames += 1

    def close(self) -> None:
        """Finish the file."""
        if self._writer is not None:
            self._writer.close()


def _panel_lines(time_s: float, policy_name: str, agents: list[str],
                 infos: dict[str, dict[str, Any]], stats: dict[str, Any]) -> list[str]:
    import numpy as np

    lines = [f"t = {time_s:5.2f} s   policy {policy_name}"]
    for agent in agents:
        metrics = infos[agent]["metrics"]
        errors = np.asarray(metrics["framing_error_px"], float)[metrics["framed"]]
        shown = ", ".join(f"{e:4.0f}" for e in errors)
        solve = getattr(stats.get(agent), "solve_time_s", math.nan)
        lines.append(f"{agent}: framing err {shown} px")
        if math.isfinite(solve):
            lines.append(f"   solve {1e3 * solve:5.1f} ms")
        lines.append(f"   cost {infos[agent]['costs']['total']:7.2f}")
    return lines


def _shown(value: float, digits: int, unit: str) -> str:
    """A summary number with its unit, or "n/a" where the episode gives none (a lone drone's
    separation, a policy without solves, no framed subject)."""
    return f"{value:.{digits}f} {unit}" if math.isfinite(value) else "n/a"


def _size(path: Path) -> str:
    return f"{path} ({path.stat().st_size / 1e6:.2f} MB)"


def run(args: argparse.Namespace) -> int:
    """Fly the episode and write the requested outputs; 0 on success, 2 on bad arguments."""
    require(required_modules(args), "the requested outputs")
    check_policies([args.policy], POLICY_NAMES, args.trusted)
    import pybullet
    from tqdm import tqdm

    from cinema_env.director import Director
    from cinema_env.director_gui import GuiControls
    from cinema_env.env import CinemaParallelEnv
    from cinema_env.overlays import ShotFrames, actor_positions
    from cinema_env.shotfile import load
    from scenarios.episode_report import EpisodeLog, plot_episode
    from scenarios.metrics import EpisodeRecorder
    from scenarios.policies import make_policy

    try:
        scenario = load(args.scenario)
        policy = make_policy(args.policy, scenario, args.seed, trusted=args.trusted)
    except (ValueError, FileNotFoundError) as error:
        raise CommandError(str(error)) from None
    env = CinemaParallelEnv(
        scenario, render_mode="human" if args.gui else None, render_width_px=args.width
    )
    director = Director(env, policy)
    observations, _ = director.reset(args.seed)
    gui = None
    if args.gui and env.world.client.getConnectionInfo()["connectionMethod"] == pybullet.GUI:
        gui = GuiControls(director)
    frames = ShotFrames(env, args.width, policy) if args.video else None
    video = VideoWriter(args.video, scenario.control_hz) if args.video else None
    recording = None
    if args.record:
        from cinema_env.recording import EpisodeRecording

        recording = EpisodeRecording(args.record, env, args.record_width)
        recording.log_step(0.0)
    log = EpisodeLog(list(env.possible_agents), [a.name for a in scenario.actors])
    metrics = EpisodeRecorder(env.possible_agents, env.control_dt_s)
    total = round(scenario.duration_s * scenario.control_hz)
    if args.max_steps is not None:
        total = min(total, args.max_steps)
    started = time.perf_counter()
    terminated = truncated = False
    bar = tqdm(total=total, desc=f"{scenario.name}/{args.policy}", unit="step",
               disable=not progress_enabled(args))
    for _ in range(total):
        if gui is not None:
            gui.poll()
        t0 = time.perf_counter()
        observations, rewards, terminations, truncations, infos = director.step(observations)
        t1 = time.perf_counter()
        stats = getattr(policy, "last_stats", None) or {}
        metrics.record(director.last_actions, rewards, infos, t1 - t0, 0.0, stats)
        log.record(director.time_s, infos, actor_positions(env.world), env, stats)
        if video is not None and frames is not None:
            lines = _panel_lines(director.time_s, args.policy, env.possible_agents, infos, stats)
            video.append(frames.frame(lines))
        if recording is not None:
            plans = policy.plans() if hasattr(policy, "plans") else None
            solve = {a: s.solve_time_s for a, s in stats.items()}
            recording.log_step(director.time_s, infos, plans, solve)
        if gui is not None:
            time.sleep(max(0.0, env.control_dt_s - (time.perf_counter() - t0)))
        terminated = any(terminations.values())
        truncated = any(truncations.values())
        bar.update()
        if not env.agents:
            break
    bar.close()
    metrics.finish(terminated, truncated)
    wall = time.perf_counter() - started
    if video is not None:
        video.close()
    if recording is not None:
        recording.close()
    env.close()
    print(f"{scenario.name} / {args.policy}: {metrics.steps} steps = "
          f"{metrics.steps * env.control_dt_s:.2f} s simulated in {wall:.1f} s wall; "
          f"{log.collisions} collision(s){' (terminated)' if terminated else ''}")
    for agent, summary in metrics.summary().items():
        parts = [
            f"framing error median {_shown(summary['framing_error_px_median'], 1, 'px')}, "
            f"p95 {_shown(summary['framing_error_px_p95'], 1, 'px')}",
            f"min drone separation {_shown(summary['min_drone_separation_m'], 2, 'm')}",
            f"solve median {_shown(summary['solve_ms_median'], 1, 'ms')}",
        ]
        print(f"  {agent}: " + "; ".join(parts))
    if video is not None:
        print(f"video: {_size(args.video)}, {video.frames} frames at {video.fps:g} fps")
    if recording is not None:
        print(f"recording: {_size(args.record)}")
    if args.report:
        for path in plot_episode(log, scenario, args.report, f"{scenario.name} / {args.policy}"):
            print(f"report: {_size(path)}")
    return 0
