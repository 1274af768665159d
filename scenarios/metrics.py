"""Episode metrics from the simulator's ground truth, per drone.

`EpisodeRecorder` takes what the env reports each step (`infos[agent]`: true state and
velocity, ground-truth framing metrics, collision events) plus the policy's act time and
stats, and `summary()` reduces it to one flat dict of numbers per drone. Nothing here reads
the policy's belief: framing errors come from the true subject positions projected through
the true camera pose, separations from true positions. Units: px, m, s, ms.

`other_drone_in_image_fraction` is the fraction of steps in which any part of another drone's
bounding sphere is inside the image rectangle (`cinema_env.visibility.sphere_in_image`, from
the true poses) unless segmentation masks were recorded (``--masks``), in which case a drone
counts as seen when any pixel of its body shows in the onboard image.
Occlusion likewise: a framed subject is unoccluded when the segment from the camera to its
centre meets no obstacle (the env's `subject_occluded`), or, with masks, when any pixel of its
body shows; `subject_unoccluded_fraction` is the fraction of steps, over framed subjects.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cinema_env.costs import DRONE_ELLIPSOID, ellipsoid_value
from cinema_env.metrics import framed_values
from controllers.base import FAULT_REASONS

COLLISION_KINDS = ("ground", "obstacle", "actor", "drone")


def _percentile(values: list[float], q: float) -> float:
    finite = [v for v in values if np.isfinite(v)]
    return float(np.percentile(finite, q)) if finite else float("nan")


def _rms(values: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values else float("nan")


@dataclass
class _DroneTrace:
    framing_errors: list[list[float]] = field(default_factory=list)
    in_frame: list[list[bool]] = field(default_factory=list)
    distance_errors: list[list[float]] = field(default_factory=list)
    contour: list[float] = field(default_factory=list)
    lag: list[float] = field(default_factory=list)
    progress: list[float] = field(default_factory=list)
    rail_length: float = 0.0
    subject_distances: list[list[float]] = field(default_factory=list)
    others_in_view: list[bool] = field(default_factory=list)
    unoccluded: list[list[bool]] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)
    velocities: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    collisions: Counter[str] = field(default_factory=Counter)
    fallbacks: int = 0
    fallback_reasons: Counter[str] = field(default_factory=Counter)
    alarms: int = 0
    solve_times_s: list[float] = field(default_factory=list)


class EpisodeRecorder:
    """Accumulates one episode's ground truth for every drone; `summary()` gives the metrics."""

    def __init__(self, agents: list[str], control_dt_s: float) -> None:
        self.agents = list(agents)
        self.control_dt_s = control_dt_s
        self._traces = {a: _DroneTrace() for a in self.agents}
        self.act_times_s: list[float] = []
        self.wall_time_s = 0.0
        self.steps = 0
        self.terminated = False
        self.truncated = False

    def record(
        self,
        actions: dict[str, np.ndarray],
        rewards: dict[str, float],
        infos: dict[str, dict[str, Any]],
        act_time_s: float,
        step_wall_time_s: float,
        stats: dict[str, Any] | None = None,
        masks_in_view: dict[str, bool] | None = None,
        masks_subjects_seen: dict[str, list[bool]] | None = None,
    ) -> None:
        """One control step: the actions taken and what the env reported for them."""
        self.steps += 1
        self.act_times_s.append(act_time_s)
        self.wall_time_s += act_time_s + step_wall_time_s
        for agent, info in infos.items():
            trace = self._traces[agent]
            metrics = info["metrics"]
            trace.framing_errors.append(list(framed_values(metrics, "framing_error_px")))
            trace.in_frame.append(list(np.asarray(metrics["in_frame"], bool)))
            trace.distance_errors.append(list(framed_values(metrics, "distance_error_m")))
            trace.subject_distances.append(list(np.asarray(metrics["subject_distances_m"])))
            trace.contour.append(float(metrics["contour_error_m"]))
            trace.lag.append(float(metrics["lag_error_m"]))
            trace.progress.append(float(info["progress_m"]))
            trace.rail_length = float(metrics["rail_length_m"])
            seen = (
                masks_in_view[agent] if masks_in_view is not None
                else bool(metrics["drones_in_view"])
            )
            trace.others_in_view.append(seen)
            trace.unoccluded.append(
                masks_subjects_seen[agent] if masks_subjects_seen is not None
                else [not b for b in np.asarray(metrics.get("subject_occluded", []), bool)]
            )
            trace.positions.append(np.asarray(info["true_state"][:3], float))
            trace.velocities.append(np.asarray(info["true_velocity"], float))
            trace.actions.append(np.asarray(actions[agent], float))
            trace.rewards.append(float(rewards[agent]))
            for event in info["collisions"]:
                trace.collisions[event.other_kind] += 1
            agent_stats = (stats or {}).get(agent)
            if agent_stats is not None:
                trace.fallbacks += agent_stats.fallback != "none"
                trace.fallback_reasons[agent_stats.fallback_reason] += 1
                trace.alarms += bool(agent_stats.alarm)
                trace.solve_times_s.append(agent_stats.solve_time_s)

    def finish(self, terminated: bool, truncated: bool) -> None:
        """How the episode ended."""
        self.terminated, self.truncated = terminated, truncated

    def summary(self) -> dict[str, dict[str, float]]:
        """Per drone: a flat dict of metrics (see the module docstring for units)."""
        positions = {a: np.array(t.positions) for a, t in self._traces.items()}
        result = {}
        for agent, trace in self._traces.items():
            result[agent] = self._drone_summary(agent, trace, positions)
        return result

    def _drone_summary(
        self, agent: str, trace: _DroneTrace, positions: dict[str, np.ndarray]
    ) -> dict[str, float]:
        dt = self.control_dt_s
        errors = np.array(trace.framing_errors, float)
        framed_columns = ~np.all(np.isnan(errors), axis=0) if errors.size else np.array([])
        in_frame = np.array(trace.in_frame, bool)
        unoccluded = np.array(trace.unoccluded, bool)
        out: dict[str, float] = {}
        all_errors: list[float] = []
        for k in np.flatnonzero(framed_columns):
            column = errors[:, k].tolist()
            all_errors += column
            out[f"framing_error_px_median_s{k}"] = _percentile(column, 50)
            out[f"framing_error_px_p95_s{k}"] = _percentile(column, 95)
            out[f"in_frame_fraction_s{k}"] = float(in_frame[:, k].mean())
            if unoccluded.size:
                out[f"subject_unoccluded_fraction_s{k}"] = float(unoccluded[:, k].mean())
        out["framing_error_px_median"] = _percentile(all_errors, 50)
        out["framing_error_px_p95"] = _percentile(all_errors, 95)
        out["in_frame_fraction"] = (
            float(in_frame[:, framed_columns].mean()) if np.any(framed_columns) else float("nan")
        )
        distance_errors = np.array(trace.distance_errors, float)
        finite = distance_errors[np.isfinite(distance_errors)]
        out["subject_unoccluded_fraction"] = (
            float(unoccluded[:, framed_columns].mean())
            if unoccluded.size and np.any(framed_columns) else float("nan")
        )
        out["distance_error_m_rms"] = _rms(finite.tolist())
        out["contour_error_m_rms"] = _rms(trace.contour)
        out["contour_error_m_max"] = float(np.max(trace.contour)) if trace.contour else np.nan
        out["lag_error_m_rms"] = _rms(trace.lag)
        out["lag_error_m_max"] = float(np.max(np.abs(trace.lag))) if trace.lag else np.nan
        out["progress_m"] = trace.progress[-1] if trace.progress else float("nan")
        out["progress_fraction"] = (
            out["progress_m"] / trace.rail_length if trace.rail_length else float("nan")
        )
        for kind in COLLISION_KINDS:
            out[f"collisions_{kind}"] = float(trace.collisions[kind])
        out["collisions"] = float(sum(trace.collisions.values()))
        own = positions[agent]
        others = [p for a, p in positions.items() if a != agent]
        out["min_drone_separation_m"] = (
            float(min(np.min(np.linalg.norm(own - p, axis=1)) for p in others))
            if others and len(own) else float("nan")
        )
        distances = np.array(trace.subject_distances, float)
        out["min_actor_separation_m"] = float(np.min(distances)) if distances.size else np.nan
        out.update(_keep_out_metrics(own, others, dt))
        out["other_drone_in_image_fraction"] = (
            float(np.mean(trace.others_in_view)) if others and trace.others_in_view else 0.0
        )
        actions = np.array(trace.actions)
        out["control_effort"] = float(np.mean(np.sum(actions**2, axis=1))) if len(actions) else 0.0
        velocities = np.array(trace.velocities)
        jerk = np.diff(velocities, n=2, axis=0) / dt**2 if len(velocities) > 2 else np.zeros((0, 3))
        out["jerk_m_s3_rms"] = _rms(np.linalg.norm(jerk, axis=1).tolist()) if len(jerk) else 0.0
        act_ms = [1e3 * t for t in self.act_times_s]
        out["act_ms_median"] = _percentile(act_ms, 50)
        out["act_ms_p95"] = _percentile(act_ms, 95)
        out["act_ms_max"] = float(np.max(act_ms)) if act_ms else float("nan")
        solve_ms = [1e3 * t for t in trace.solve_times_s]
        out["solve_ms_median"] = _percentile(solve_ms, 50)
        out["solve_ms_p95"] = _percentile(solve_ms, 95)
        out["real_time_factor"] = (
            self.steps * dt / self.wall_time_s if self.wall_time_s > 0 else float("nan")
        )
        out["fallbacks"] = float(trace.fallbacks)
        for reason in FAULT_REASONS:
            out[f"fallbacks_{reason}"] = float(trace.fallback_reasons[reason])
        out["alarms"] = float(trace.alarms)
        out["return"] = float(np.sum(trace.rewards))
        out["steps"] = float(self.steps)
        out["terminated"] = float(self.terminated)
        out["truncated"] = float(self.truncated)
        return out

    def trajectories(self) -> dict[str, list[list[float]]]:
        """Each drone's true positions (steps, 3), world ENU m, for top-view plots."""
        return {a: np.array(t.positions).round(4).tolist() for a, t in self._traces.items()}


def _keep_out_metrics(own: np.ndarray, others: list[np.ndarray], dt: float
                      ) -> dict[str, float]:
    """The smallest drone-drone ellipsoid value (eq. 3) to any other drone over the episode
    (< 1: inside a keep-out region) and the first time (s, after the step) at which the drone
    was outside every other drone's ellipsoid (0 when it never was inside; NaN when never
    outside)."""
    if not others or not len(own):
        return {"min_drone_ellipsoid_value": float("nan"), "keep_out_clear_time_s": float("nan")}
    values = np.array([
        min(ellipsoid_value(p, other[k], DRONE_ELLIPSOID) for other in others)
        for k, p in enumerate(own)
    ])
    clear = np.flatnonzero(values >= 1.0)
    first = float("nan") if clear.size == 0 else float(clear[0] + 1) * dt
    return {
        "min_drone_ellipsoid_value": float(values.min()),
        "keep_out_clear_time_s": 0.0 if values[0] >= 1.0 else first,
    }


TIMING_METRICS = (
    "act_ms_median", "act_ms_p95", "act_ms_max", "solve_ms_median", "solve_ms_p95",
    "real_time_factor", "fallbacks_deadline",
)
"""Wall-clock metrics: they vary run to run; every other metric is a function of the seed
while no solve overruns the MPCC's solve-time budget (a late solve is a "deadline" fallback,
which changes the flight that follows)."""
