"""Which plans a drone may fly while a keep-out constraint is violated, and when to alarm.

A plan's slacks zeta_k (dimensionless, one per stage: the stage's largest violation of its
keep-out rows, `controllers.mpcc_problem`) say how deep inside a drone-drone or drone-subject
ellipsoid or an obstacle's clearance it plans to be at t + (k + 1) dt. A drone that is already
inside (two drones started too close, an actor walking into it) cannot have a plan with zero
slack: judging plans by the horizon's worst slack throws away exactly the plans that lead out.
So `SlackMonitor.judge` accepts a plan when

* its first `judged_stages` slacks are all within `tolerance`, or
* it leads out: its slacks do not grow over the judged stages, its first slack is no deeper
  than the last accepted plan's first slack plus `tolerance`, and it is within `tolerance` by
  `recovery_s`.

`SlackMonitor.update` raises the alarm only when the trouble persists: `alarm_after` control
steps in a row of fallbacks, or of accepted plans still deeper than `alarm_slack` that did not
get shallower, or a drone still inside after `max_inside_s`. The MPCC's policy owns one monitor
per drone and reports its alarm in `last_stats`; the simulation suite counts it and the
hardware runner lands the drone on it, so both run this logic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SlackRules:
    """The thresholds of `SlackMonitor` (slacks dimensionless, times in s, steps counted)."""

    tolerance: float = 0.3
    """Slack a plan may carry in its judged stages (about 0.14 m inside a drone ellipsoid)."""
    alarm_slack: float = 0.6
    """A first-stage slack above this that does not shrink counts as trouble."""
    alarm_after: int = 5
    """Control steps of trouble in a row that raise the alarm."""
    judged_stages: int = 3
    """Leading stages whose slack decides (the rest of the horizon is planned again)."""
    recovery_s: float = 1.0
    """A plan that leads out must be within `tolerance` by this time ahead."""
    max_inside_s: float = 2.0
    """Still deeper than `tolerance` after this long inside raises the alarm."""
    shrink: float = 0.01
    """Least decrease of the first-stage slack per control step that counts as progress."""

    def __post_init__(self) -> None:
        for name in ("tolerance", "alarm_slack", "recovery_s", "max_inside_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SlackRules.{name} must be > 0, got {getattr(self, name)}")
        if self.alarm_after < 1 or self.judged_stages < 1:
            raise ValueError("SlackRules.alarm_after and judged_stages must be >= 1")


class SlackMonitor:
    """One drone's plan judge and alarm (see the module docstring); `dt_s` is the planning
    step of the slacks, `control_period_s` the time between two calls of `update`."""

    def __init__(self, rules: SlackRules, dt_s: float, control_period_s: float) -> None:
        self.rules, self.dt_s, self.control_period_s = rules, dt_s, control_period_s
        self.reset()

    def reset(self) -> None:
        """Forget the previous episode."""
        self._last_first: float | None = None
        self._fallback_streak = 0
        self._stuck_streak = 0
        self._inside_steps = 0

    @property
    def inside(self) -> bool:
        """True while the last accepted plan still started deeper than the tolerance."""
        return self._inside_steps > 0

    def judge(self, slacks: np.ndarray) -> bool:
        """Whether a plan with these stage slacks (N,) may be flown."""
        rules = self.rules
        slacks = np.asarray(slacks, dtype=float).ravel()
        if slacks.size == 0:
            return True
        if not np.all(np.isfinite(slacks)):
            return False
        judged = slacks[: rules.judged_stages]
        if np.max(judged) <= rules.tolerance:
            return True
        growing = np.any(np.diff(judged) > 1e-6)
        reference = self._last_first
        deeper = reference is not None and judged[0] > reference + rules.tolerance
        out_by = max(1, int(np.ceil(rules.recovery_s / self.dt_s - 1e-9)))
        gets_out = bool(np.min(slacks[:out_by]) <= rules.tolerance)
        return not growing and not deeper and gets_out

    def update(self, accepted: bool, slacks: np.ndarray) -> bool:
        """Record one control step (the plan flown was accepted or a fallback); the alarm."""
        rules = self.rules
        if not accepted:
            self._fallback_streak += 1
            if self._inside_steps:
                self._inside_steps += 1
        else:
            self._fallback_streak = 0
            first = float(np.asarray(slacks, dtype=float).ravel()[0]) if np.size(slacks) else 0.0
            shrinking = self._last_first is not None and first < self._last_first - rules.shrink
            stuck = first > rules.alarm_slack and not shrinking
            self._stuck_streak = self._stuck_streak + 1 if stuck else 0
            self._inside_steps = self._inside_steps + 1 if first > rules.tolerance else 0
            self._last_first = first
        inside_s = self._inside_steps * self.control_period_s
        return (
            self._fallback_streak >= rules.alarm_after
            or self._stuck_streak >= rules.alarm_after
            or inside_s > rules.max_inside_s
        )
