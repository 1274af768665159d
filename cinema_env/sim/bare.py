"""A bare PyBullet loop over the World's bodies: the speed limit the env is compared against.

Same client settings, bodies and substeps as `World`, and per drone per physics step the same
two calls the World makes to apply its inner loop's wrench (a force at the centre of mass and
a torque, world frame; here a constant hover force and zero torque), then `stepSimulation()`,
and nothing else: no inner loop, no state read-out, no contacts, no actor motion.
"""

from __future__ import annotations

import time

import numpy as np
import pybullet as pb

from cinema_env.model import DEFAULT_PARAMS, GRAVITY_M_S2, QuadrotorParams, hover_state
from cinema_env.scene import Scenario
from cinema_env.sim.world import World


def bare_loop_steps_per_s(
    scenario: Scenario, n_steps: int, params: QuadrotorParams = DEFAULT_PARAMS
) -> float:
    """Control steps per second (wall clock) of the bare loop, timed over `n_steps` steps."""
    world = World(scenario, params)
    try:
        drones = np.array(
            [hover_state(np.array(d.start_position), d.start_yaw_rad) for d in scenario.drones]
        )
        actors = np.zeros((len(scenario.actors), 3))
        world.reset(drones, actors)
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
