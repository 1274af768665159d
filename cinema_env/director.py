"""The director's tools: live edits of a running shot, scheduled edits and an operator override.

`Director` wraps a `CinemaParallelEnv` (and optionally the policy flying it). Its edits change
the framing targets (pixel, distance, subject focus), the rail progress weight beta, the cost
weights and the rail (move one waypoint, or replace it) while an episode runs. Rail, framing and
beta live in the env, which hands them to every policy through the observation, so any policy
(MPCC, heuristic, RL) follows them at its next step, one control period after the edit. Cost
weights are not in the observation: they go to the env (the reward) and to the policy's
``weights`` attribute when it has one (`controllers.mpcc.MPCCPolicy` packs them into its
solver's parameter vector every step, so nothing is rebuilt).

`OperatorOverride` is the refinement the paper's expert operator asked for: a yaw rate and a
gimbal pitch rate added on top of the policy's action, blended, rate- and slew-limited. It
never touches vz, roll or pitch, which carry the policy's collision avoidance; see
`OperatorOverride.apply` for why that keeps avoidance intact (yaw rotates the direction of the
tilt, which is compensated).

`cinema_env.director_gui.GuiControls` drives the same API from PyBullet's GUI (debug sliders
and keys) in ``render_mode="human"``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from cinema_env.costs import CostWeights
from cinema_env.env import CinemaParallelEnv
from cinema_env.model import (
    DEFAULT_PARAMS,
    U_GIMBAL_PITCH_RATE,
    U_PITCH,
    U_ROLL,
    U_YAW_RATE,
    QuadrotorParams,
    action_to_input,
    clip_action,
    input_to_action,
)
from cinema_env.scene import FramingTarget

Edit = Callable[["Director"], None]
"""A scheduled edit: called with the director at its time (e.g. ``lambda d: d.set_beta(...)``)."""


class DirectorError(ValueError):
    """An edit that cannot be applied; the message names the field and the value."""


@dataclass(frozen=True)
class OverrideLimits:
    """How much of the operator's stick reaches the drone.

    `blend` scales the operator's rates (0: ignored, 1: added in full). The blended rates are
    clipped to `max_yaw_rate_rad_s` and `max_gimbal_pitch_rate_rad_s` (rad/s), and the applied
    override changes by at most `max_slew_rad_s2` (rad/s^2), so a stick jerk ramps in smoothly.
    The sum of policy and override is finally clipped to the model's rate limits.
    """

    blend: float = 1.0
    max_yaw_rate_rad_s: float = math.radians(45.0)
    max_gimbal_pitch_rate_rad_s: float = math.radians(30.0)
    max_slew_rad_s2: float = math.radians(180.0)

    def __post_init__(self) -> None:
        if not 0.0 <= self.blend <= 1.0:
            raise DirectorError(f"OverrideLimits.blend must lie in [0, 1], got {self.blend!r}")
        for name in ("max_yaw_rate_rad_s", "max_gimbal_pitch_rate_rad_s", "max_slew_rad_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise DirectorError(f"OverrideLimits.{name} must be finite and >= 0, got {value!r}")


class OperatorOverride:
    """The operator's yaw-rate and gimbal-pitch-rate refinements, per drone, on top of a policy.

    `command` sets a drone's stick (rad/s); `apply` adds the blended, limited override to the
    policy's normalised actions each control step of `control_dt_s` seconds.
    """

    def __init__(
        self, agents: Sequence[str], control_dt_s: float, limits: OverrideLimits | None = None,
        params: QuadrotorParams = DEFAULT_PARAMS,
    ) -> None:
        self.agents = list(agents)
        self.control_dt_s = control_dt_s
        self.limits = OverrideLimits() if limits is None else limits
        self.params = params
        self._stick = {a: np.zeros(2) for a in self.agents}
        self._applied = {a: np.zeros(2) for a in self.agents}

    def command(
        self, agent: str, yaw_rate_rad_s: float = 0.0, gimbal_pitch_rate_rad_s: float = 0.0
    ) -> None:
        """Hold the operator's stick of `agent`: yaw rate (rad/s, positive = counter-clockwise
        seen from above) and gimbal pitch rate (rad/s, positive = tilting down)."""
        stick = np.array([yaw_rate_rad_s, gimbal_pitch_rate_rad_s], dtype=float)
        if agent not in self._stick:
            raise DirectorError(f"unknown agent {agent!r}; agents are {self.agents}")
        if not np.all(np.isfinite(stick)):
            raise DirectorError(f"override rates of {agent!r} must be finite, got {stick.tolist()}")
        self._stick[agent] = stick

    def release(self) -> None:
        """Let go of every stick (the applied override ramps back to zero)."""
        for stick in self._stick.values():
            stick[:] = 0.0

    def reset(self) -> None:
        """Sticks released and the applied override zeroed at once (a new episode)."""
        self.release()
        for applied in self._applied.values():
            applied[:] = 0.0

    def stick(self, agent: str) -> np.ndarray:
        """The operator's stick (2,) of `agent` as held now: yaw rate and gimbal pitch rate
        (rad/s), before blending and limits."""
        return self._stick[agent].copy()

    def applied(self, agent: str) -> np.ndarray:
        """The override (2,) applied at the last step: yaw rate and gimbal pitch rate (rad/s)."""
        return self._applied[agent].copy()

    def apply(self, actions: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The policy's normalised actions (6,) with the override added, float32.

        Only yaw rate and gimbal pitch rate change. Why avoidance still holds: in the model
        (docs/math.md) position and velocity depend on vz and on the tilt, i.e. on roll and pitch,
        rotated into the world by the yaw; the gimbal is a camera-only state and the yaw rate
        enters only through that rotation. An extra yaw rate d would turn the world direction
        of the policy's tilt by d t during the step, so the tilt command (tan pitch, -tan roll)
        (forward, left in the body) is turned by -d dt / 2 (the mean extra yaw over the control
        period dt): the world-frame acceleration the policy asked for is kept to first order.
        The next step the policy sees the true yaw and plans from it, so the error does not
        accumulate. Tilts are clipped to the model's box afterwards, as any action is.
        """
        limits = self.limits
        bound = np.array([limits.max_yaw_rate_rad_s, limits.max_gimbal_pitch_rate_rad_s])
        max_step = limits.max_slew_rad_s2 * self.control_dt_s
        result = {}
        for agent, action in actions.items():
            target = np.clip(limits.blend * self._stick[agent], -bound, bound)
            applied = self._applied[agent]
            applied += np.clip(target - applied, -max_step, max_step)
            result[agent] = self._refined(np.asarray(action, dtype=float), applied)
        return result

    def _refined(self, action: np.ndarray, override: np.ndarray) -> np.ndarray:
        p = self.params
        u = action_to_input(clip_action(action), p)
        yaw_rate = float(np.clip(u[U_YAW_RATE] + override[0], -p.max_yaw_rate_rad_s,
                                 p.max_yaw_rate_rad_s))
        extra_yaw = yaw_rate - u[U_YAW_RATE]
        u[U_YAW_RATE] = yaw_rate
        u[U_GIMBAL_PITCH_RATE] = np.clip(
            u[U_GIMBAL_PITCH_RATE] + override[1], -p.max_gimbal_rate_rad_s, p.max_gimbal_rate_rad_s
        )
        turn = -extra_yaw * self.control_dt_s / 2
        forward, left = math.tan(u[U_PITCH]), -math.tan(u[U_ROLL])
        c, s = math.cos(turn), math.sin(turn)
        u[U_PITCH] = math.atan(c * forward - s * left)
        u[U_ROLL] = -math.atan(s * forward + c * left)
        return clip_action(input_to_action(u, p)).astype(np.float32)


class Director:
    """Live direction of a running episode of `env`, flown by `policy` (optional).

    Edits take agent names (``drone_<i>``) and act at once on the env's live shot; policies
    see them in the next observation. `at` schedules edits at simulation times (s); `step`
    applies the due ones, asks the policy, adds the operator override and steps the env.
    """

    def __init__(
        self, env: CinemaParallelEnv, policy: Any = None,
        override: OperatorOverride | None = None,
    ) -> None:
        self.env = env
        self.policy = policy
        self.override = override or OperatorOverride(
            env.possible_agents, env.control_dt_s, params=env.params
        )
        self._schedule: list[tuple[float, int, Edit]] = []
        self._next = 0
        self._steps = 0
        self._waypoints: dict[str, np.ndarray] = {}
        self.last_actions: dict[str, np.ndarray] = {}
        """The actions (normalised, override included) of the last `step`."""

    # -- the episode ----------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Simulation time of the current observation (s since reset)."""
        return self._steps * self.env.control_dt_s

    def reset(self, seed: int | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset env, policy and override; the schedule is armed again from time 0."""
        observations, infos = self.env.reset(seed=seed)
        if self.policy is not None:
            self.policy.reset(seed)
        self.override.reset()
        self._steps, self._next = 0, 0
        self._waypoints = {
            a: np.array(self.env.shot(a).rail.points) for a in self.env.possible_agents
        }
        self.apply_due()
        return observations, infos

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The policy's actions for `observations` with the operator override added."""
        if self.policy is None:
            raise DirectorError("Director.act needs a policy: Director(env, policy)")
        return self.override.apply(self.policy.act(observations))

    def step(self, observations: dict[str, np.ndarray]) -> tuple[Any, Any, Any, Any, Any]:
        """One control step: act on `observations`, step the env, apply the edits now due.

        Returns what `env.step` returns.
        """
        self.last_actions = self.act(observations)
        result = self.env.step(self.last_actions)
        self._steps += 1
        self.apply_due()
        return result

    # -- scheduling -----------------------------------------------------------------------------

    def at(self, time_s: float, edit: Edit) -> None:
        """Run `edit(self)` once the simulation reaches `time_s` (s); same-time edits keep
        their order."""
        if not (math.isfinite(time_s) and time_s >= 0):
            raise DirectorError(f"edit time must be finite and >= 0, got {time_s!r}")
        if time_s < self.time_s - 1e-9:
            raise DirectorError(f"edit time {time_s} s lies before the current {self.time_s} s")
        entry = (float(time_s), len(self._schedule), edit)
        index = bisect.bisect(self._schedule, entry[:2], lo=self._next, key=lambda e: e[:2])
        self._schedule.insert(index, entry)

    def apply_due(self) -> int:
        """Run every scheduled edit whose time has come; how many ran."""
        ran = 0
        while self._next < len(self._schedule) and (
            self._schedule[self._next][0] <= self.time_s + 1e-9
        ):
            edit = self._schedule[self._next][2]
            self._next += 1
            edit(self)
            ran += 1
        return ran

    # -- framing --------------------------------------------------------------------------------

    def set_framing(self, agent: str, targets: Sequence[FramingTarget]) -> None:
        """Replace `agent`'s framing targets (validated: subject, pixel in the image, distance)."""
        for target in targets:
            self._check_target(target)
        self.env.set_framing(agent, tuple(targets))

    def set_target_pixel(self, agent: str, subject: int, pixel: Sequence[float]) -> None:
        """Move the target pixel (u, v) of `subject` in `agent`'s image (px, full resolution)."""
        u, v = (float(c) for c in pixel)
        self._replace_target(agent, subject, pixel=(u, v))

    def set_target_distance(self, agent: str, subject: int, distance_m: float) -> None:
        """Change the desired camera-to-`subject` distance of `agent` (m)."""
        self._replace_target(agent, subject, distance_m=float(distance_m))

    def focus(
        self, agent: str, subjects: int | Sequence[int],
        pixels: Sequence[Sequence[float]] | None = None, distance_m: float | None = None,
    ) -> None:
        """Frame only `subjects` (a refocus). Pixels default to the current first target's
        pixel for one subject, or points spread across the image's middle row for several;
        the distance defaults to the current first target's."""
        chosen = [subjects] if isinstance(subjects, int) else list(subjects)
        if not chosen:
            raise DirectorError("focus needs at least one subject")
        current = self.env.shot(agent).framing
        k = self.env.intrinsics
        if pixels is None:
            if len(chosen) == 1 and current:
                pixels = [current[0].pixel]
            else:
                pixels = [
                    (k.width_px * (n + 1) / (len(chosen) + 1), k.cy) for n in range(len(chosen))
                ]
        if len(pixels) != len(chosen):
            raise DirectorError(f"focus got {len(pixels)} pixels for {len(chosen)} subjects")
        distance = distance_m if distance_m is not None else (
            current[0].distance_m if current else 5.0
        )
        self.set_framing(
            agent,
            [
                FramingTarget(s, (float(p[0]), float(p[1])), float(distance))
                for s, p in zip(chosen, pixels, strict=True)
            ],
        )

    # -- beta, weights, rail --------------------------------------------------------------------

    def set_beta(self, agent: str, beta: float) -> None:
        """Rail progress weight of `agent` (0: subject-driven; > 0: advance along the rail)."""
        self.env.set_beta(agent, beta)

    def set_weights(self, weights: CostWeights, agents: Sequence[str] | None = None) -> None:
        """New cost weights for `agents` (default: every drone): the env's reward and, when
        the policy has a ``weights`` attribute (the MPCC), its planner, without a rebuild.

        The MPCC plans every drone with one weight set, so with such a policy an edit must
        cover every drone.
        """
        chosen = list(self.env.possible_agents if agents is None else agents)
        planner = self.policy is not None and hasattr(self.policy, "weights")
        if planner and set(chosen) != set(self.env.possible_agents):
            raise DirectorError(
                f"{type(self.policy).__name__} plans every drone with one CostWeights: "
                f"set weights for all agents, not {chosen}"
            )
        for agent in chosen:
            self.env.set_weights(agent, weights)
        if planner:
            self.policy.weights = weights

    def update_weights(self, agents: Sequence[str] | None = None, **changes: float) -> None:
        """Change some cost weights by name (e.g. ``image_x=200.0``); see `set_weights`."""
        chosen = list(self.env.possible_agents if agents is None else agents)
        try:
            weights = self.env.shot(chosen[0]).weights.replace(**changes)
        except ValueError as error:
            raise DirectorError(str(error)) from error
        self.set_weights(weights, chosen)

    def rail_waypoints(self, agent: str) -> np.ndarray:
        """The waypoints (n, 3) of `agent`'s live rail (world ENU, m)."""
        return self._waypoints[agent].copy()

    def set_rail(self, agent: str, points: np.ndarray | Sequence[Sequence[float]]) -> None:
        """Replace `agent`'s rail by a curve through `points` (n, 3) world ENU (m)."""
        array = np.asarray(points, dtype=float)
        if array.ndim != 2 or array.shape[1] != 3 or len(array) < 2:
            raise DirectorError(f"rail points must be an (n >= 2, 3) array, got {array.shape}")
        volume = self.env.scenario.flight_volume
        outside = [p.tolist() for p in array if not volume.contains(p)]
        if outside:
            raise DirectorError(f"rail waypoints {outside} lie outside the flight volume")
        self.env.set_rail(agent, array)
        self._waypoints[agent] = array.copy()

    def move_waypoint(self, agent: str, index: int, point: Sequence[float]) -> None:
        """Move waypoint `index` of `agent`'s rail to `point` (3,) world ENU (m)."""
        waypoints = self._waypoints[agent].copy()
        if not -len(waypoints) <= index < len(waypoints):
            raise DirectorError(f"waypoint index {index} out of range for {len(waypoints)} points")
        waypoints[index] = np.asarray(point, dtype=float)
        self.set_rail(agent, waypoints)

    # -- internals ------------------------------------------------------------------------------

    def _check_target(self, target: FramingTarget) -> None:
        n_subjects = len(self.env.scenario.actors)
        k = self.env.intrinsics
        u, v = target.pixel
        if not 0 <= target.subject < n_subjects:
            raise DirectorError(f"subject must lie in [0, {n_subjects}), got {target.subject}")
        if not (0 <= u <= k.width_px and 0 <= v <= k.height_px):
            raise DirectorError(
                f"pixel {target.pixel} lies outside the {k.width_px} x {k.height_px} image"
            )
        if not (math.isfinite(target.distance_m) and target.distance_m > 0):
            raise DirectorError(f"distance_m must be finite and > 0, got {target.distance_m!r}")

    def _replace_target(self, agent: str, subject: int, **changes: Any) -> None:
        framing = list(self.env.shot(agent).framing)
        matches = [n for n, t in enumerate(framing) if t.subject == subject]
        if not matches:
            framed = [t.subject for t in framing]
            raise DirectorError(
                f"{agent} frames subjects {framed}, not {subject}: use focus() to add it"
            )
        for n in matches:
            framing[n] = replace(framing[n], **changes)
        self.set_framing(agent, framing)
