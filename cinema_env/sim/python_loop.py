"""`PythonPhysicsLoop`: a control step's physics steps driven from Python.

The Python reference of the tick plugin (`cinema_env.sim.tick_plugin`, ``tick_plugin.cpp``),
which makes the same PyBullet calls in the same order with the same numbers from C inside
PyBullet's tick; the World runs this loop where the plugin is not used (the GUI, no C++
compiler, ``tick_plugin=False``). Per physics step: the actors' kinematic poses along their
linear path, the inner loops' wrenches (`cinema_env.sim.inner_loop`), one physics step, the
drones' read-out packed into the inner loops' measurement buffer and the contact query.

Frames and units: world ENU, body FLU, SI units. The hot loop calls pybullet's module
functions with positional arguments, the physics client id last (no keyword parsing).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np
import pybullet as pb

from cinema_env.model import U_GIMBAL_PITCH_RATE, U_GIMBAL_YAW_RATE
from cinema_env.sim.contacts import ContactCollector
from cinema_env.sim.gimbal import Gimbals
from cinema_env.sim.inner_loop import COMMAND_SIZE, MEASUREMENT_SIZE, WRENCH_SIZE, InnerLoops

IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)
ZERO3 = (0.0, 0.0, 0.0)


class PythonPhysicsLoop:
    """The physics steps of one control step on a built World's bodies and arrays.

    cid: the physics client; drone_ids, actor_ids: the bodies in scenario order; loops,
    gimbals, collector: the World's inner loops, gimbals and contact collector; u_max (6,) the
    input limits; dt_s and substeps: the physics step (s) and the physics steps per control
    step. The arrays and the list are the World's, read and written in place: inputs (M, 6),
    actor_targets and actor_target_velocities (K, 3) (the caller's), actor_positions (K, 3)
    the actors' body centres at the end of the last step, positions the drones' centres of
    mass (m, world) at the last read-out.
    """

    def __init__(
        self, cid: int, drone_ids: tuple[int, ...], actor_ids: tuple[int, ...],
        loops: InnerLoops, gimbals: Gimbals, collector: ContactCollector, u_max: np.ndarray,
        dt_s: float, substeps: int, inputs: np.ndarray, actor_targets: np.ndarray,
        actor_target_velocities: np.ndarray, actor_positions: np.ndarray,
        positions: list[Sequence[float]],
    ) -> None:
        self._cid = cid
        self._drone_ids = drone_ids
        self._actor_ids = actor_ids
        self._loops = loops
        self._gimbals = gimbals
        self._collector = collector
        self._u_max = u_max
        self._dt = dt_s
        self._substeps = substeps
        self._inputs = inputs
        self._actor_targets = actor_targets
        self._actor_target_velocities = actor_target_velocities
        self._actor_positions = actor_positions
        self._positions = positions
        self._path_fractions = np.arange(1, substeps + 1)[:, None, None] / substeps
        """(substeps, 1, 1): the fraction of a control step done at the end of each physics
        step, at which the actors' linear motion is sampled."""
        self._pack_measurements = struct.Struct(
            f"{MEASUREMENT_SIZE * len(drone_ids)}d"
        ).pack_into
        """Packs every drone's read-out (`InnerLoops.measurements`) at once."""

    def step(self, first_step: int) -> None:
        """Run the control step's physics steps, numbered from `first_step` + 1 (a contact's
        time is its step's number times dt); the contacts go to the collector."""
        actor_ids = self._actor_ids
        end = self._actor_targets
        u_max = self._u_max
        u = np.minimum(np.maximum(self._inputs, -u_max), u_max)
        cid = self._cid
        dt = self._dt
        loops = self._loops
        loops.commands[:] = u[:, :COMMAND_SIZE].ravel()
        self._gimbals.advance(
            u[:, U_GIMBAL_PITCH_RATE : U_GIMBAL_YAW_RATE + 1], self._substeps * dt
        )
        start = self._actor_positions
        # Actor positions at the end of every physics step, (substeps, K, 3).
        path = start + self._path_fractions * (end - start)
        self._actor_positions[:] = end
        reset_velocity = pb.resetBaseVelocity
        for uid, v in zip(actor_ids, self._actor_target_velocities.tolist(), strict=True):
            reset_velocity(uid, v, ZERO3, cid)
        actor_path = path.tolist()

        # The read-out of every drone is packed at once into the inner loops' measurement
        # buffer for the next step.
        uids = self._drone_ids
        drone_rows = [(uid, WRENCH_SIZE * j) for j, uid in enumerate(uids)]
        positions = self._positions
        advance = loops.advance
        wrenches = loops.wrenches
        measurements = loops.measurements.data
        pack = self._pack_measurements
        collector = self._collector
        get_pose = pb.getBasePositionAndOrientation
        get_velocity = pb.getBaseVelocity
        apply_force = pb.applyExternalForce
        apply_torque = pb.applyExternalTorque
        reset_pose = pb.resetBasePositionAndOrientation
        step_simulation = pb.stepSimulation
        get_contacts = pb.getContactPoints
        world_frame = pb.WORLD_FRAME
        steps = first_step
        for actor_positions_now in actor_path:
            for uid, p in zip(actor_ids, actor_positions_now, strict=True):
                reset_pose(uid, p, IDENTITY_QUATERNION, cid)
            advance()
            w = wrenches.tolist()
            for (uid, k), centre in zip(drone_rows, positions, strict=True):
                apply_force(uid, -1, w[k : k + 3], centre, world_frame, cid)
                apply_torque(uid, -1, w[k + 3 : k + 6], world_frame, cid)
            step_simulation(cid)
            steps += 1
            read: list[float] = []
            for j, uid in enumerate(uids):
                positions[j], orientation = get_pose(uid, cid)
                linear, angular = get_velocity(uid, cid)
                read += orientation
                read += linear
                read += angular
            pack(measurements, 0, *read)
            contacts = get_contacts(physicsClientId=cid)
            if contacts:
                collector.add(contacts, steps * dt)
