"""`TeamArrays`: every per-team buffer of the step pipeline, owned in one place by name.

The step kernel's compiled functions (CasADi's generated code and `rails_native.c`) read and
write these arrays in place; each is bound to a compiled function by the function's argument
name (`bind_by_name`), never by position. Shapes for M drones, K subjects, F noisy own-state
fields and A look-aheads (world ENU, SI units; every array contiguous float64):

- inputs: ``states`` (M, 10) model-layout states, ``velocities`` (M, 3) linear velocities,
  ``measurements`` (K, 3) subject positions (true ones, with simulated noise added, or
  measured), ``fresh`` (K,) 1.0 where a measurement is new since the last step, ``zooms``
  (M,) the cameras' zoom factors (1 = widest);
- noise: ``draws`` every standard normal draw of a step: ``subject_draws`` (K or 0, 3), then
  ``own_draws`` (M, F, 3) (views of ``draws``); ``noise_stds`` (F,) the own-state stds;
- subject filters: ``filter_states`` (K, 6) (p, v), ``filter_covariances`` (K, 3) per-axis
  (var p, cov p-v, var v), their next values ``next_filter_states``,
  ``next_filter_covariances``; ``filter_constants`` (3,) q, r and the simulated subject
  noise std; ``dt_powers`` (4,) the step dt (s) and dt^2, dt^3, dt^4;
- rails: ``thetas``, ``theta_dots``, ``left_volume`` (M,); ``points``, ``tangents`` (M, 3) and
  ``lookahead`` (M, 3 A) the rail frames at theta*; ``lengths``, ``betas`` (M,); ``framing``
  (M, TARGET_SIZE K); ``rail_params`` (M, RAIL_PARAM_SIZE); ``windows``, ``stale`` (M,) the
  solver-window keys; ``volume`` (6,) the flight volume's corners; ``constants``
  (`rails_native.RAIL_CONSTANTS`); ``ahead`` (A,) the look-ahead distances (m);
- outputs: ``observations`` (M, size) every drone's observation (float64, cast to float32
  on return) at ``time_remaining`` (1,) s.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from cinema_env.costs import TARGET_SIZE
from cinema_env.model import STATE_DIM
from cinema_env.observation import LOOKAHEAD_M, ObservationLayout
from cinema_env.rails import RAIL_PARAM_SIZE
from cinema_env.rails_native import RAIL_CONSTANTS
from cinema_env.symbolic import bound_array

BOUND_NAMES = ("states", "velocities", "measurements", "zooms")
"""The arrays a caller may give (such as a World's live arrays) instead of the team's own."""


class TeamArrays:
    """The team's named buffers (see the module docstring) for `layout` (M drones, K
    subjects), `n_noisy` noisy own-state fields and `subject_noise` (simulated subject noise
    drawn or not); `given` arrays of `BOUND_NAMES` are used in place (kept alive by the
    caller)."""

    def __init__(self, layout: ObservationLayout, n_noisy: int, subject_noise: bool,
                 given: Mapping[str, np.ndarray | None] | None = None) -> None:
        m, k = layout.n_drones, layout.n_subjects
        supplied = dict(given or {})
        unknown = set(supplied) - set(BOUND_NAMES)
        if unknown:
            raise ValueError(f"only {BOUND_NAMES} can be given, got {sorted(unknown)}")

        def bound(name: str, shape: tuple[int, ...]) -> np.ndarray:
            array = supplied.get(name)
            return np.zeros(shape) if array is None else bound_array(array, shape, name)

        self.states = bound("states", (m, STATE_DIM))
        self.velocities = bound("velocities", (m, 3))
        self.measurements = bound("measurements", (k, 3))
        self.zooms = bound("zooms", (m,))
        if supplied.get("zooms") is None:
            self.zooms[:] = 1.0
        self.fresh = np.ones(k)
        noisy_subjects = k if subject_noise else 0
        self.draws = np.zeros(3 * noisy_subjects + 3 * m * n_noisy)
        self.subject_draws = self.draws[: 3 * noisy_subjects].reshape(noisy_subjects, 3)
        self.own_draws = self.draws[3 * noisy_subjects :].reshape(m, n_noisy, 3)
        self.noise_stds = np.zeros(n_noisy)
        self.filter_states = np.zeros((k, 6))
        self.filter_covariances = np.zeros((k, 3))
        self.next_filter_states = np.zeros((k, 6))
        self.next_filter_covariances = np.zeros((k, 3))
        self.filter_constants = np.zeros(3)
        self.dt_powers = np.zeros(4)
        self.thetas = np.zeros(m)
        self.theta_dots = np.zeros(m)
        self.left_volume = np.zeros(m)
        self.points = np.zeros((m, 3))
        self.tangents = np.zeros((m, 3))
        self.lookahead = np.zeros((m, 3 * len(LOOKAHEAD_M)))
        self.lengths = np.zeros(m)
        self.betas = np.zeros(m)
        self.framing = np.zeros((m, TARGET_SIZE * k))
        self.rail_params = np.zeros((m, RAIL_PARAM_SIZE))
        self.windows = np.full(m, np.nan)
        self.stale = np.zeros(m)
        self.volume = np.zeros(6)
        self.constants = np.zeros(len(RAIL_CONSTANTS))
        self.ahead = np.array(LOOKAHEAD_M, dtype=float)
        self.observations = np.zeros((m, layout.size))
        self.time_remaining = np.zeros(1)

    def array(self, name: str) -> np.ndarray:
        """The buffer called `name` (KeyError naming the known ones otherwise)."""
        value = self.__dict__.get(name)
        if not isinstance(value, np.ndarray) or name.startswith("_"):
            raise KeyError(f"no team array {name!r}; the team arrays are {self.names()}")
        return value

    def names(self) -> list[str]:
        """The names of every buffer."""
        return [name for name, value in self.__dict__.items()
                if isinstance(value, np.ndarray) and not name.startswith("_")]


def bind_by_name(evaluator: Any, arrays: TeamArrays) -> None:
    """Bind every input and output of a compiled `dual` evaluator to the team array of the
    same name (each input and output must have one)."""
    function = evaluator.function
    for name in function.name_in():
        evaluator.bind(name, arrays.array(name))
    for name in function.name_out():
        evaluator.bind_output(name, arrays.array(name))
