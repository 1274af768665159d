"""The policy protocol shared by every controller, per-step solver stats and two trivial policies.

A policy maps the per-agent observations of `cinema_env.observation` (agents ``drone_0`` ..
``drone_{M-1}``) to normalised actions a in [-1, 1]^6, float32 (6,), which
`cinema_env.model.action_to_input` maps to physical inputs. Policies see only observations and
the public `Scenario` they were given: never the simulator's state.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from cinema_env.model import (
    DEFAULT_PARAMS,
    GRAVITY_M_S2,
    INPUT_DIM,
    U_PITCH,
    U_ROLL,
    U_VZ,
    QuadrotorParams,
    clip_action,
    input_to_action,
)
from cinema_env.observation import ObservationLayout

Fallback = Literal["none", "shifted", "hover"]
FaultReason = Literal[
    "solver_error", "solver_failed", "non_finite", "deadline", "slack", "policy_error"
]
"""Why an optimising policy's drone did not apply a fresh plan in a step: its solver raised or
returned the wrong shapes; reported failure; answered with a non-finite number (plan or
multipliers); the step's solve-time budget ran out (answer late, or no time left to start);
the plan's ellipsoid slack exceeded the tolerance; or the policy's own step code raised."""
FAULT_REASONS: tuple[FaultReason, ...] = (
    "solver_error", "solver_failed", "non_finite", "deadline", "slack", "policy_error",
)


class Policy(Protocol):
    """Anything that turns observations into actions, agent by agent."""

    def reset(self, seed: int | None = None) -> None:
        """Forget everything about the previous episode; `seed` reseeds random policies."""
        ...

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Normalised action (6,) float32 in [-1, 1] for every agent in `observations`."""
        ...


@dataclass(frozen=True)
class PolicyStats:
    """What an optimising policy reports per agent and step (`last_stats`)."""

    solve_time_s: float
    """Wall time of this agent's solver call(s) in this step (s)."""
    status: str
    """The solver's own status string."""
    max_slack: float
    """Largest ellipsoid slack of the solution (dimensionless, 0 = all constraints met)."""
    fallback: Fallback
    """"none": the fresh plan was applied; "shifted": the previous plan, shifted; "hover":
    the brake-and-hover action."""
    iterations: int
    alarm: bool = False
    """Persistent trouble (several fallbacks in a row or a large slack): a runner may land."""
    fallback_reason: FaultReason | Literal[""] = ""
    """Why a fallback was taken; "" without one."""
    solve_cpu_s: float = 0.0
    """CPU time of the calling thread in this agent's solver call(s) in this step (s): on a
    loaded machine it grows far less than the wall time."""


def velocity_tracking_action(
    velocity_xy: np.ndarray, yaw_rad: float, velocity_xy_ref: np.ndarray, vz_ref_m_s: float,
    gain_per_s: float, params: QuadrotorParams = DEFAULT_PARAMS,
) -> np.ndarray:
    """Normalised action (6,) that steers the world horizontal velocity (2,) towards a reference.

    Inverts the model's level-flight acceleration ``a_body = g [tan pitch, -tan roll]`` for the
    acceleration ``gain (v_ref - v)`` (plus drag compensation); yaw and gimbal rates are zero.
    Clipped to [-1, 1].
    """
    v = np.asarray(velocity_xy, dtype=float)
    accel = gain_per_s * (np.asarray(velocity_xy_ref, dtype=float) - v) + params.drag_per_s * v
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    forward = c * accel[0] + s * accel[1]
    left = -s * accel[0] + c * accel[1]
    u = np.zeros(INPUT_DIM)
    u[U_VZ] = vz_ref_m_s
    u[U_PITCH] = math.atan(forward / GRAVITY_M_S2)
    u[U_ROLL] = math.atan(-left / GRAVITY_M_S2)
    return clip_action(input_to_action(u, params))


def brake_action(
    velocity_xy: np.ndarray, yaw_rad: float, params: QuadrotorParams = DEFAULT_PARAMS,
    gain_per_s: float = 1.5,
) -> np.ndarray:
    """The safe brake-and-hover action (6,): zero vertical speed, tilt against the horizontal
    velocity until level, no yaw or gimbal motion."""
    return velocity_tracking_action(velocity_xy, yaw_rad, np.zeros(2), 0.0, gain_per_s, params)


class HoverPolicy:
    """Every drone brakes to a hover where it is (level, zero vertical speed)."""

    def __init__(self, n_subjects: int, n_drones: int, params: QuadrotorParams = DEFAULT_PARAMS):
        self.layout = ObservationLayout(n_subjects, n_drones)
        self.params = params

    def reset(self, seed: int | None = None) -> None:
        """Stateless: nothing to forget."""

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        actions = {}
        for agent, obs in observations.items():
            fields = self.layout.split(obs)
            yaw = float(fields["attitude"][2])
            actions[agent] = brake_action(fields["velocity"][:2], yaw, self.params).astype(
                np.float32
            )
        return actions


class RandomPolicy:
    """Uniform random actions in [-1, 1]^6, reproducible from a seed."""

    def __init__(self, seed: int | None = None) -> None:
        self._seed = seed
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(self._seed if seed is None else seed)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            agent: self._rng.uniform(-1.0, 1.0, INPUT_DIM).astype(np.float32)
            for agent in observations
        }


class FixedLens:
    """`policy` (one that never zooms) flying a shot whose drones may zoom: each zooming
    drone's action gets a zero zoom rate appended (its lens stays at the shot's start
    factor). Everything else (`last_stats`, `plans`, ...) is the wrapped policy's."""

    def __init__(self, policy: Any, zooming_agents: Iterable[str]) -> None:
        self.policy = policy
        self.zooming_agents = frozenset(zooming_agents)

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        actions = self.policy.act(observations)
        return {
            agent: np.append(action, 0.0).astype(np.float32)
            if agent in self.zooming_agents else action
            for agent, action in actions.items()
        }

    def __getattr__(self, name: str) -> Any:
        if name == "policy":  # (not set yet, as while unpickling)
            raise AttributeError(name)
        return getattr(self.policy, name)
