"""What feeds the physics each control step: the team's actions and the actors' motion.

`ActionWriter` clips the team's normalised actions and scales them into the World's inputs
(`cinema_env.actions.clipped_inputs`, compiled CasADi); `ActorReader` writes every actor's
position and velocity into the World's actor targets, the scripted walkers' in one compiled
call (`cinema_env.walker_paths.team_walkers`). Both are bound to the caller's arrays, which
they read and write in place. World ENU, SI units.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cinema_env.actions import all_finite, checked_actions, clipped_inputs
from cinema_env.actors import ActorMotion, WaypointWalker
from cinema_env.model import DEFAULT_PARAMS, QuadrotorParams
from cinema_env.symbolic import bound_array
from cinema_env.walker_paths import WalkerLayout, team_walkers


class ActorReader:
    """Every actor's current position and velocity into the caller's arrays.

    positions, velocities: (K, 3) float64 arrays (m and m/s, world), kept alive and in place by
    the caller. Scripted walkers (`WaypointWalker`) are evaluated from their phase tables in
    one compiled call (`cinema_env.walker_paths.team_walkers`; CasADi's virtual machine
    without `native`), the other motions through their `position` and `velocity`.
    """

    def __init__(self, motions: Sequence[ActorMotion], positions: np.ndarray,
                 velocities: np.ndarray, native: bool = True) -> None:
        bound_array(positions, (len(motions), 3), "actor positions")
        bound_array(velocities, (len(motions), 3), "actor velocities")
        self._positions = positions
        self._velocities = velocities
        self._walkers = [m for m in motions if isinstance(m, WaypointWalker)]
        self._rows = [k for k, m in enumerate(motions) if isinstance(m, WaypointWalker)]
        self._others = [(k, m) for k, m in enumerate(motions) if not isinstance(m, WaypointWalker)]
        self._evaluator: Any = None
        if not self._walkers:
            return
        tables = [walker.phase_table() for walker in self._walkers]
        layout = WalkerLayout(tuple(int(t[0]) for t in tables),
                              tuple(walker.loop for walker in self._walkers))
        self._times = np.zeros(len(self._walkers))
        self._evaluator = team_walkers.evaluator(
            self._times, np.concatenate(tables), layout, compiled=native
        )
        self._evaluator.bind("walker_times", self._times)
        self._evaluator.input("walker_tables")[:] = np.concatenate(tables)
        self._direct = self._rows == list(range(len(motions)))
        """All actors are walkers, in order: the outputs are the caller's arrays."""
        if self._direct:
            self._evaluator.bind_output("walker_positions", positions)
            self._evaluator.bind_output("walker_velocities", velocities)

    def read(self) -> None:
        """Write every actor's position and velocity at its current time."""
        if self._evaluator is not None:
            self._times[:] = [walker.time_s for walker in self._walkers]
            self._evaluator.evaluate()
            if not self._direct:
                n = len(self._walkers)
                self._positions[self._rows] = self._evaluator.output(
                    "walker_positions").reshape(n, 3)
                self._velocities[self._rows] = self._evaluator.output(
                    "walker_velocities").reshape(n, 3)
        for k, motion in self._others:
            self._positions[k] = motion.position
            self._velocities[k] = motion.velocity


class ActionWriter:
    """The team's normalised actions, clipped to [-1, 1] and scaled to physical inputs.

    raw, clipped, inputs: (M, 6) contiguous float64 arrays kept alive and in place by the
    caller: `write` reads `raw` (the actions as given), writes `clipped` and `inputs` (the
    physical inputs of `params`), in one compiled call (`cinema_env.actions.clipped_inputs`;
    CasADi's virtual machine without `native`).
    """

    def __init__(self, raw: np.ndarray, clipped: np.ndarray, inputs: np.ndarray,
                 params: QuadrotorParams = DEFAULT_PARAMS, native: bool = True) -> None:
        for array, name in ((raw, "raw actions"), (clipped, "clipped actions"),
                            (inputs, "inputs")):
            bound_array(array, (len(raw), 6), name)
        self._raw = raw
        self._raw_flat = raw.reshape(-1)
        self._check = all_finite.evaluator(raw.T, compiled=native)
        self._check.bind("raw_actions", raw)
        self._finite = self._check.output("finite")
        self._evaluator = clipped_inputs.evaluator(raw.T, params, compiled=native)
        self._evaluator.bind("raw_actions", raw)
        self._evaluator.bind_output("actions", clipped)
        self._evaluator.bind_output("inputs", inputs)

    def write_actions(self, actions: Any, live_agents: Sequence[str],
                      possible_agents: Sequence[str]) -> None:
        """Every live agent's action (a dict: agent name -> six real numbers), clipped and
        scaled (the others' are zero); each must be there and finite
        (`cinema_env.actions.checked_actions`, whose errors name the agent). A refused step
        writes nothing the episode reads.

        The common case (exactly the live agents, all of them, each an array of shape (6,) of
        numbers) is copied in one concatenation and checked for finiteness at once; anything
        else, or a failed check, goes through the per-agent checks.
        """
        if (type(actions) is dict and len(actions) == len(possible_agents)
                and live_agents == possible_agents):
            try:
                given = [actions[agent] for agent in possible_agents]
                for action in given:
                    # (no broadcasting of other shapes into the row; only real numbers)
                    if action.shape != (6,) or action.dtype.kind not in "fiu":
                        break
                else:
                    np.concatenate(given, out=self._raw_flat, casting="same_kind")
                    if self.write():
                        return
            except (KeyError, AttributeError, ValueError, TypeError):
                pass
        self._raw[:] = checked_actions(actions, live_agents, possible_agents)
        self.write()

    def write(self) -> bool:
        """Clip and scale `raw`; False, writing nothing, where any entry is not finite."""
        self._check.evaluate()
        if not self._finite[0]:
            return False
        self._evaluator.evaluate()
        return True

