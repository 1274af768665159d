"""The World's physics-step loop run inside PyBullet's tick by a small C++ plugin.

Per physics step the World must pose the kinematic actors, run the drones' inner loops, apply
their wrenches, step, read every drone's pose and velocity and collect the contacts. Made from
Python, those PyBullet calls alone bound the env's speed (`cinema bench-env`'s floor loop;
docs/design/pybullet_plugin.md has the figures). `tick_plugin.cpp` makes the same calls through
PyBullet's C API from its pre- and post-tick callbacks, with the inner loops' CasADi-generated C
code compiled in; Python then makes one call per control step, which also does World.step's work
around the physics steps (input clipping, gimbals, the actors' velocities and linear path, the
drones' model-layout states) and submits the physics steps from C, and the numbers are
bit-identical (same doubles read, same compiled arithmetic with ``-ffp-contract=off``, same
commands in the same order). Two things make it cheaper than the same calls from Python: it
takes each command's status straight from PyBullet's in-process client instead of through
``b3SubmitClientCommandAndWaitStatus``'s timeout clock, and it skips the contact query of a
physics step in which every drone is clear of everything (`bind_clearance`), where the query
could only return no drone contact.

`TickPlugin.load` builds the library once per inner-loop configuration
(`cinema_env.symbolic.compiled_library`, in the native-code cache) and loads it into a client;
it returns None (and the World keeps its Python loop) where there is no C++ compiler, the
pybullet version is not the one whose C API the plugin restates, `TICK_PLUGIN_ENV` is "off",
or building or loading fails.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.metadata
import logging
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pybullet as pb

from cinema_env.model import INPUT_DIM, STATE_DIM, QuadrotorParams
from cinema_env.sim.contacts import ClearanceGeometry
from cinema_env.sim.inner_loop import (
    COMMAND_SIZE,
    LOOP_STATE_SIZE,
    MEASUREMENT_SIZE,
    WRENCH_SIZE,
    team_loop_function,
)
from cinema_env.symbolic import (
    SHARED_LIBRARY_FLAGS,
    bound_array,
    compiled_library,
    open_library,
    preconverted_call,
)

_LOG = logging.getLogger(__name__)

TICK_PLUGIN_ENV = "CINEMA_ENV_TICK_PLUGIN"
"""Environment variable: "off" keeps the World's physics loop in Python."""
SUPPORTED_PYBULLET = "3.2.7"
"""The pybullet release whose C API and plugin ABI `tick_plugin.cpp` restates."""
_SOURCE = Path(__file__).with_name("tick_plugin.cpp")
_MAX_IW, _MAX_W = 1024, 65536
"""Work vector sizes compiled into the plugin (CasADi integers and doubles)."""


@functools.lru_cache(maxsize=32)
def _plugin_library(
    params: QuadrotorParams, dt_s: float, n_drones: int
) -> tuple[Path, ctypes.CDLL] | None:
    """The plugin built (once per process and configuration; on disk, once per machine) for
    `team_loop_function(params, dt_s, n_drones)`, and its library opened for ctypes."""
    try:
        if importlib.metadata.version("pybullet") != SUPPORTED_PYBULLET:
            return None
    except importlib.metadata.PackageNotFoundError:
        return None
    inner_loop = team_loop_function(params, dt_s, n_drones)
    if inner_loop.sz_iw() > _MAX_IW or inner_loop.sz_w() > _MAX_W:
        return None
    generator = ca.CodeGenerator(f"{inner_loop.name()}.c")
    generator.add(inner_loop)
    pybullet_library = Path(pb.__file__)
    flags = ("-O2", *SHARED_LIBRARY_FLAGS, "-fvisibility=hidden",
             "-Wl,-Bsymbolic", f"-DINNER_LOOP={inner_loop.name()}",
             '-DINNER_LOOP_SOURCE="inner_loop.c"')
    path = compiled_library(
        f"cinema_tick_{inner_loop.name()}",
        {"tick_plugin.cpp": _SOURCE.read_text(), "inner_loop.c": generator.dump()},
        "tick_plugin.cpp", flags,
        libraries=(str(pybullet_library), f"-Wl,-rpath,{pybullet_library.parent}"),
        compiler_variable="CXX", default_compiler="c++",
    )
    library = open_library(path, {
        "cinema_tick_claim": (ctypes.c_int, None),
        "cinema_tick_bind": (ctypes.c_int, None),
        "cinema_tick_run": (ctypes.c_int, [
            ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p,
        ]),
        "cinema_tick_contact_queries": (ctypes.c_longlong, [ctypes.c_int]),
        "cinema_tick_bind_clearance": (None, [
            ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
            ctypes.c_double, ctypes.c_double,
        ]),
    })
    if path is None or library is None:
        return None
    return path, library


class TickPlugin:
    """The plugin loaded into one client, bound to one World's buffers.

    measurements (M*10), commands (M*4), the two loop-state arrays (M*6) and wrenches (M*6)
    are `InnerLoops`' arrays, `gimbals` (M,2) the gimbal angles and `actor_start` (K,3) the
    actors' centres at the start of a step (m, world), all the World's, advanced in place.
    `inputs` (M,6) the physical inputs (clipped by the plugin), `actor_end` (K,3) the actors'
    centres at the end of the step (m, world) and `actor_velocities` (K,3) their velocities
    (m/s, world) are the World's too, filled by it before each `step`; `states` (M,10) the
    drones' model-layout states (roll, pitch and yaw as pybullet's getEulerFromQuaternion gives
    them) and `velocities` (M,3) their linear velocities (m/s, world), the World's, written by
    every `step`. Owned here: `positions` (M,3), the drones' base positions (m, world), where
    their forces are applied. All must stay alive and in place while bound.
    """

    def __init__(self, library: ctypes.CDLL, path: Path, slot: int, plugin_id: int) -> None:
        self._library = library
        self.path = path
        self.slot = slot
        self.plugin_id = plugin_id
        self._current = ctypes.c_int(0)
        self._dropped = ctypes.c_int(0)
        self._run, converted = preconverted_call(
            library, "cinema_tick_run",
            (slot, 0, 0, ctypes.addressof(self._current), ctypes.addressof(self._dropped)),
        )
        self._slot_argument, self._outputs = converted[0], converted[3:]
        self._substep = ctypes.c_int(0)
        self._bodies = (ctypes.c_int * 2)()
        self._points = (ctypes.c_double * 6)()
        self.positions = np.zeros((0, 3))
        self._bound: tuple[np.ndarray, ...] = ()
        """The World's arrays the plugin writes into, kept alive with it."""
        self._n_actors = 0
        self._clearance: tuple[np.ndarray, ...] = ()
        """The clearance boxes the plugin reads, kept alive with it."""

    @classmethod
    def load(cls, client_id: int, params: QuadrotorParams, dt_s: float, n_drones: int
             ) -> TickPlugin | None:
        """Load the plugin for `n_drones` drones' inner loops (`params`, physics step `dt_s`)
        into PyBullet client `client_id`, or None."""
        if os.environ.get(TICK_PLUGIN_ENV, "") == "off":
            return None
        built = _plugin_library(params, dt_s, n_drones)
        if built is None:
            return None
        path, library = built
        slot = library.cinema_tick_claim()
        if slot < 0:
            return None
        library.cinema_tick_bind_next_load(slot)
        plugin_id = pb.loadPlugin(str(path), "_cinema_tick", physicsClientId=client_id)
        if plugin_id < 0:
            library.cinema_tick_release(slot)
            return None
        return cls(library, path, slot, plugin_id)

    def bind(self, drone_ids: tuple[int, ...], actor_ids: tuple[int, ...],
             measurements: np.ndarray, commands: np.ndarray,
             states: tuple[np.ndarray, np.ndarray], wrenches: np.ndarray, gimbals: np.ndarray,
             actor_start: np.ndarray, limits: np.ndarray,
             step_inputs: tuple[np.ndarray, np.ndarray, np.ndarray],
             outputs: tuple[np.ndarray, np.ndarray]) -> None:
        """Point the plugin at a World's bodies, InnerLoops arrays, gimbal angles and actor
        start positions; `limits` holds u_max (6), the gimbals' low and high bounds (2 each,
        rad), their rate limit (rad/s) and the physics step (s); `step_inputs` are `inputs`,
        `actor_end` and `actor_velocities`, `outputs` `states` and `velocities`."""
        m, k = len(drone_ids), len(actor_ids)
        self._n_actors = k
        self.positions = np.zeros((m, 3))
        inputs, actor_end, actor_velocities = step_inputs
        model_states, velocities = outputs
        drones = (ctypes.c_int * max(1, m))(*drone_ids)
        actors = (ctypes.c_int * max(1, k))(*actor_ids)
        arrays = [
            bound_array(array, shape, name) for array, shape, name in (
                (measurements, (MEASUREMENT_SIZE * m,), "measurements"),
                (commands, (COMMAND_SIZE * m,), "commands"),
                (states[0], (LOOP_STATE_SIZE * m,), "loop states"),
                (states[1], (LOOP_STATE_SIZE * m,), "loop states"),
                (wrenches, (WRENCH_SIZE * m,), "wrenches"),
                (self.positions, (m, 3), "positions"),
                (gimbals, (m, 2), "gimbal angles"),
                (model_states, (m, STATE_DIM), "model states"),
                (velocities, (m, 3), "velocities"),
                (actor_start, (k, 3), "actor starts"),
                (limits, (INPUT_DIM + 6,), "limits"),
                (inputs, (m, INPUT_DIM), "inputs"),
                (actor_end, (k, 3), "actor ends"),
                (actor_velocities, (k, 3), "actor velocities"),
            )
        ]
        self._bound = tuple(arrays)
        ok = self._library.cinema_tick_bind(
            self.slot, m, drones, len(actor_ids), actors,
            *[a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) for a in arrays],
        )
        if not ok:
            raise ValueError("too many bodies for the tick plugin")

    def bind_clearance(self, geometry: ClearanceGeometry) -> None:
        """Skip the contact query in physics steps where every drone is clear of `geometry`
        (see `ClearanceGeometry`); without it every physics step is queried."""
        obstacles = np.ascontiguousarray(geometry.obstacle_boxes, dtype=float)
        actors = np.ascontiguousarray(geometry.actor_boxes, dtype=float)
        bound_array(obstacles, (obstacles.size // 6, 6), "obstacle boxes")
        bound_array(actors, (self._n_actors, 6), "actor boxes")
        self._clearance = (obstacles, actors)
        self._library.cinema_tick_bind_clearance(
            self.slot, len(obstacles), obstacles.ctypes.data, actors.ctypes.data,
            geometry.drone_radius_m, geometry.ground_z_m, geometry.clearance_m,
        )

    @property
    def contact_queries(self) -> int:
        """How many physics steps had their contacts queried (the others had every drone
        clear of everything) since the plugin was loaded."""
        return int(self._library.cinema_tick_contact_queries(self.slot))

    def step(self, substeps: int, current: int
             ) -> tuple[int, list[tuple[int, int, int, tuple[float, ...], tuple[float, ...]]]]:
        """One control step of `substeps` physics steps (`cinema_tick_run`) from the bound
        inputs, actor ends and velocities, the actors moving linearly from the bound start,
        with the loop state in array `current`. Returns the array now holding it and the
        contacts as (physics step index, body A, body B, point on A, point on B)."""
        library = self._library
        n_contacts = self._run(
            self._slot_argument, ctypes.c_int(substeps), ctypes.c_int(current), *self._outputs
        )
        if self._dropped.value:
            _LOG.warning("tick plugin: %d contact points of this control step did not fit its "
                         "buffer and were not examined", self._dropped.value)
        contacts = []
        for i in range(n_contacts):
            library.cinema_tick_contact(
                self.slot, i, ctypes.byref(self._substep), self._bodies, self._points
            )
            points = tuple(self._points)
            contacts.append(
                (self._substep.value, self._bodies[0], self._bodies[1], points[:3], points[3:])
            )
        return self._current.value, contacts

    def release(self) -> None:
        """Free the slot (the client's disconnect unloads the plugin)."""
        self._library.cinema_tick_release(self.slot)
