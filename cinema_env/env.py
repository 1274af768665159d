"""`CinemaParallelEnv`: the PettingZoo multi-drone cinematography environment.

One agent per camera drone (`drone_0 … drone_{M-1}`). Each control step the policy gives every
drone a normalised action a in [-1, 1]^6 (`cinema_env.model.action_to_input` maps it to the
piloting command); the PyBullet world runs its firmware-like inner loops for
`scenario.substeps` physics steps; mocap-like noisy actor measurements feed one constant-velocity
Kalman filter per actor; every drone gets the observation of `cinema_env.observation`. Where the
shot gives the drones' pose noise, the observation holds the drone-state estimate of
`cinema_env.drone_estimator` (the reward, the infos and the termination use the true state);
subject-relative rails (`cinema_env.subject_rails`) are re-placed before every control step
from the subjects' estimates of the last observation.

Reward of drone i = -(stage cost + input cost) of docs/math.md, evaluated on the simulated (true)
state with `cinema_env.costs.stage_cost_terms` — the very function the MPCC minimises — minus
`CostWeights.collision_penalty` on a step with a real collision or a flight out of the
volume. Progress along the rail is measured at the closest point theta* (so the lag error is
zero except beyond the rail's ends) and theta_dot is the rate of theta*.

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
- ``truth``: what the reward was computed from, for analysis, as plain floats and nested
  lists or tuples (``np.asarray`` gives the arrays): ``subjects_m`` (K, 3) the subjects' true
  positions, ``rail_point_m`` and ``rail_tangent`` (3,) s(θ*) and s'(θ*), ``theta_dot_m_s``
  the rate of θ*, ``targets`` (5, K) the framing targets as `cinema_env.costs.targets_array`
  lays them out ([u px, v px, distance m, image weight, distance weight] per subject),
  ``weights`` the `CostWeights`, ``beta`` and ``action`` (6,) the clipped normalised action.
  ``subjects_m`` is one list shared by every agent's infos of a step.
"""

from __future__ import annotations

import copy
import logging
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import compress, starmap
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from cinema_env.actions import checked_actions
from cinema_env.actors import (
    RANDOM_WALK_CLEARANCE_M,
    ActorMotion,
    RandomWalker,
    WaypointWalker,
)
from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.costs import (
    DEFAULT_WEIGHTS,
    TARGET_SIZE,
    WEIGHT_SIZE,
    CostWeights,
    cost_terms_dict,
    targets_array,
)
from cinema_env.drone_estimator import SimulatedDronePoses
from cinema_env.model import DEFAULT_PARAMS, QuadrotorParams, hover_state
from cinema_env.observation import ObservationLayout, agent_names
from cinema_env.obstacles import obstacle_rows
from cinema_env.occlusion import TeamOcclusion
from cinema_env.rails import VirtualRail
from cinema_env.reward import team_step_terms
from cinema_env.scene import (
    ActorSpec,
    BetaChange,
    FramingChange,
    FramingTarget,
    RailChange,
    RandomMotion,
    Scenario,
    primitive_obstacles,
)
from cinema_env.sim import World
from cinema_env.sim.contacts import CollisionEvent
from cinema_env.step_kernel import (
    ActionWriter,
    ActorReader,
    KernelInputs,
    KernelSetup,
    StepKernel,
    make_step_kernel,
)
from cinema_env.subject_rails import (
    SubjectRailTracker,
    move_subject_rails,
    subject_estimates,
)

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


def make_actor_motion(spec: ActorSpec, scenario: Scenario, seed: int) -> ActorMotion:
    """The seeded motion generator of an actor (random walks avoid the scenario's obstacles)."""
    motion = spec.motion
    if isinstance(motion, RandomMotion):
        obstacles = primitive_obstacles(scenario.obstacles)
        margin = spec.radius_m + RANDOM_WALK_CLEARANCE_M

        def blocked(xy: np.ndarray) -> bool:
            return any(o.contains_xy(xy, margin) for o in obstacles)

        try:
            return RandomWalker(
                motion.region_min_xy, motion.region_max_xy, motion.speed_m_s, seed=seed,
                blocked=blocked, height_m=spec.height_m / 2, start_xy=motion.start_xy,
            )
        except ValueError as error:
            raise ValueError(f"actor {spec.name!r}: {error}") from None
    return WaypointWalker(
        np.asarray(motion.waypoints, dtype=float), motion.speeds_m_s, motion.pauses_s,
        loop=motion.loop, start_time_s=motion.start_time_s, height_m=spec.height_m / 2,
    )


@dataclass
class ShotState:
    """A drone's live shot: rail, beta, framing targets and weights (editable mid-episode)."""

    rail: VirtualRail
    beta: float
    framing: tuple[FramingTarget, ...]
    targets: np.ndarray
    weights: CostWeights
    weights_vector: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.weights_vector = self.weights.vector()


class CinemaParallelEnv(ParallelEnv):
    """Multi-drone cinematography in PyBullet, one PettingZoo agent per camera drone.

    scenario: a library name, a YAML path or a `Scenario` (default: the two-drone house shot).
    render_mode: None, "rgb_array" (an overview tiled with every onboard view) or "human"
    (PyBullet's GUI). weights: the cost weights of reward and planner. render_width_px: the
    width of each onboard view in rendered frames.
    """

    metadata = {"name": "cinema_v0", "render_modes": ["human", "rgb_array"], "render_fps": 30}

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
        n_drones, n_subjects = len(self.scenario.drones), len(self.scenario.actors)
        self.possible_agents = agent_names(n_drones)
        self.agents: list[str] = []
        self.layout = ObservationLayout(n_subjects, n_drones)
        self._observation_spaces = {a: self.layout.space() for a in self.possible_agents}
        self._action_spaces = {
            a: gymnasium.spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
            for a in self.possible_agents
        }
        self.control_dt_s = 1.0 / self.scenario.control_hz
        self._world = World(self.scenario, params, gui=render_mode == "human" and _has_display())
        self._rng = np.random.default_rng()
        self._motions: list[ActorMotion] = []
        self._shots: list[ShotState] = []
        self._events: list[Any] = []
        self._step_count = 0
        self._subjects_true = self._world.actor_targets
        """(K,3) the actors' true positions (m, world): the World's actor targets, which the
        actor reader fills before each step and which hold the actors' current positions
        after it."""
        self._subject_velocities = self._world.actor_target_velocities
        """(K,3) the actors' true velocities (m/s, world), likewise the World's."""
        self._states = np.zeros((n_drones, 10))
        self._velocities = np.zeros((n_drones, 3))
        self._raw_actions = np.zeros((n_drones, 6))
        """The actions as given (M,6), stacked for the action writer."""
        self._raw_flat = self._raw_actions.reshape(-1)
        """The same numbers as one flat view, made once."""
        self._actions = np.zeros((n_drones, 6))
        """The clipped normalised actions (M,6) of the last step (read by the reward)."""
        self._action_writer: ActionWriter | None = None
        """Clips `_raw_actions` into `_actions` and the World's inputs (made on reset)."""
        self._renderer: Any = None
        self._occlusion = TeamOcclusion(obstacle_rows(self.scenario.obstacles))
        """The occlusion cost and test against every obstacle (`cinema_env.occlusion`)."""
        self._team_evaluator: Any = None
        self._team_outputs: tuple[np.ndarray, ...] = ()
        """The evaluator's outputs as (M, rows) views."""
        self._actor_reader: ActorReader | None = None
        """Reads the actors' positions and velocities (made with the motions; not pickled)."""
        self._kernel: StepKernel | None = None
        """Filters, theta*, observations after the physics (made on reset, in C where it
        builds: `cinema_env.step_kernel`)."""
        self._scenario_rails: list[VirtualRail] = []
        """The scenario's own rails, built on the first reset and shared by later ones."""
        self._team_constants: np.ndarray | None = None
        """(M, 3, K) bool: False where a shot does not frame a subject in its framing and
        distance error rows, True elsewhere (where the evaluator's subject metrics are kept), with
        the evaluator's inputs of targets, weights and betas written and
        `_team_target_rows`, `_team_framed` made; None after an edit."""
        self._team_target_rows: list[tuple[tuple[float, ...], ...]] = []
        """Per drone, its shot's `targets_array` (TARGET_SIZE, K) as nested tuples: the
        infos' truth entry (immutable, so shared by every step's infos without a copy)."""
        self._team_framed = np.zeros((n_drones, n_subjects), dtype=bool)
        """(M, K): the subjects each shot frames (a positive image weight)."""
        self._other_names = [
            [agent for j, agent in enumerate(self.possible_agents) if j != i]
            for i in range(n_drones)
        ]
        """Row i: the agent names of the drones other than i, in order."""
        self._kernel_setup = KernelSetup.for_scenario(self.scenario)
        noise = self.scenario.sensor_noise
        self._drone_poses = (
            SimulatedDronePoses(n_drones, noise) if noise.drone_poses_noisy else None
        )
        """Noisy poses and the drone-state estimate the step kernel reads as the drones'
        states (`cinema_env.drone_estimator`); None for noise-free poses (the true states)."""
        self._subject_rails = SubjectRailTracker(
            [d.shot.subject_rail for d in self.scenario.drones]
        )
        """The shots' subject-relative rails (`cinema_env.subject_rails`), re-placed before
        every control step from the subjects' estimates in the last observation."""
        self._estimates = np.zeros((n_subjects, 6))
        """The subjects' Kalman estimates (K, 6) of the last observation."""
        self._copied_note = ""
        """Why `step` needs a reset besides a finished episode (a mid-episode copy)."""

    # -- spaces --------------------------------------------------------------------------------

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The float32 Box of `cinema_env.observation` (the same object on every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """Box(-1, 1, (6,), float32): [vz, roll, pitch, yaw rate, gimbal pitch rate, gimbal
        yaw rate] as fractions of the model's limits."""
        return self._action_spaces[agent]

    # -- lifecycle -----------------------------------------------------------------------------

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start the shot again; `seed` fixes sensor noise and random actors."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        scenario = self.scenario
        actor_seeds = self._rng.integers(0, 2**31 - 1, size=len(scenario.actors)).tolist()
        if self._motions:
            for motion, s in zip(self._motions, actor_seeds, strict=True):
                motion.reset(s)
        else:
            self._motions = [
                make_actor_motion(spec, scenario, s)
                for spec, s in zip(scenario.actors, actor_seeds, strict=True)
            ]
            self._actor_reader = None
        n_subjects = len(scenario.actors)
        if not self._scenario_rails:
            self._scenario_rails = [
                VirtualRail(np.asarray(d.shot.rail_points)) for d in scenario.drones
            ]
        self._shots = [
            ShotState(
                rail, d.shot.beta, d.shot.framing, targets_array(d.shot.framing, n_subjects),
                self.weights.with_visibility(d.shot.visibility),
            )
            for d, rail in zip(scenario.drones, self._scenario_rails, strict=True)
        ]
        self._team_constants = None
        world = self._world
        if self._kernel is None:
            poses = self._drone_poses
            self._kernel = make_step_kernel(self._kernel_setup, inputs=KernelInputs(
                world.live_states if poses is None else poses.states,
                world.live_velocities if poses is None else poses.velocities,
                self._subjects_true,
            ))
            self._team_evaluator = None  # it reads the kernel's arrays: bind it to the new one
        if self._action_writer is None:
            self._action_writer = ActionWriter(
                self.params.input_scale, self._raw_actions, self._actions, world.inputs
            )
        kernel = self._kernel
        kernel.set_noise_source(self._rng)
        self._bind_shots()
        self._events = sorted(scenario.events, key=lambda e: e.time_s)
        starts = np.array(
            [
                hover_state(np.asarray(d.start_position), d.start_yaw_rad, d.start_gimbal_pitch_rad)
                for d in scenario.drones
            ]
        )
        self._read_actors()
        world.reset(starts, self._subjects_true)
        self._step_count = 0
        self.agents = list(self.possible_agents)
        self._copied_note = ""
        kernel.draw_noise()
        kernel.reset_filters()
        self._read_drones()
        if self._drone_poses is not None:
            self._drone_poses.reset(self._states, self._rng)
        self._project_thetas()
        observations = self._observations()
        if self._subject_rails:
            self._subject_rails.reset()
            self._move_subject_rails(observations, 0.0, 0.0)
            observations = self._observations()
        progress = kernel.thetas.tolist()
        if self._team_evaluator is None:
            # Build (and compile) the reward's evaluator here rather than in the first step.
            self._evaluate_team()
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
        self._write_actions(actions)
        dt = self.control_dt_s
        for motion in self._motions:
            motion.step(dt)
        self._read_actors()
        contacts = self._world.advance()
        self._step_count += 1
        time_s = self._step_count * dt
        if self._events:
            self._apply_events(time_s)
        kernel = self._kernel
        assert kernel is not None
        self._read_drones()
        if self._drone_poses is not None:
            self._drone_poses.step(time_s, self._states)
        if self._subject_rails:
            self._move_subject_rails(None, time_s, dt)
        observations = self._observations(step=True)
        if self._subject_rails:
            self._estimates = subject_estimates(self.layout, observations[self.possible_agents[0]])
        progress = kernel.thetas.tolist()
        left_volume = (
            [flag != 0.0 for flag in kernel.left_volume.tolist()] if self._drone_poses is None
            else [not self.scenario.flight_volume.contains(p) for p in self._states[:, :3]]
        )
        crashed = bool(contacts.events) or any(left_volume)
        out_of_time = time_s >= self.scenario.duration_s - 1e-9
        truncated = out_of_time and not crashed
        agents = self.agents
        events = (
            [contacts.for_drone(i) for i in range(len(agents))]
            if contacts.events else [()] * len(agents)
        )
        terms, subject_metrics, in_frame, in_view, rail_errors = self._evaluate_team()
        # Fresh arrays every step (0.0 where a subject is not framed, the evaluator's numbers
        # elsewhere); their rows, and those of the states and velocities (fresh copies), are
        # the infos' arrays; the truth entry's lists are made here too.
        metrics = np.where(self._team_constants, subject_metrics, 0.0)
        framing_errors, distance_errors, subject_distances = (
            metrics[:, 0], metrics[:, 1], metrics[:, 2]
        )
        subjects = self._subjects_true.tolist()
        penalty = self.weights.collision_penalty
        rewards: dict[str, float] = {}
        infos: dict[str, dict[str, Any]] = {}
        # Rows of the (M, ...) arrays, one per drone, all of the same length (no strict zip).
        for (
            agent, costs, hits, left, state, velocity, framing_error, visible, distance_error,
            distance, (lag, contour), theta, shot, names, view, point, tangent, theta_dot,
            action, target, framed,
        ) in zip(
            agents, starmap(cost_terms_dict, terms.tolist()), events, left_volume, self._states,
            self._velocities, framing_errors, in_frame != 0, distance_errors, subject_distances,
            rail_errors.tolist(), progress, self._shots, self._other_names, in_view.tolist(),
            kernel.points.tolist(), kernel.tangents.tolist(), kernel.theta_dots.tolist(),
            self._actions.tolist(), self._team_target_rows, self._team_framed.copy(),
            strict=False,
        ):
            rewards[agent] = -costs["total"] - (penalty if hits or left else 0.0)
            infos[agent] = {
                "progress_m": theta,
                "costs": costs,
                "metrics": {
                    "framed": framed,
                    "framing_error_px": framing_error,
                    "in_frame": visible,
                    "distance_error_m": distance_error,
                    "subject_distances_m": distance,
                    "contour_error_m": contour,
                    "lag_error_m": lag,
                    "rail_length_m": shot.rail.length,
                    "drones_in_view": list(compress(names, view)),
                },
                "collisions": hits,
                "left_volume": left,
                "true_state": state,
                "true_velocity": velocity,
                "time_s": time_s,
                "TimeLimit.truncated": truncated,
                "truth": {
                    "subjects_m": subjects,
                    "rail_point_m": point,
                    "rail_tangent": tangent,
                    "theta_dot_m_s": theta_dot,
                    "targets": target,
                    "weights": shot.weights,
                    "beta": shot.beta,
                    "action": action,
                },
            }
        self._add_occlusion(rewards, infos)
        terminations = dict.fromkeys(agents, crashed)
        truncations = dict.fromkeys(agents, truncated)
        if crashed or out_of_time:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _add_occlusion(self, rewards: dict[str, float], infos: dict[str, dict[str, Any]]
                       ) -> None:
        """Each drone's occlusion cost (`costs["occlusion"]`, in its total and its reward) and
        per subject whether an obstacle cuts its sight line (`metrics["subject_occluded"]`)."""
        if not self._occlusion.rows.shape[0]:  # no obstacle: nothing to cost or to test
            n_subjects = len(self.scenario.actors)
            for agent in self.possible_agents:
                infos[agent]["costs"]["occlusion"] = 0.0
                infos[agent]["metrics"]["subject_occluded"] = np.zeros(n_subjects, dtype=bool)
            return
        shots = self._shots
        costs, occluded = self._occlusion.evaluate(
            self._states[:, :3], self._subjects_true,
            np.array([shot.targets[3] for shot in shots]),
            np.array([shot.weights.occlusion_per_m2 for shot in shots]),
        )
        for agent, cost, blocked in zip(self.possible_agents, costs.tolist(), occluded,
                                        strict=True):
            terms = infos[agent]["costs"]
            terms["occlusion"] = cost
            terms["total"] += cost
            rewards[agent] -= cost
            infos[agent]["metrics"]["subject_occluded"] = blocked

    def close(self) -> None:
        """Release the PyBullet client (a later reset creates a new one)."""
        self._world.close()

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the simulation's live state: a copy (pickle, deepcopy) is an env
        with the same scenario, settings and random generator that needs a `reset()`."""
        state = self.__dict__.copy()
        if self.agents:
            state["agents"] = []
            state["_copied_note"] = _COPIED_MID_EPISODE
        state["_renderer"] = None
        state["_team_evaluator"] = None
        state["_team_outputs"] = ()
        state["_kernel"] = None
        state["_actor_reader"] = None
        state["_action_writer"] = None
        del state["_subjects_true"], state["_subject_velocities"], state["_raw_flat"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._raw_flat = self._raw_actions.reshape(-1)
        self._subjects_true = self._world.actor_targets
        self._subject_velocities = self._world.actor_target_velocities

    # -- live edits (the director's handles) ---------------------------------------------------

    def set_rail(self, agent: str, points: np.ndarray | Sequence[Sequence[float]]) -> None:
        """Replace a drone's rail (world points, m); theta* is re-projected onto the new rail.
        A subject-relative rail becomes this world rail until the next reset."""
        i = self._index(agent)
        self._shots[i].rail = VirtualRail(np.asarray(points, dtype=float))
        self._subject_rails.release(i)
        assert self._kernel is not None
        self._kernel.thetas[i] = self._shots[i].rail.closest_theta(self._kernel.states[i, :3])
        self._bind_shots()

    def set_framing(self, agent: str, framing: Sequence[FramingTarget]) -> None:
        """Replace a drone's framing targets (pixel, distance, subjects, weights)."""
        i = self._index(agent)
        shot = self._shots[i]
        shot.framing = tuple(framing)
        shot.targets = targets_array(shot.framing, len(self.scenario.actors))
        self._team_constants = None
        self._bind_shots()

    def set_beta(self, agent: str, beta: float) -> None:
        """Switch a drone's rail progress weight beta (0: subject-driven, > 0: advance)."""
        if not np.isfinite(beta) or beta < 0:
            raise ValueError(f"beta must be a finite number >= 0, got {beta!r}")
        self._shots[self._index(agent)].beta = float(beta)
        self._team_constants = None
        self._bind_shots()

    def set_weights(self, agent: str, weights: CostWeights) -> None:
        """Replace a drone's cost weights (reward and, through the policy, the planner)."""
        shot = self._shots[self._index(agent)]
        shot.weights = weights
        shot.weights_vector = weights.vector()
        self._team_constants = None

    def shot(self, agent: str) -> ShotState:
        """A copy of a drone's live shot (rail, beta, framing, weights)."""
        return copy.copy(self._shots[self._index(agent)])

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
            self._renderer = Renderer(self._world, self.intrinsics, self.render_width_px)
        return self._renderer.frame(self._states, self._subjects_true)

    @property
    def world(self) -> World:
        """The PyBullet world (for renderers and metrics; policies must not read it)."""
        return self._world

    # -- internals -----------------------------------------------------------------------------

    def _index(self, agent: str) -> int:
        if agent not in self.possible_agents:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        if not self._shots or self._kernel is None:
            raise RuntimeError(self._copied_note or "live edits need a reset() first")
        return self.possible_agents.index(agent)

    def _write_actions(self, actions: dict[str, np.ndarray]) -> None:
        """Every live agent's action, clipped, into `_actions` and (scaled) the World's inputs;
        each must be there, six finite real numbers (`cinema_env.actions`; the others' are
        zero). A refused step writes nothing the episode reads.

        The common case (exactly the live agents, all of them, each an array of shape (6,) of
        numbers) is copied in one concatenation and checked for finiteness at once; anything
        else, or a failed check, goes through the per-agent checks that name the offending
        agent.
        """
        writer = self._action_writer
        assert writer is not None
        if (type(actions) is dict and len(actions) == len(self.possible_agents)
                and self.agents == self.possible_agents):
            try:
                given = [actions[agent] for agent in self.possible_agents]
                for action in given:
                    # (no broadcasting of other shapes into the row; only real numbers)
                    if action.shape != (6,) or action.dtype.kind not in "fiu":
                        break
                else:
                    np.concatenate(given, out=self._raw_flat, casting="same_kind")
                    if writer.write():
                        return
            except (KeyError, AttributeError, ValueError, TypeError):
                pass
        self._raw_actions[:] = checked_actions(actions, self.agents, self.possible_agents)
        writer.write()

    def _project_thetas(self) -> None:
        """Every drone's theta* by a global search from its observed (estimated) position."""
        kernel = self._kernel
        assert kernel is not None
        kernel.thetas[:] = [
            s.rail.closest_theta(p) for s, p in zip(self._shots, kernel.states[:, :3], strict=True)
        ]

    def _move_subject_rails(self, observations: dict[str, np.ndarray] | None, time_s: float,
                            dt_s: float) -> None:
        """`cinema_env.subject_rails.move_subject_rails` for the control time `time_s` (s), from
        the subjects' estimates in `observations` (at `time_s`) or, with None, the last ones
        `dt_s` (s) before."""
        if observations is not None:
            self._estimates = subject_estimates(self.layout, observations[self.possible_agents[0]])
        kernel = self._kernel
        assert kernel is not None
        move_subject_rails(
            self._subject_rails, self._shots, kernel.states[:, :3], kernel.thetas, time_s,
            self._estimates, dt_s, [shot.weights.theta_dot_per_m2_s2 for shot in self._shots],
        )
        self._team_constants = None
        self._bind_shots()

    def _bind_shots(self) -> None:
        """Give the step kernel every shot's rail, beta and framing (after an edit)."""
        assert self._kernel is not None
        self._kernel.set_live_shots(self._shots)

    def _read_actors(self) -> None:
        """The actors' true positions and velocities at their current time, in place."""
        if self._actor_reader is None:
            self._actor_reader = ActorReader(
                self._motions, self._subjects_true, self._subject_velocities
            )
        self._actor_reader.read()

    def _read_drones(self) -> None:
        """Fresh copies of the drones' true states and velocities (the step kernel and the
        reward read the World's live arrays in place)."""
        self._states = self._world.drone_states()
        self._velocities = self._world.drone_velocities()

    def _apply_events(self, time_s: float) -> None:
        while self._events and self._events[0].time_s <= time_s + 1e-9:
            event = self._events.pop(0)
            agent = self.possible_agents[event.drone]
            if isinstance(event, RailChange):
                self.set_rail(agent, event.rail_points)
            elif isinstance(event, FramingChange):
                self.set_framing(agent, event.framing)
            elif isinstance(event, BetaChange):
                self.set_beta(agent, event.beta)

    def _evaluate_team(self) -> tuple[np.ndarray, ...]:
        """Every drone's cost terms and ground-truth metrics, in one compiled evaluation:
        `team_step_terms`' outputs as (M, ...) views overwritten by the next evaluation (the
        subject metrics (M, 3, K)).

        The evaluator's inputs are flat column-major arrays (`team_step_terms`' shapes): the
        states, clipped actions, rates, subjects and rail frames at theta* are read in place
        from the World's, the env's and the step kernel's arrays, the shots' constants written
        only after an edit.
        """
        m, k = len(self.possible_agents), len(self.scenario.actors)
        shots = self._shots
        kernel = self._kernel
        assert kernel is not None
        if self._team_evaluator is None:
            self._team_evaluator = team_step_terms.evaluator(
                self._states.T, self._actions.T, kernel.theta_dots, self._subjects_true.T,
                np.zeros((TARGET_SIZE * k, m)), np.zeros((3, m)), np.zeros((3, m)),
                np.zeros((WEIGHT_SIZE, m)), np.zeros(m), self.intrinsics, self.params,
            )
            for index, array in (
                (0, self._world.live_states), (1, self._actions), (2, kernel.theta_dots),
                (3, self._subjects_true),
                (5, kernel.points), (6, kernel.tangents),
            ):
                self._team_evaluator.bind_input(index, array)
            # Outputs are (rows, M) column-major, so drone i's column is row i of an (M, rows);
            # the subject metrics' column is three rows of K.
            self._team_outputs = tuple(
                value.reshape(m, 3, k) if index == 1
                else value.reshape(m, -1) if value.size else value.reshape(m, 0)
                for index, value in enumerate(self._team_evaluator.outputs)
            )
            self._team_constants = None
        evaluator = self._team_evaluator
        inputs = evaluator.inputs
        if self._team_constants is None:
            targets = np.array([shot.targets for shot in shots])
            self._team_target_rows = [tuple(map(tuple, t)) for t in targets.tolist()]
            self._team_framed = targets[:, 3] > 0
            framed = self._team_framed.reshape(m, 1, k)
            distances_row = (np.arange(3) == 2)[:, None]
            self._team_constants = framed | distances_row
            inputs[4][:] = np.concatenate([shot.targets.ravel(order="F") for shot in shots])
            inputs[7][:] = np.concatenate([shot.weights_vector for shot in shots])
            inputs[8][:] = [shot.beta for shot in shots]
        evaluator.evaluate()
        return self._team_outputs

    def _observations(self, step: bool = False) -> dict[str, np.ndarray]:
        """Every drone's observation at its theta*, with the sensor noise; with `step`, the
        step kernel's control step first (the step's sensor noise from the env's generator:
        mocap-like noise on the actors' true positions, then the drones' own-state noise;
        filters, theta*, volume test)."""
        kernel = self._kernel
        assert kernel is not None
        remaining = self.scenario.duration_s - self._step_count * self.control_dt_s
        rows = kernel.step(remaining) if step else kernel.rows(remaining)
        # (No strict zip: it would run the rows' iterator to its end, an IndexError inside.)
        return dict(zip(self.possible_agents, rows, strict=False))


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


__all__ = ["CinemaParallelEnv", "CollisionEvent", "ShotState", "env", "parallel_env"]
