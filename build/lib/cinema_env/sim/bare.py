"""Bare PyBullet loops over the World's bodies: what the env's speed is measured against.

`bare_loop_steps_per_s`, the benchmark's reference: same client settings, bodies and substeps
as `World`, and per drone per physics step the same two calls the World makes to apply its
inner loop's wrench (a force at the centre of mass and a torque, world frame; here a constant
hover force and zero torque), then `stepSimulation()`, and nothing else: no inner loop, no
state read-out, no contacts, no actor motion.

`floor_loop_steps_per_s`: the PyBullet calls the World's physics loop cannot do without, and
nothing else: per physics step each actor's kinematic pose (moving along a line, as in the
env), the two wrench calls per drone, `stepSimulation()`, the two state reads per drone its
inner loop needs (pose, velocity) and one contact query. No inner loop, observation, reward or
bookkeeping: an upper bound on the env's speed for as long as those calls go through Python.

`world_loop_steps_per_s`: `World.step` alone (its tick plugin where it builds), drones hovering
on zero commands, actors walking: the physics and everything the World does per control step,
no env logic; the ceiling of any env built on this World.
"""

from __future__ import annotations

import time

import numpy as np
import pybullet as pb

from cinema_env.model import DEFAULT_PARAMS, GRAVITY_M_S2, QuadrotorParams, hover_state
from cinema_env.scene import Scenario
from cinema_env.sim.world import World

_LANE_SPACING_M = 2.0
_WALK_SPEED_M_S = 1.0
_ACTOR_CENTRE_Z_M = 0.9
"""The floor and world loops' actors walk side by side along +x, in lanes 2 m apart."""


def _lanes_y(scenario: Scenario) -> list[float]:
    """The y (m) of each actor's lane."""
    return [_LANE_SPACING_M * k for k in range(len(scenario.actors))]


def _lane_positions(lanes_y: list[float], x: float) -> np.ndarray:
    """(K, 3) actor centres at `x` (m) along their lanes."""
    return np.array([[x, y, _ACTOR_CENTRE_Z_M] for y in lanes_y]).reshape(-1, 3)


def _hovering_world(
    scenario: Scenario, params: QuadrotorParams, actors: np.ndarray, tick_plugin: bool = False
) -> World:
    """A World (with the Python physics loop unless `tick_plugin`), reset with every drone
    hovering at its start and the actors at `actors` (K,3)."""
    world = World(scenario, params, tick_plugin=tick_plugin)
    drones = np.array(
        [hover_state(np.array(d.start_position), d.start_yaw_rad) for d in scenario.drones]
    )
    try:
        world.reset(drones, actors)
    except BaseException:
        world.close()
        raise
    return world


def bare_loop_steps_per_s(
    scenario: Scenario, n_steps: int, params: QuadrotorParams = DEFAULT_PARAMS
) -> float:
    """Control steps per second (wall clock) of the bare loop, timed over `n_steps` steps."""
    world = _hovering_world(scenario, params, np.zeros((len(scenario.actors), 3)))
    try:
        cid = world.client._client
        ids = world.drone_body_ids
        hover = (0.0, 0.0, params.mass_kg * GRAVITY_M_S2)
        zero = (0.0, 0.0, 0.0)
        centres = [tuple(d.start_position) for d in scenario.drones]
        world_frame = pb.WORLD_FRAME
        apply_force = pb.applyExternalForce
        apply_torque = pb.applyExternalTorque
        step_simulation = pb.stepSimulation
        substeps = scenario.substeps
        start = time.perf_counter()
        for _ in range(n_steps):
            for _ in range(substeps):
                for uid, centre in zip(ids, centres, strict=True):
                    apply_force(uid, -1, hover, centre, world_frame, cid)
                    apply_torque(uid, -1, zero, world_frame, cid)
                step_simulation(cid)
        return n_steps / (time.perf_counter() - start)
    finally:
        world.close()


def floor_loop_steps_per_s(
    scenario: Scenario, n_steps: int, params: QuadrotorParams = DEFAULT_PARAMS
) -> float:
    """Control steps per second (wall clock) of the floor loop, timed over `n_steps` steps."""
    lanes_y = _lanes_y(scenario)
    world = _hovering_world(scenario, params, _lane_positions(lanes_y, 0.0))
    try:
        cid = world.client._client
        ids = world.drone_body_ids
        actor_ids = world.actor_body_ids
        hover = (0.0, 0.0, params.mass_kg * GRAVITY_M_S2)
        zero = (0.0, 0.0, 0.0)
        identity = (0.0, 0.0, 0.0, 1.0)
        centres = [tuple(d.start_position) for d in scenario.drones]
        world_frame = pb.WORLD_FRAME
        apply_force, apply_torque = pb.applyExternalForce, pb.applyExternalTorque
        get_pose, get_velocity = pb.getBasePositionAndOrientation, pb.getBaseVelocity
        reset_pose, get_contacts = pb.resetBasePositionAndOrientation, pb.getContactPoints
        step_simulation = pb.stepSimulation
        substeps = scenario.substeps
        step_m = _WALK_SPEED_M_S / scenario.physics_hz
        lanes = list(zip(actor_ids, lanes_y, strict=True))
        start = time.perf_counter()
        for k in range(n_steps):
            for s in range(substeps):
                x = (k * substeps + s) * step_m
                for uid, y in lanes:
                    reset_pose(uid, (x, y, _ACTOR_CENTRE_Z_M), identity, cid)
                for uid, centre in zip(ids, centres, strict=True):
                    apply_force(uid, -1, hover, centre, world_frame, cid)
                    apply_torque(uid, -1, zero, world_frame, cid)
                step_simulation(cid)
                for uid in ids:
                    get_pose(uid, cid)
                    get_velocity(uid, cid)
                get_contacts(physicsClientId=cid)
        return n_steps / (time.perf_counter() - start)
    finally:
        world.close()


def world_loop_steps_per_s(
    scenario: Scenario, n_steps: int, params: QuadrotorParams = DEFAULT_PARAMS
) -> float:
    """Control steps per second (wall clock) of `World.step` alone, timed over `n_steps`."""
    lanes_y = _lanes_y(scenario)
    world = _hovering_world(scenario, params, _lane_positions(lanes_y, 0.0), tick_plugin=True)
    try:
        commands = np.zeros((len(scenario.drones), 6))
        dt = 1.0 / scenario.control_hz
        paths = [
            _lane_positions(lanes_y, k * dt * _WALK_SPEED_M_S) for k in range(1, n_steps + 1)
        ]
        velocities = np.tile([_WALK_SPEED_M_S, 0.0, 0.0], (len(lanes_y), 1))
        step = world.step
        start = time.perf_counter()
        for actors in paths:
            step(commands, actors, velocities)
        return n_steps / (time.perf_counter() - start)
    finally:
        world.close()
