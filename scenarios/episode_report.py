"""One figure per run: top view, framing error over time, solve times (PNG and PDF).

`EpisodeLog` collects what `cinema run` sees each control step (true drone and actor positions,
ground-truth framing errors, the live rails, the policy's solve times); `plot_episode` draws
it with matplotlib's Agg backend: the top view (x east, y north, m) with the set's footprint,
every rail a drone flew (earlier versions dotted), the drones' and actors' paths; the framing
error (px, full-resolution image) per drone and framed subject; and per-drone solve times (ms)
when the policy reports them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cinema_env.metrics import framed_values
from cinema_env.overlays import DRONE_COLORS, rail_samples
from cinema_env.scene import Box, Scenario, primitive_obstacles


@dataclass
class EpisodeLog:
    """Per control step: time (s), drone positions (M, 3) and actor positions (K, 3) world ENU
    (m), framing errors (M, K) px (NaN where not framed), solve times (M,) s (NaN: none);
    every distinct rail of each drone as sampled points (n, 3)."""

    agents: list[str]
    actor_names: list[str]
    times_s: list[float] = field(default_factory=list)
    drone_positions: list[np.ndarray] = field(default_factory=list)
    actor_positions: list[np.ndarray] = field(default_factory=list)
    framing_errors_px: list[np.ndarray] = field(default_factory=list)
    solve_times_s: list[np.ndarray] = field(default_factory=list)
    rails: dict[str, list[np.ndarray]] = field(default_factory=dict)
    collisions: int = 0
    _rail_points: dict[str, np.ndarray] = field(default_factory=dict, init=False, repr=False)

    def record(
        self, time_s: float, infos: dict[str, dict[str, Any]], actor_positions: np.ndarray,
        env: Any, stats: dict[str, Any] | None = None,
    ) -> None:
        """One step: the env's `infos`, true actor centres (K, 3), the env (for its live rails)
        and the policy's `last_stats` (objects with ``solve_time_s``), if any."""
        self.times_s.append(time_s)
        self.drone_positions.append(np.array([infos[a]["true_state"][:3] for a in self.agents]))
        self.actor_positions.append(np.asarray(actor_positions, dtype=float).copy())
        self.framing_errors_px.append(
            np.array([framed_values(infos[a]["metrics"], "framing_error_px")
                      for a in self.agents])
        )
        self.solve_times_s.append(np.array([
            getattr((stats or {}).get(a), "solve_time_s", math.nan) for a in self.agents
        ], dtype=float))
        self.collisions += sum(len(infos[a]["collisions"]) for a in self.agents)
        for agent in self.agents:
            rail = env.shot(agent).rail
            last = self._rail_points.get(agent)
            if last is None or not np.array_equal(last, rail.points):
                self._rail_points[agent] = np.array(rail.points)
                self.rails.setdefault(agent, []).append(rail_samples(rail))


def _color(i: int) -> tuple[float, float, float]:
    r, g, b = DRONE_COLORS[i % len(DRONE_COLORS)]
    return (0.8 * r / 255, 0.8 * g / 255, 0.8 * b / 255)


def plot_episode(log: EpisodeLog, scenario: Scenario, path: str | Path, title: str = "") -> (
    list[Path]
):
    """Draw the figure and save it as PNG and PDF beside `path` (its suffix is replaced);
    returns the two paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    fig = plt.figure(figsize=(13, 7), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.1, 1])
    top = fig.add_subplot(grid[:, 0])
    framing = fig.add_subplot(grid[0, 1])
    solve = fig.add_subplot(grid[1, 1], sharex=framing)
    for obstacle in primitive_obstacles(scenario.obstacles):
        if isinstance(obstacle, Box):
            hx, hy, _ = obstacle.half_extents
            c, s = math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)
            corners = [(obstacle.center[0] + c * x - s * y, obstacle.center[1] + s * x + c * y)
                       for x, y in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
            top.add_patch(Polygon(corners, closed=True, color="0.55"))
        else:
            top.add_patch(Circle(obstacle.base_center[:2], obstacle.radius_m, color="0.55"))
    positions = np.array(log.drone_positions)
    actors = np.array(log.actor_positions)
    for k, name in enumerate(log.actor_names):
        color = scenario.actors[k].color[:3]
        top.plot(actors[:, k, 0], actors[:, k, 1], color=color, lw=1.5, label=f"actor {name}")
    for i, agent in enumerate(log.agents):
        color = _color(i)
        rails = log.rails.get(agent, [])
        for n, rail in enumerate(rails):
            last = n == len(rails) - 1
            top.plot(rail[:, 0], rail[:, 1], color=color, lw=1, ls="--" if last else ":",
                     label=f"{agent} rail" if last else None)
        top.plot(positions[:, i, 0], positions[:, i, 1], color=color, lw=2, label=f"{agent}")
        top.plot(*positions[0, i, :2], "o", color=color)
    top.set_aspect("equal")
    top.set_xlabel("x east (m)")
    top.set_ylabel("y north (m)")
    top.set_title("top view: rails (dashed), trajectories (solid), actors")
    top.legend(fontsize=8, loc="best")
    times = np.array(log.times_s)
    errors = np.array(log.framing_errors_px)
    for i, agent in enumerate(log.agents):
        for k, name in enumerate(log.actor_names):
            column = errors[:, i, k]
            if np.any(np.isfinite(column)):
                framing.plot(times, column, color=_color(i), ls="-" if k == 0 else "--",
                             label=f"{agent} / {name}")
    framing.set_ylabel("framing error (px)")
    framing.set_title("framing error vs the live target (NaN: subject not framed)")
    framing.legend(fontsize=8)
    solve_ms = 1e3 * np.array(log.solve_times_s)
    if np.any(np.isfinite(solve_ms)):
        for i, agent in enumerate(log.agents):
            solve.plot(times, solve_ms[:, i], color=_color(i), lw=1, label=agent)
        solve.set_ylabel("solve time (ms)")
        solve.legend(fontsize=8)
    else:
        solve.text(0.5, 0.5, "the policy reports no solve times", ha="center",
                   transform=solve.transAxes)
    solve.set_xlabel("time (s)")
    fig.suptitle(title or f"{scenario.name}: {len(times)} steps, {log.collisions} collision(s)")
    base = Path(path)
    base.parent.mkdir(parents=True, exist_ok=True)
    paths = [base.with_suffix(".png"), base.with_suffix(".pdf")]
    for out in paths:
        fig.savefig(out, dpi=110)
    plt.close(fig)
    return paths
