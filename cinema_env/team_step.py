"""`TeamStep`: the stages of one team control step in the simulator, on named arrays.

It owns the PyBullet `World`, the actors' motions, the shot tracker (`ShotTracker`: events,
the subjects' filters, theta*, observation rows), the simulated drone poses, every camera's
zoom, the action and actor writers (`cinema_env.team_inputs`), the compiled reward
(`cinema_env.team_reward`) and the occlusion test, and binds them to each other's arrays.
`CinemaParallelEnv` wraps it in the PettingZoo API (agents, spaces, terminations, rewards);
docs/design/architecture.md draws the data path. World ENU, SI units.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cinema_env.actors import ActorMotion, make_actor_motion
from cinema_env.camera import Intrinsics
from cinema_env.costs import CostWeights
from cinema_env.drone_estimator import SimulatedDronePoses
from cinema_env.model import QuadrotorParams, hover_state
from cinema_env.observation import agent_names
from cinema_env.obstacles import obstacle_rows
from cinema_env.occlusion import TeamOcclusion
from cinema_env.scene import Scenario
from cinema_env.shot_tracker import ShotTracker
from cinema_env.sim import World
from cinema_env.sim.contacts import StepContacts
from cinema_env.step_kernel import KernelInputs
from cinema_env.team_inputs import ActionWriter, ActorReader
from cinema_env.team_reward import StepInfos, TeamReward
from cinema_env.zoom import ZoomBank


class TeamStep:
    """Every drone of `scenario` through one control step: actions in, observations and
    infos out (`reset`, then `advance` and `infos` once per step).

    weights: the cost weights the shots start from; intrinsics and params: the cameras' and
    the quadrotors' models; gui: whether the World opens PyBullet's GUI.
    """

    def __init__(self, scenario: Scenario, weights: CostWeights, intrinsics: Intrinsics,
                 params: QuadrotorParams, gui: bool = False) -> None:
        n_drones = len(scenario.drones)
        self.scenario = scenario
        self.weights = weights
        self.intrinsics = intrinsics
        self.params = params
        self.agents = agent_names(n_drones)
        self.control_dt_s = 1.0 / scenario.control_hz
        self.zoom = ZoomBank([d.zoom for d in scenario.drones], self.agents)
        """Every camera's zoom factor and zoom action (`cinema_env.zoom`)."""
        self.world = World(scenario, params, gui=gui)
        self.tracker = ShotTracker(scenario, weights, intrinsics=intrinsics)
        """Live shots, events, edits, the subjects' filters, theta*, observation rows."""
        noise = scenario.sensor_noise
        self._drone_poses = (
            SimulatedDronePoses(n_drones, noise) if noise.drone_poses_noisy else None
        )
        """Noisy poses and the drone-state estimate the step kernel reads as the drones'
        states (`cinema_env.drone_estimator`); None for noise-free poses (the true states)."""
        self._motions: list[ActorMotion] = []
        self.states = np.zeros((n_drones, 10))
        """(M, 10) a fresh copy of the drones' true states after the last step."""
        self.velocities = np.zeros((n_drones, 3))
        """(M, 3) a fresh copy of the drones' true linear velocities (m/s, world)."""
        self._raw_actions = np.zeros((n_drones, 6))
        """The actions as given (M,6), stacked for the action writer."""
        self.actions = np.zeros((n_drones, 6))
        """The clipped normalised actions (M,6) of the last step (read by the reward)."""
        self._action_writer: ActionWriter | None = None
        """Clips `_raw_actions` into `actions` and the World's inputs (made on reset)."""
        self._actor_reader: ActorReader | None = None
        """Writes the actors' positions and velocities into the World's actor targets (made
        with the motions; not pickled)."""
        self._reward: TeamReward | None = None
        """The compiled reward bound to the World's and the kernel's arrays (made on reset)."""
        self._infos: StepInfos | None = None
        """Builds the infos from the reward's outputs and the same arrays (made with it)."""
        self._occlusion = TeamOcclusion(obstacle_rows(scenario.obstacles))
        """The occlusion cost and test against every obstacle (`cinema_env.occlusion`)."""
        self._other_names = [
            [agent for j, agent in enumerate(self.agents) if j != i] for i in range(n_drones)
        ]
        """Row i: the agent names of the drones other than i, in order."""

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the compiled evaluators bound to live arrays (a copy's `reset`
        makes them again)."""
        state = self.__dict__.copy()
        state["_reward"] = None
        state["_infos"] = None
        state["_actor_reader"] = None
        state["_action_writer"] = None
        return state

    def reset(self, rng: np.random.Generator) -> tuple[dict[str, np.ndarray], list[float]]:
        """Start the shot again, drawing the actors' seeds and all sensor noise from `rng`;
        every drone's first observation and theta* (m)."""
        scenario = self.scenario
        actor_seeds = rng.integers(0, 2**31 - 1, size=len(scenario.actors)).tolist()
        if self._motions:
            for motion, s in zip(self._motions, actor_seeds, strict=True):
                motion.reset(s)
        else:
            self._motions = [
                make_actor_motion(spec, scenario, s)
                for spec, s in zip(scenario.actors, actor_seeds, strict=True)
            ]
            self._actor_reader = None
        world, tracker = self.world, self.tracker
        if not tracker.bound:
            poses = self._drone_poses
            tracker.bind(KernelInputs(
                world.live_states if poses is None else poses.states,
                world.live_velocities if poses is None else poses.velocities,
                world.actor_targets, self.zoom.factors,
            ))
            self._reward = None  # it reads the kernel's arrays: bind it to the new one
        if self._action_writer is None:
            self._action_writer = ActionWriter(
                self._raw_actions, self.actions, world.inputs, self.params
            )
        kernel = tracker.kernel
        kernel.set_noise_source(rng)
        tracker.start(self.weights)
        self.zoom.reset()
        starts = np.array([
            hover_state(np.asarray(d.start_position), d.start_yaw_rad, d.start_gimbal_pitch_rad)
            for d in scenario.drones
        ])
        self._move_actors()
        world.reset(starts, world.actor_targets)
        kernel.draw_noise()
        kernel.reset_filters()
        self._read_drones()
        if self._drone_poses is not None:
            self._drone_poses.reset(self.states, rng)
        tracker.locate(kernel.states[:, :3])
        observations = self.zoom.extend(tracker.start_following())
        if self._reward is None:
            # Build (and compile) the reward's evaluator here rather than in the first step.
            arrays = {
                "states": world.live_states, "actions": self.actions,
                "theta_dots": kernel.theta_dots, "subjects": world.actor_targets,
                "rail_points": kernel.points, "rail_tangents": kernel.tangents,
                "zooms": self.zoom.factors, "zoom_actions": self.zoom.actions,
                "thetas": kernel.thetas,
            }
            self._reward = TeamReward(
                len(self.agents), len(scenario.actors), self.intrinsics, self.params, arrays
            )
            self._infos = StepInfos(self._reward, arrays, self._other_names, self._occlusion)
            self._reward.evaluate(tracker.shots, tracker.revision)
        return observations, kernel.thetas.tolist()

    def advance(self, actions: dict[str, np.ndarray], live_agents: Sequence[str],
                time_s: float) -> tuple[dict[str, np.ndarray], StepContacts, list[bool]]:
        """One control step ending at `time_s` (s since the start) with the live agents'
        normalised actions: every drone's observation, the step's contacts and, per drone,
        whether it left the flight volume. Bad actions raise before anything moves.

        The stages, in order: the actions (clipped, scaled) into the World's inputs, the
        actors' motions into its actor targets, the physics, the zoom, the shot's due events,
        fresh copies of the drones' states, the drone-pose estimate (with pose noise), the
        subject-relative rails, the step kernel's control step (sensor noise from the
        generator, filters, theta*, volume test) and every drone's observation at theta*.
        """
        zoom, world, tracker = self.zoom, self.world, self.tracker
        if zoom.any:
            actions = zoom.take(actions)
        writer, reader = self._action_writer, self._actor_reader
        assert writer is not None and reader is not None  # made by reset
        writer.write_actions(actions, live_agents, self.agents)
        dt = self.control_dt_s
        for motion in self._motions:
            motion.step(dt)
        reader.read()
        contacts = world.advance()
        if zoom.any:
            zoom.advance(dt)
        tracker.time_s = time_s
        poses = self._drone_poses
        if tracker.pending_events:
            observed = self.states if poses is None else poses.states
            tracker.apply_due_events(time_s, observed[:, :3])
        self.states = states = world.drone_states()
        self.velocities = world.drone_velocities()
        if poses is not None:
            poses.step(time_s, states)
        observations = tracker.step(dt)
        if zoom.any:
            observations = zoom.extend(observations)
        if poses is None:
            return observations, contacts, (tracker.kernel.left_volume != 0.0).tolist()
        volume = self.scenario.flight_volume
        return observations, contacts, [not volume.contains(p) for p in states[:, :3]]

    def infos(self, contacts: StepContacts, left_volume: list[bool], live_agents: list[str],
              time_s: float, truncated: bool) -> dict[str, dict[str, Any]]:
        """Every live drone's infos of the step (`cinema_env.env` lists them): the compiled
        reward terms on the bound arrays, then the occlusion cost and the zoom."""
        reward, infos, tracker = self._reward, self._infos, self.tracker
        assert reward is not None and infos is not None  # made by reset
        shots = tracker.shots
        events = (
            [contacts.for_drone(i) for i in range(len(live_agents))]
            if contacts.events else [()] * len(live_agents)
        )
        return infos.build(reward.evaluate(shots, tracker.revision), shots, events, left_volume,
                           self.states, self.velocities, live_agents, time_s, truncated)

    def close(self) -> None:
        """Release the PyBullet client (a later reset creates a new one)."""
        self.world.close()

    def _move_actors(self) -> None:
        """The actors' true positions and velocities at their current time, into the World's
        actor targets (which hold the actors' current positions after the physics)."""
        if self._actor_reader is None:
            world = self.world
            self._actor_reader = ActorReader(
                self._motions, world.actor_targets, world.actor_target_velocities
            )
        self._actor_reader.read()

    def _read_drones(self) -> None:
        """Fresh copies of the drones' true states and velocities (the step kernel and the
        reward read the World's live arrays in place)."""
        self.states = self.world.drone_states()
        self.velocities = self.world.drone_velocities()
