"""The PyBullet world: one client, the scenario's bodies, the drones' inner loops and gimbals.

Composition in the manner of PyFlyt's Aviary: the World owns the Bullet client and the loop
rates; bodies (`bodies`), the firmware-like inner loop (`inner_loop`), the gimbal (`gimbal`)
and the contact bookkeeping (`contacts`) are components. The client is created lazily on the
first `reset()` and released by `close()`, so a World pickles (before reset) into subprocesses
and survives thousands of resets with one client.

Frames and units: world ENU, body FLU, SI units. Drone states use model.py's layout
``[px, py, pz, vx, vy, roll, pitch, yaw, gimbal_pitch, gimbal_yaw]`` and inputs
``[vz, roll_cmd, pitch_cmd, yaw_rate, gimbal_pitch_rate, gimbal_yaw_rate]``. Actor positions
are body centres (as `cinema_env.actors` reports them), world ENU (m).

Each control step's physics steps run in PyBullet's tick (`cinema_env.sim.tick_plugin`) or,
where the plugin is not used, in `cinema_env.sim.python_loop.PythonPhysicsLoop`, its Python
reference; both call pybullet's module functions with the physics client id rather than
going through `BulletClient`'s attribute wrapper.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import groupby
from operator import itemgetter
from typing import Any

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from cinema_env.model import (
    DEFAULT_PARAMS,
    GIMBAL_PITCH,
    GIMBAL_YAW,
    GRAVITY_M_S2,
    INPUT_DIM,
    PITCH,
    PX,
    PZ,
    ROLL,
    STATE_DIM,
    VX,
    VY,
    YAW,
    QuadrotorParams,
)
from cinema_env.scene import Scenario, primitive_obstacles
from cinema_env.sim.bodies import (
    GROUND_HEIGHT_M,
    build_actor,
    build_drone,
    build_ground,
    build_obstacle,
    drone_bounding_radius_m,
    drone_shapes,
)
from cinema_env.sim.cameras import lens_offset_m
from cinema_env.sim.contacts import (
    BodyInfo,
    ContactCollector,
    StepContacts,
    clearance_geometry,
)
from cinema_env.sim.gimbal import Gimbals
from cinema_env.sim.inner_loop import (
    MEASUREMENT_SIZE,
    InnerLoops,
)
from cinema_env.sim.python_loop import IDENTITY_QUATERNION, ZERO3, PythonPhysicsLoop
from cinema_env.sim.tick_plugin import TickPlugin

_MEASUREMENT = struct.Struct(f"{MEASUREMENT_SIZE}d")
"""One drone's `InnerLoops.measurements` row, packed straight from PyBullet's tuples."""


def _actor_rows(values: Any, n_actors: int) -> np.ndarray:
    """`values` (3 K numbers) as (K, 3) float rows (ValueError otherwise)."""
    return np.asarray(values, dtype=float).reshape(n_actors, 3)


class _QuietClient(BulletClient):
    """A `BulletClient` that connects without an options string: given one, even an empty
    one, PyBullet prints ``argv[0]=`` on the process's stdout, which corrupts the JSON that
    ``cinema bench-env --json`` and ``cinema bench-mpcc --json`` print there."""

    def __init__(self, connection_mode: int) -> None:
        self._shapes: dict[Any, Any] = {}
        self._pid = os.getpid()
        self._client = pb.connect(connection_mode)


@dataclass(frozen=True)
class DroneFullStates:
    """Everything the simulator knows about the M drones (world ENU, body FLU, SI units).

    position (M,3) m; velocity (M,3) m/s, world; euler (M,3) roll, pitch, yaw rad;
    quaternion (M,4) PyBullet (x, y, z, w) world_from_body; body_rates (M,3) p, q, r rad/s in
    body FLU; gimbal (M,2) pitch, yaw rad relative to the body yaw; rotor_thrusts (M,4) N of
    rotors FL, FR, RR, RL; model_state (M,10) the model.py layout.
    """

    position: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    quaternion: np.ndarray
    body_rates: np.ndarray
    gimbal: np.ndarray
    rotor_thrusts: np.ndarray
    model_state: np.ndarray


class World:
    """PyBullet simulation of a scenario's drones, actors and obstacles.

    `scenario.physics_hz` sets the physics rate and `scenario.substeps` the physics steps per
    `step()` (one control step). `gui=True` opens PyBullet's GUI instead of DIRECT mode. The
    per-physics-step work (actor poses, inner loops, wrenches, read-out, contacts) runs in
    PyBullet's tick through `cinema_env.sim.tick_plugin` where it builds, else in Python; both
    give bit-identical results (tests/test_sim.py).

    A hot loop can skip `step`'s checks and copies: write the inputs into `inputs`,
    `actor_targets` and `actor_target_velocities` in place, call `advance()`, and read
    `live_states` and `live_velocities` in place (the env and its step kernel do).
    """

    def __init__(
        self, scenario: Scenario, params: QuadrotorParams = DEFAULT_PARAMS, gui: bool = False,
        tick_plugin: bool = True,
    ) -> None:
        self.scenario = scenario
        self.params = params
        self.gui = gui
        self.tick_plugin = tick_plugin
        """Run the physics-step loop in PyBullet's tick (`cinema_env.sim.tick_plugin`) where
        the plugin builds and loads; False (and in the GUI) keeps it in Python."""
        self._dt = 1.0 / scenario.physics_hz
        self._substeps = scenario.substeps
        self._u_max = params.input_scale
        self._client: BulletClient | None = None
        self._cid = -1
        self._drone_ids: tuple[int, ...] = ()
        self._actor_ids: tuple[int, ...] = ()
        self._bodies: dict[int, BodyInfo] = {}
        self._collector: ContactCollector | None = None
        self._tick: TickPlugin | None = None
        """The physics-step loop in PyBullet's tick, where it builds and loads (else Python)."""
        self._loops = InnerLoops(params, self._dt, len(scenario.drones))
        self._gimbals = Gimbals(params, len(scenario.drones))
        self._positions: list[Sequence[float]] = []
        """Drone centres of mass (m, world) at the last reset or Python-loop read-out (the tick
        plugin keeps its own, in `states`); their orientations and velocities are the rows of
        `self._loops.measurements`. One list, updated in place."""
        self._python_loop: PythonPhysicsLoop | None = None
        """The physics-step loop in Python, where the tick plugin is not used."""
        m, k = len(scenario.drones), len(scenario.actors)
        self.inputs = np.zeros((m, INPUT_DIM))
        """(M,6) the physical inputs u of the next `advance()` (clipped to the model's limits
        there), written in place by the caller; `step` copies its commands here."""
        self.actor_targets = np.zeros((k, 3))
        """(K,3) the actor body centres at the end of the next `advance()` (m, world), written
        in place by the caller; `step` copies its actor positions here."""
        self.actor_target_velocities = np.zeros((k, 3))
        """(K,3) the actors' base velocities during the next `advance()` (m/s, world)."""
        self.live_states = np.zeros((m, STATE_DIM))
        """(M,10) the drones' model-layout states after the last reset or step, overwritten in
        place by the next (callers read it, never write it; `drone_states` copies it)."""
        self.live_velocities = np.zeros((m, 3))
        """(M,3) the drones' linear velocities (m/s, world), as `live_states`."""
        self._actor_positions = np.zeros((k, 3))
        """Actor body centres (m, world) at the end of the last step (updated in place)."""
        self._physics_steps = 0

    # -- lifecycle ---------------------------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        """Only the construction arguments: an unpickled World is a fresh, un-reset one."""
        return {"scenario": self.scenario, "params": self.params, "gui": self.gui,
                "tick_plugin": self.tick_plugin}

    def __setstate__(self, state: dict[str, Any]) -> None:
        World.__init__(
            self, state["scenario"], state["params"], state["gui"], state["tick_plugin"]
        )

    def close(self) -> None:
        """Disconnect the client; a later `reset()` builds everything again."""
        if self._client is not None:
            self._client.disconnect()
        if self._tick is not None:
            self._tick.release()
            self._tick = None
        self._client = None
        self._cid = -1
        self._drone_ids = self._actor_ids = ()
        self._bodies = {}
        self._collector = None
        self._python_loop = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _build(self) -> None:
        client = _QuietClient(pb.GUI if self.gui else pb.DIRECT)
        self._client = client
        self._cid = client._client
        client.setGravity(0.0, 0.0, -GRAVITY_M_S2)
        client.setPhysicsEngineParameter(
            fixedTimeStep=self._dt, numSubSteps=1, deterministicOverlappingPairs=1
        )
        bodies: dict[int, BodyInfo] = {build_ground(client): BodyInfo("ground", "ground", 0)}
        for i, obstacle in enumerate(primitive_obstacles(self.scenario.obstacles)):
            bodies[build_obstacle(client, obstacle)] = BodyInfo("obstacle", obstacle.name, i)
        actor_ids = []
        for k, actor in enumerate(self.scenario.actors):
            uid = build_actor(client, actor)
            bodies[uid] = BodyInfo("actor", actor.name, k)
            actor_ids.append(uid)
        drone_ids = []
        shapes = drone_shapes(client, self.params)
        for j, drone in enumerate(self.scenario.drones):
            uid = build_drone(client, self.params, shapes)
            bodies[uid] = BodyInfo("drone", drone.name, j)
            drone_ids.append(uid)
        self._actor_ids = tuple(actor_ids)
        self._drone_ids = tuple(drone_ids)
        self._bodies = bodies
        self._collector = ContactCollector(bodies)
        if self.tick_plugin and not self.gui:
            loops = self._loops
            self._tick = TickPlugin.load(self._cid, self.params, self._dt, len(drone_ids))
            if self._tick is not None:
                gimbals = self._gimbals
                limits = np.concatenate([
                    self._u_max, gimbals.low, gimbals.high, [gimbals.max_rate, self._dt]
                ])
                self._tick.bind(
                    self._drone_ids, self._actor_ids, loops.measurements, loops.commands,
                    loops.state_buffers, loops.wrenches, gimbals.angles, self._actor_positions,
                    limits, (self.inputs, self.actor_targets, self.actor_target_velocities),
                    (self.live_states, self.live_velocities),
                )
                obstacle_ids = tuple(u for u, b in bodies.items() if b.kind == "obstacle")
                self._tick.bind_clearance(clearance_geometry(
                    self._cid, obstacle_ids, self._actor_ids,
                    drone_bounding_radius_m(self.params), GROUND_HEIGHT_M,
                ))
        if self._tick is None:
            self._python_loop = PythonPhysicsLoop(
                self._cid, self._drone_ids, self._actor_ids, self._loops, self._gimbals,
                self._collector, self._u_max, self._dt, self._substeps, self.inputs,
                self.actor_targets, self.actor_target_velocities, self._actor_positions,
                self._positions,
            )

    def reset(self, drone_states: np.ndarray, actor_positions: np.ndarray) -> None:
        """Pose the drones (M,10 model-layout states, at rest vertically and in rotation) and
        the actors (K,3 body centres, at rest), and set the time to zero.

        The first call creates the client and the bodies; later calls only re-pose them.
        """
        states = np.asarray(drone_states, dtype=float)
        actors = np.asarray(actor_positions, dtype=float)
        m, k = len(self.scenario.drones), len(self.scenario.actors)
        if states.shape != (m, STATE_DIM):
            raise ValueError(f"drone_states must have shape ({m}, {STATE_DIM}), got {states.shape}")
        if actors.shape != (k, 3):
            raise ValueError(f"actor_positions must have shape ({k}, 3), got {actors.shape}")
        if self._client is None:
            self._build()
        cid = self._cid
        self._positions.clear()
        loops = self._loops
        for j, (uid, x) in enumerate(zip(self._drone_ids, states.tolist(), strict=True)):
            orientation = pb.getQuaternionFromEuler(x[ROLL:YAW + 1])
            position = tuple(x[PX:PZ + 1])
            velocity = (x[VX], x[VY], 0.0)
            pb.resetBasePositionAndOrientation(uid, position, orientation, physicsClientId=cid)
            pb.resetBaseVelocity(uid, velocity, ZERO3, physicsClientId=cid)
            self._positions.append(position)
            _MEASUREMENT.pack_into(
                loops.measurements.data, 8 * MEASUREMENT_SIZE * j,
                *orientation, *velocity, *ZERO3,
            )
            loops.reset(j, x[ROLL], x[PITCH])
            self._gimbals.reset(j, x[GIMBAL_PITCH], x[GIMBAL_YAW])
        self._actor_positions[:] = actors
        for uid, p in zip(self._actor_ids, actors.tolist(), strict=True):
            pb.resetBasePositionAndOrientation(uid, p, IDENTITY_QUATERNION, physicsClientId=cid)
            pb.resetBaseVelocity(uid, ZERO3, ZERO3, physicsClientId=cid)
        if self._tick is not None:
            self._tick.positions[:] = self._positions
        self._physics_steps = 0
        self._write_live_states()
        assert self._collector is not None
        self._collector.pop()

    # -- stepping ----------------------------------------------------------------------------

    def step(
        self, commands: np.ndarray, actor_positions: np.ndarray, actor_velocities: np.ndarray
    ) -> StepContacts:
        """Advance one control step (`substeps` physics steps) and return its collisions.

        commands (M,6): physical input u per drone, clipped to the model's limits.
        actor_positions (K,3): actor body centres at the end of the step (world, m); the actors
        move linearly from their previous positions across the physics steps, with
        actor_velocities (K,3) (m/s, world) as their base velocity so contacts see the motion.
        """
        raw = np.asarray(commands, dtype=float)
        if raw.shape != self.inputs.shape:
            raise ValueError(f"commands must have shape {self.inputs.shape}, got {raw.shape}")
        n_actors = len(self.scenario.actors)
        end = _actor_rows(actor_positions, n_actors)
        velocities = _actor_rows(actor_velocities, n_actors)
        self.inputs[:] = raw
        self.actor_targets[:] = end
        self.actor_target_velocities[:] = velocities
        return self.advance()

    def advance(self) -> StepContacts:
        """`step` from the inputs already written into `inputs`, `actor_targets` and
        `actor_target_velocities` (no checks, no copies)."""
        if self._collector is None:
            raise RuntimeError("World.step() called before reset()")
        tick = self._tick
        if tick is not None:
            return self._step_in_plugin(tick)
        loop = self._python_loop
        assert loop is not None  # made with the bodies where the tick plugin is not used
        loop.step(self._physics_steps)
        self._physics_steps += self._substeps
        self._write_live_states()
        return self._collector.pop()

    def _step_in_plugin(self, tick: TickPlugin) -> StepContacts:
        """`step` run by the tick plugin from its filled inputs: the same calls, in the same
        order, with the same numbers, made from C instead of from Python."""
        loops = self._loops
        first = self._physics_steps
        current, contacts = tick.step(self._substeps, loops.current_state)
        loops.current_state = current
        collector = self._collector
        assert collector is not None
        self._physics_steps = first + self._substeps
        if not contacts:
            return collector.pop()
        for substep, points in groupby(contacts, key=itemgetter(0)):
            collector.add(
                tuple((0, a, b, -1, -1, on_a, on_b) for _, a, b, on_a, on_b in points),
                (first + substep + 1) * self._dt,
            )
        return collector.pop()

    # -- read-out ----------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Simulation time since the last reset (s)."""
        return self._physics_steps * self._dt

    def drone_states(self) -> np.ndarray:
        """(M,10) model-layout states: position, horizontal velocity (world), roll, pitch, yaw,
        gimbal pitch and yaw (relative to the body yaw); a copy of `live_states`."""
        return self.live_states.copy()

    def drone_velocities(self) -> np.ndarray:
        """(M,3) linear velocities of the drones (m/s, world); a copy of `live_velocities`."""
        return self.live_velocities.copy()

    def _write_live_states(self) -> None:
        """`live_states` and `live_velocities` from the Python loop's read-out (the tick
        plugin writes them itself, with the same numbers)."""
        rows = self._loops.measurements.reshape(-1, MEASUREMENT_SIZE)
        states = self.live_states
        states[:, PX : PZ + 1] = self._positions
        states[:, VX : VY + 1] = rows[:, 4:6]
        euler = pb.getEulerFromQuaternion
        states[:, ROLL : YAW + 1] = [euler(q) for q in rows[:, 0:4].tolist()]
        states[:, GIMBAL_PITCH : GIMBAL_YAW + 1] = self._gimbals.angles
        self.live_velocities[:] = rows[:, 4:7]

    def _measurement_rows(self) -> list[list[float]]:
        return self._loops.measurements.reshape(-1, MEASUREMENT_SIZE).tolist()

    def drone_full_states(self) -> DroneFullStates:
        """Positions, full velocities, attitude, body rates, gimbal and rotor thrusts."""
        rows = self._loops.measurements.reshape(-1, MEASUREMENT_SIZE)
        quaternion = rows[:, 0:4].copy()
        angular = rows[:, 7:10]
        rotations = np.array(
            [pb.getMatrixFromQuaternion(q) for q in quaternion.tolist()]
        ).reshape(-1, 3, 3)
        body_rates = np.einsum("mji,mj->mi", rotations, angular)
        model_state = self.drone_states()
        return DroneFullStates(
            position=model_state[:, PX : PZ + 1].copy(),
            velocity=self.drone_velocities(),
            euler=model_state[:, ROLL : YAW + 1].copy(),
            quaternion=quaternion,
            body_rates=body_rates,
            gimbal=self._gimbals.angles.copy(),
            rotor_thrusts=self._loops.rotor_thrusts_n,
            model_state=model_state,
        )

    def lens_position(self, drone: int) -> np.ndarray:
        """World position (3,) of drone `drone`'s optical centre: `lens_offset_m` ahead of the
        body centre along body +x, clear of the drone's own body."""
        orientation = self._measurement_rows()[drone][0:4]
        r = pb.getMatrixFromQuaternion(orientation)
        position = self.live_states[drone, PX : PZ + 1]
        offset = lens_offset_m(self.params)
        return position + offset * np.array([r[0], r[3], r[6]])

    # -- bodies ------------------------------------------------------------------------------

    @property
    def client(self) -> BulletClient:
        """The Bullet client (exists after the first `reset()`)."""
        if self._client is None:
            raise RuntimeError("the World has no client before reset()")
        return self._client

    @property
    def bodies(self) -> dict[int, BodyInfo]:
        """PyBullet body unique id -> kind, scenario name and index (maps segmentation masks
        to "actor k" / "drone j")."""
        return dict(self._bodies)

    @property
    def drone_body_ids(self) -> tuple[int, ...]:
        """Body unique ids of the drones, in scenario order."""
        return self._drone_ids

    @property
    def actor_body_ids(self) -> tuple[int, ...]:
        """Body unique ids of the actors, in scenario order."""
        return self._actor_ids
