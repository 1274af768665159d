"""The env's checks of a step's actions: every refusal names the agent and the entry.

A step takes a mapping from agent name to that drone's normalised action: six real numbers
(`cinema_env.model.INPUT_NAMES`: vz, roll_cmd, pitch_cmd, yaw_rate, gimbal_pitch_rate,
gimbal_yaw_rate, fractions of the model's limits; values outside [-1, 1] are clipped later).
Integers and floats of any width are numbers; booleans, strings (numeric or not), bytes,
complex numbers, None and other objects are not (TypeError); a wrong shape, a missing or
unknown agent, NaN or an infinity is a ValueError.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from cinema_env.model import INPUT_DIM, INPUT_NAMES, QuadrotorParams, action_to_input
from cinema_env.symbolic import dual

ACTION_OUTPUTS = ("actions", "inputs")
"""The names of `clipped_inputs`' outputs."""
_REAL_KINDS = "fiu"
"""numpy dtype kinds of real numbers: float, signed and unsigned integer."""


def checked_actions(
    actions: Any, live_agents: Sequence[str], possible_agents: Sequence[str]
) -> np.ndarray:
    """(M, 6) float64: the live agents' actions in `possible_agents`' order, zero for the
    others; TypeError or ValueError naming the agent (and entry) at the first problem."""
    if not isinstance(actions, Mapping):
        raise TypeError(
            f"actions must be a dict of agent name -> action of {INPUT_DIM} numbers, got "
            f"{_kind(actions)}"
        )
    array = np.zeros((len(possible_agents), INPUT_DIM))
    for agent in live_agents:
        if agent not in actions:
            raise ValueError(f"missing action for agent {agent!r}")
        array[possible_agents.index(agent)] = checked_action(agent, actions[agent])
    unknown = [a for a in actions if a not in possible_agents]
    if unknown:
        shown = sorted(repr(a)[:40] for a in unknown[:5])
        raise ValueError(
            f"actions for unknown agents {', '.join(shown)}; agents are {list(possible_agents)}"
        )
    return array


def checked_action(agent: str, value: Any) -> np.ndarray:
    """`value` as a (6,) float64 array of finite numbers, or the error naming `agent`."""
    label = f"action for {agent!r}"
    if value is None:
        raise TypeError(f"{label} is None, not {INPUT_DIM} numbers")
    if isinstance(value, str | bytes):
        raise TypeError(f"{label} is {_kind(value)}, not {INPUT_DIM} numbers")
    if isinstance(value, list | tuple):  # (numpy would read True as 1)
        for k, entry in enumerate(value[:INPUT_DIM]):
            if isinstance(entry, bool | np.bool_):
                raise TypeError(f"{label} entry {k} ({INPUT_NAMES[k]}) is a bool, not a number")
    try:
        array = np.asarray(value)
    except (ValueError, TypeError) as error:  # ragged nested lists and the like
        raise ValueError(f"{label} is not an array of numbers: {error}") from None
    if array.shape == () and array.dtype.kind == "O":  # a generator, a dict, an object
        raise TypeError(f"{label} is {_kind(value)}, not {INPUT_DIM} numbers")
    if array.shape != (INPUT_DIM,):
        raise ValueError(f"{label} must have shape ({INPUT_DIM},), got {array.shape}")
    if array.dtype.kind == "O":
        array = _object_entries(label, array)
    elif array.dtype.kind not in _REAL_KINDS:
        raise TypeError(
            f"{label} holds {array.dtype} values (such as {repr(array.flat[0].item())[:40]}), "
            "not real numbers"
        )
    numbers_ = array.astype(float)
    bad = np.flatnonzero(~np.isfinite(numbers_))
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"{label} entry {k} ({INPUT_NAMES[k]}) is {numbers_[k]}: actions must be finite"
        )
    return numbers_


def _object_entries(label: str, array: np.ndarray) -> np.ndarray:
    """An object array's entries as floats, each a real number (not a bool), or TypeError."""
    out = np.empty(INPUT_DIM)
    for k, entry in enumerate(array.tolist()):
        if isinstance(entry, bool) or not isinstance(entry, numbers.Real):
            raise TypeError(
                f"{label} entry {k} ({INPUT_NAMES[k]}) is {_kind(entry)}, not a real number"
            )
        try:
            out[k] = float(entry)
        except OverflowError:
            out[k] = np.inf
    return out


def _kind(value: Any) -> str:
    """What `value` is, in bounded words (its type and, for arrays, shape)."""
    if isinstance(value, np.ndarray):
        return f"a {value.dtype} array of shape {value.shape}"
    if isinstance(value, str | bytes):
        return f"of type {type(value).__name__}, length {len(value)}: {value[:20]!r}"
    return f"of type {type(value).__name__}"


@dual(outputs=("finite",))
def all_finite(raw_actions: ca.SX) -> ca.SX:
    """1 where every entry of raw_actions is a finite number, else 0 (NaN and infinities)."""
    finite = ca.SX(1)
    for value in ca.vertsplit(ca.vec(raw_actions)):
        finite = ca.logic_and(finite, ca.fabs(value) < math.inf)
    return finite


@dual(outputs=ACTION_OUTPUTS)
def clipped_inputs(raw_actions: ca.SX, params: QuadrotorParams) -> tuple[ca.SX, ca.SX]:
    """The team's normalised actions raw_actions (6, M) clipped to [-1, 1] (6, M), and the
    physical inputs (6, M) they map to (`cinema_env.model.action_to_input`)."""
    clipped = ca.fmin(ca.fmax(raw_actions, -1.0), 1.0)
    n = raw_actions.shape[1]
    inputs = ca.horzcat(*(action_to_input(clipped[:, j], params) for j in range(n)))
    return clipped, inputs if n else ca.SX(INPUT_DIM, 0)
