"""`CinemaParallelEnv`: the PettingZoo multi-drone cinematography environment.

One agent per camera drone (`drone_0 … drone_{M-1}`). Each control step the policy gives every
drone a normalised action a in [-1, 1]^6 (`cinema_env.model.action_to_input` maps it to the
piloting command), with a seventh entry, the zoom rate, for a drone whose shot zooms
(`cinema_env.zoom`: its costs, metrics, observation and onboard view use the live
intrinsics); the PyBullet world runs its firmware-like inner loops for `scenario.substeps`
physics steps; mocap-like noisy actor measurements feed one constant-velocity
Kalman filter per actor; every drone gets the observation of `cinema_env.observation`.

Reward of drone i = -(stage cost + input cost + occlusion cost) of docs/math.md, evaluated on
the simulated (true) state with `cinema_env.costs.stage_cost_terms` — the very function the
MPCC minimises — clipped at `CostWeights.step_cost_bound` B per step, minus
`CostWeights.collision_penalty` on a step with a real collision or a flight out of the volume,
and, on a step that ends the take early, minus B times the control steps it loses, for every
drone (`cinema_env.team_reward.take_rewards`): ending a take early never pays. Progress along
the rail is measured at the closest point theta* (so the lag error is zero except beyond the
rail's ends) and theta_dot is the rate of theta*.

Episodes end for every drone at once: terminated when any drone touches the ground, an
obstacle, an actor or another drone, or leaves the flight volume (a crash ruins the take);
truncated at `scenario.duration_s` (and `infos[agent]["TimeLimit.truncated"]` says so, for
SB3-style bootstrapping).

Infos hold no NaN, so two equal episodes give infos that compare equal (PettingZoo's and
Gymnasium's checkers compare them). After `reset`, ``infos[agent]`` is ``{"progress_m": θ*}``;
after `step` it holds (world ENU, SI units; K subjects, arrays fresh every step):

- ``progress_m``: θ* (m along the rail), in the same place as after `reset`;
- ``costs``: every term of the stage and input cost (`cinema_env.costs.COST_TERM_NAMES`);
- ``metrics``: ``framed`` (K,) bool, the subjects this drone's shot frames;
  ``framing_error_px`` (K,) and ``distance_error_m`` (K,), the pixel distance of each subject
  from its target pixel and its distance minus the target distance, **0.0 for a subject that
  is not framed** (read them where ``framed``); ``in_frame`` (K,) bool, the subject projects
  into the image; ``subject_distances_m`` (K,); ``contour_error_m``, ``lag_error_m`` and
  ``rail_length_m``; ``drones_in_view``, the names of the other drones inside the view cone;
- ``collisions`` (this drone's `CollisionEvent`s), ``left_volume``, ``true_state`` (10,),
  ``true_velocity`` (3,), ``time_s``, ``TimeLimit.truncated``;
- ``zoom``: the camera's zoom factor after the step (`cinema_env.zoom`; 1.0 for a fixed lens);
- ``truth``: what the reward was computed from, for analysis, as plain floats and nested
  lists or tuples (``np.asarray`` gives the arrays): ``subjects_m`` (K, 3) the subjects' true
  positions, ``rail_point_m`` and ``rail_tangent`` (3,) s(θ*) and s'(θ*), ``theta_dot_m_s``
  the rate of θ*, ``targets`` (5, K) the framing targets as `cinema_env.costs.targets_array`
  lays them out ([u px, v px, distance m, image weight, distance weight] per subject),
  ``weights`` the `CostWeights`, ``beta``, ``action`` (6,) the clipped normalised action and
  ``zoom_action`` its clipped zoom rate (0.0 for a fixed lens).
  ``subjects_m`` is one list shared by every agent's infos of a step.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from cinema_env.actors import make_actor_motion
from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.costs import DEFAULT_WEIGHTS, CostWeights
from cinema_env.model import DEFAULT_PARAMS, QuadrotorParams
from cinema_env.observation import ObservationLayout, agent_names
from cinema_env.scene import FramingTarget, Scenario
from cinema_env.shot_tracker import ShotState
from cinema_env.sim import World
from cinema_env.sim.contacts import CollisionEvent
from cinema_env.team_reward import take_rewards
from cinema_env.team_step import TeamStep

_LOG = logging.getLogger(__name__)

DEFAULT_SCENARIO = "house"
"""The library shot used when an env is made with no scenario: two drones, two actors."""


def resolve_scenario(scenario: str | Path | Scenario | None) -> Scenario:
    """A Scenario from a library name, a YAML path, a Scenario, or None (the default shot)."""
    if isinstance(scenario, Scenario):
        return scenario
    from cinema_env.shotfile import load  # pydantic and the YAML reader load on first use

    return load(DEFAULT_SCENARIO if scenario is None else scenario)


def _has_display() -> bool:
    """False on a headless Linux machine, where PyBullet's GUI would abort the process.

    There "human" rendering falls back to DIRECT mode with a log line (not a warning, so API
    checkers that turn warnings into errors still pass).
    """
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        _LOG.warning("no display: render_mode='human' runs without PyBullet's GUI")
        return False
    return True


class CinemaParallelEnv(ParallelEnv):
    """Multi-drone cinematography in PyBullet, one PettingZoo agent per camera drone.

    scenario: a library name, a YAML path or a `Scenario` (default: the two-drone house shot).
    render_mode: None, "rgb_array" (an overview tiled with every onboard view) or "human"
    (PyBullet's GUI). weights: the cost weights of reward and planner. render_width_px: the
    width of each onboard view in rendered frames.

    The stages of a control step (actions into the World's inputs, the actors, the physics,
    the shot tracker's events, the step kernel's observation, the compiled reward and the
    infos) run in `cinema_env.team_step.TeamStep`; this class gives them the PettingZoo API.
    docs/design/architecture.md draws the data path.
    """

    metadata: dict[str, Any] = {
        "name": "cinema_v0", "render_modes": ["human", "rgb_array"], "render_fps": 30,
    }

    def __init__(
        self,
        scenario: str | Path | Scenario | None = None,
        render_mode: str | None = None,
        weights: CostWeights = DEFAULT_WEIGHTS,
        intrinsics: Intrinsics = BEBOP2_INTRINSICS,
        params: QuadrotorParams = DEFAULT_PARAMS,
        render_width_px: int = 320,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.scenario = resolve_scenario(scenario)
        self.render_mode = render_mode
        self.weights = weights
        self.intrinsics = intrinsics
        self.params = params
        self.render_width_px = render_width_px
        self.metadata = {**self.metadata, "render_fps": self.scenario.control_hz}
        n_drones = len(self.scenario.drones)
        self.possible_agents = agent_names(n_drones)
        self.agents: list[str] = []
        self.layout = ObservationLayout(len(self.scenario.actors), n_drones)
        self._team = TeamStep(self.scenario, weights, intrinsics, params,
                              gui=render_mode == "human" and _has_display())
        """The stages of a control step on the World's, the tracker's and the reward's arrays."""
        zoom = self._team.zoom
        self.agent_layouts = {
            a: ObservationLayout(len(self.scenario.actors), n_drones, enabled)
            for a, enabled in zip(self.possible_agents, zoom.enabled, strict=True)
        }
        """Each agent's observation layout: `layout`, with the zoom field where it zooms."""
        self._observation_spaces = {a: lay.space() for a, lay in self.agent_layouts.items()}
        self._action_spaces = {
            a: gymnasium.spaces.Box(-1.0, 1.0, shape=(zoom.action_size(i),), dtype=np.float32)
            for i, a in enumerate(self.possible_agents)
        }
        self.control_dt_s = 1.0 / self.scenario.control_hz
        self._take_steps = math.ceil((self.scenario.duration_s - 1e-9) / self.control_dt_s)
        """The control steps of a whole take."""
        self._rng = np.random.default_rng()
        self._step_count = 0
        self._renderer: Any = None
        self._copied_note = ""
        """Why `step` needs a reset besides a finished episode (a mid-episode copy)."""

    # -- spaces --------------------------------------------------------------------------------

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The float32 Box of `cinema_env.observation` (the same object on every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """Box(-1, 1, (6,), float32): [vz, roll, pitch, yaw rate, gimbal pitch rate, gimbal
        yaw rate] as fractions of the model's limits; (7,) with the normalised zoom rate
        last for a drone whose shot zooms (`cinema_env.zoom`)."""
        return self._action_spaces[agent]

    # -- lifecycle -----------------------------------------------------------------------------

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start the shot again; `seed` fixes sensor noise and random actors."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        observations, progress = self._team.reset(self._rng)
        self._step_count = 0
        self.agents = list(self.possible_agents)
        self._copied_note = ""
        infos = {a: {"progress_m": progress[i]} for i, a in enumerate(self.agents)}
        return observations, infos

    def step(self, actions: dict[str, np.ndarray]) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance one control step with every live agent's normalised action."""
        if not self.agents:
            raise RuntimeError(
                self._copied_note or "step() called on a finished episode: call reset() first"
            )
        agents = self.agents
        time_s = (self._step_count + 1) * self.control_dt_s
        observations, contacts, left_volume = self._team.advance(actions, agents, time_s)
        self._step_count += 1
        crashed = bool(contacts.events) or any(left_volume)
        out_of_time = time_s >= self.scenario.duration_s - 1e-9
        truncated = out_of_time and not crashed
        infos = self._team.infos(contacts, left_volume, agents, time_s, truncated)
        weights = self.weights
        rewards = take_rewards(infos, crashed, self._steps_left(), weights.collision_penalty,
                               weights.step_cost_bound)
        terminations = dict.fromkeys(agents, crashed)
        truncations = dict.fromkeys(agents, truncated)
        if crashed or out_of_time:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        """Release the PyBullet client (a later reset creates a new one)."""
        self._team.close()

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the simulation's live state: a copy (pickle, deepcopy) is an env
        with the same scenario, settings and random generator that needs a `reset()`."""
        state = self.__dict__.copy()
        if self.agents:
            state["agents"] = []
            state["_copied_note"] = _COPIED_MID_EPISODE
        state["_renderer"] = None
        return state

    # -- live edits (the director's handles) ---------------------------------------------------

    def set_rail(self, agent: str, points: np.ndarray | Sequence[Sequence[float]]) -> None:
        """Replace a drone's rail (world points, m); theta* is re-projected onto the new rail.
        A subject-relative rail becomes this world rail until the next reset."""
        i = self._index(agent)
        tracker = self._team.tracker
        tracker.set_rail(i, points, tracker.kernel.states[i, :3])

    def set_framing(self, agent: str, framing: Sequence[FramingTarget]) -> None:
        """Replace a drone's framing targets (pixel, distance, subjects, weights)."""
        self._team.tracker.set_framing(self._index(agent), framing)

    def set_beta(self, agent: str, beta: float) -> None:
        """Switch a drone's rail progress weight beta (0: subject-driven, > 0: advance)."""
        self._team.tracker.set_beta(self._index(agent), beta)

    def set_weights(self, agent: str, weights: CostWeights) -> None:
        """Replace a drone's cost weights (reward and, through the policy, the planner)."""
        self._team.tracker.set_weights(self._index(agent), weights)

    def shot(self, agent: str) -> ShotState:
        """A copy of a drone's live shot (rail, beta, framing, weights)."""
        return copy.copy(self._team.tracker.shots[self._index(agent)])

    # -- rendering -----------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        """rgb_array: uint8 (H, W, 3), the overview beside every drone's onboard view; "human":
        None (PyBullet's GUI shows the world); no render mode: None, without a warning."""
        if self.render_mode is None:
            return None
        if self.render_mode == "human":
            return None
        from cinema_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self._team.world, self.intrinsics, self.render_width_px)
        team = self._team
        return self._renderer.frame(team.states, team.world.actor_targets, team.zoom.factors)

    @property
    def zoom_factors(self) -> np.ndarray:
        """(M,) every camera's zoom factor now (`cinema_env.zoom`; 1 for a fixed lens), a copy."""
        return self._team.zoom.factors.copy()

    @property
    def world(self) -> World:
        """The PyBullet world (for renderers and metrics; policies must not read it)."""
        return self._team.world

    # -- bookkeeping ----------------------------------------------------------------------------

    def _index(self, agent: str) -> int:
        if agent not in self.possible_agents:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        if not self._team.tracker.shots or not self._team.tracker.bound:
            raise RuntimeError(self._copied_note or "live edits need a reset() first")
        return self.possible_agents.index(agent)

    def _steps_left(self) -> int:
        """Control steps of the take after the current one."""
        return max(0, self._take_steps - self._step_count)


_COPIED_MID_EPISODE = (
    "this env was copied (pickle or deepcopy) mid-episode; a copy keeps the scenario, the "
    "settings and the random generator but not the simulation's state: call reset() first"
)


def parallel_env(scenario: str | Path | Scenario | None = None, **kwargs: Any) -> CinemaParallelEnv:
    """The PettingZoo parallel env (PettingZoo module convention)."""
    return CinemaParallelEnv(scenario, **kwargs)


def env(scenario: str | Path | Scenario | None = None, **kwargs: Any) -> Any:
    """The PettingZoo AEC form of the env, via PettingZoo's parallel-to-AEC wrapper."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(CinemaParallelEnv(scenario, **kwargs))


__all__ = [
    "CinemaParallelEnv", "CollisionEvent", "ShotState", "env", "make_actor_motion",
    "parallel_env",
]
