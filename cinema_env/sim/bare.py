"""A bare PyBullet loop over the World's bodies: the speed limit the env is compared against.

Same client settings, bodies and substeps as `World`, constant hover forces on the drones,
`stepSimulation()`, and nothing else: no inner loop, no state read-out, no contacts, no actor
motion.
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
        origin = (0.0, 0.0, 0.0)
        link_frame = pb.LINK_FRAME
        apply_force = pb.applyExternalForce
        step_simulation = pb.stepSimulation
        substeps = scenario.substeps
        start = time.perf_counter()
        for _ in range(n_steps):
            for _ in range(substeps):
                for uid in ids:
                    apply_force(uid, -1, hover, origin, link_frame, physicsClientId=cid)
                step_simulation(physicsClientId=cid)
        return n_steps / (time.perf_counter() - start)
    finally:
        world.close()
