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
MAX_BODIES = 64
"""The most drones, and the most actors, a slot takes."""
MAX_CONTACTS = 4096
"""The most contact points recorded per control step (the rest are counted as dropped)."""
TICK_CONFIG = ("drones", "actors", "obstacles", "clearance", "contact_queries")
"""The integer table: drone count M, actor count K, obstacle box count, whether the clearance
geometry is bound (1) or not (0), and the physics steps whose contacts were queried (counted
by the plugin)."""
TICK_BUFFERS = (
    "measurements", "commands", "state0", "state1", "wrenches", "positions", "gimbals",
    "model_states", "velocities", "actor_start", "limits", "inputs", "actor_end",
    "actor_velocities", "obstacle_boxes", "actor_boxes", "clearance", "contact_positions",
)
"""The address table: the arrays `TickPlugin.bind` and `bind_clearance` take, by name."""
TICK_LIMITS = (("u_max", INPUT_DIM), ("gimbal_low", 2), ("gimbal_high", 2), ("gimbal_rate", 1),
               ("dt", 1))
"""The ``limits`` array: u_max (6), the gimbals' low and high bounds (2 each, rad), their rate
limit (rad/s) and the physics step (s)."""
TICK_CLEARANCE = ("drone_radius", "ground_z", "margin")
"""The ``clearance`` array: `ClearanceGeometry`'s drone radius, ground height and margin (m)."""


def tables_header() -> str:
    """The C enums of the plugin's sizes (N_*) and tables (C_*, B_*, L_*, R_* with a *_SIZE
    each), from the Python definitions."""
    sizes = {"input": INPUT_DIM, "command": COMMAND_SIZE, "measurement": MEASUREMENT_SIZE,
             "wrench": WRENCH_SIZE, "state": STATE_DIM, "max_bodies": MAX_BODIES,
             "max_contacts": MAX_CONTACTS, "world_frame": pb.WORLD_FRAME}
    lines = [
        "enum { " + ", ".join(f"N_{name.upper()} = {value}" for name, value in sizes.items())
        + " };"
    ]
    for prefix, names in (("C", TICK_CONFIG), ("B", TICK_BUFFERS), ("R", TICK_CLEARANCE)):
        entries = ", ".join(f"{prefix}_{name.upper()}" for name in (*names, "size"))
        lines.append(f"enum {{ {entries} }};")
    offsets, start = [], 0
    for name, size in TICK_LIMITS:
        offsets.append(f"L_{name.upper()} = {start}")
        start += size
    lines.append("enum { " + ", ".join([*offsets, f"L_SIZE = {start}"]) + " };")
    return "\n".join(lines) + "\n"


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
        {"tick_plugin.cpp": _SOURCE.read_text(), "inner_loop.c": generator.dump(),
         "tick_plugin_tables.h": tables_header()},
        "tick_plugin.cpp", flags,
        libraries=(str(pybullet_library), f"-Wl,-rpath,{pybullet_library.parent}"),
        compiler_variable="CXX", default_compiler="c++",
    )
    library = open_library(path, {
        "cinema_tick_claim": (ctypes.c_int, None),
        "cinema_tick_bind": (ctypes.c_int, [ctypes.c_int, *[ctypes.c_void_p] * 4]),
        "cinema_tick_run": (ctypes.c_int, [
            ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p,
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
        self._config = np.zeros(len(TICK_CONFIG), dtype=np.int64)
        """`TICK_CONFIG` (the plugin counts its contact queries here)."""
        self._buffers = np.zeros(len(TICK_BUFFERS), dtype=np.uintp)
        """`TICK_BUFFERS`' addresses."""
        self._ids = np.zeros(0, dtype=np.int64)
        """The drones' body ids, then the actors'."""
        self._contacts = np.zeros((MAX_CONTACTS, 3), dtype=np.int64)
        """Per contact point of the last step: physics step index, body A, body B."""
        self._contact_positions = np.zeros((MAX_CONTACTS, 6))
        """Per contact point of the last step: its positions on A and on B (m, world)."""
        self.positions = np.zeros((0, 3))
        self._bound: dict[str, np.ndarray] = {}
        """The arrays the plugin reads and writes, by `TICK_BUFFERS` name, kept alive here."""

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
        start positions; `limits` is laid out as `TICK_LIMITS`; `step_inputs` are `inputs`,
        `actor_end` and `actor_velocities`, `outputs` `states` and `velocities`."""
        m, k = len(drone_ids), len(actor_ids)
        if m > MAX_BODIES or k > MAX_BODIES:
            raise ValueError(f"the tick plugin takes at most {MAX_BODIES} drones and actors")
        self.positions = np.zeros((m, 3))
        inputs, actor_end, actor_velocities = step_inputs
        model_states, velocities = outputs
        for name, array, shape in (
            ("measurements", measurements, (MEASUREMENT_SIZE * m,)),
            ("commands", commands, (COMMAND_SIZE * m,)),
            ("state0", states[0], (LOOP_STATE_SIZE * m,)),
            ("state1", states[1], (LOOP_STATE_SIZE * m,)),
            ("wrenches", wrenches, (WRENCH_SIZE * m,)),
            ("positions", self.positions, (m, 3)),
            ("gimbals", gimbals, (m, 2)),
            ("model_states", model_states, (m, STATE_DIM)),
            ("velocities", velocities, (m, 3)),
            ("actor_start", actor_start, (k, 3)),
            ("limits", limits, (sum(size for _, size in TICK_LIMITS),)),
            ("inputs", inputs, (m, INPUT_DIM)),
            ("actor_end", actor_end, (k, 3)),
            ("actor_velocities", actor_velocities, (k, 3)),
            ("contact_positions", self._contact_positions, (MAX_CONTACTS, 6)),
        ):
            self._set_buffer(name, bound_array(array, shape, name.replace("_", " ")))
        self._config[TICK_CONFIG.index("drones")] = m
        self._config[TICK_CONFIG.index("actors")] = k
        self._ids = np.array([*drone_ids, *actor_ids], dtype=np.int64)
        self._library.cinema_tick_bind(
            self.slot, self._config.ctypes.data, self._buffers.ctypes.data,
            self._ids.ctypes.data, self._contacts.ctypes.data,
        )

    def _set_buffer(self, name: str, array: np.ndarray) -> None:
        self._bound[name] = array
        self._buffers[TICK_BUFFERS.index(name)] = array.ctypes.data

    def bind_clearance(self, geometry: ClearanceGeometry) -> None:
        """Skip the contact query in physics steps where every drone is clear of `geometry`
        (see `ClearanceGeometry`); without it every physics step is queried."""
        obstacles = np.ascontiguousarray(geometry.obstacle_boxes, dtype=float)
        actors = np.ascontiguousarray(geometry.actor_boxes, dtype=float)
        n_actors = int(self._config[TICK_CONFIG.index("actors")])
        self._set_buffer("obstacle_boxes",
                         bound_array(obstacles, (obstacles.size // 6, 6), "obstacle boxes"))
        self._set_buffer("actor_boxes", bound_array(actors, (n_actors, 6), "actor boxes"))
        scalars = {"drone_radius": geometry.drone_radius_m, "ground_z": geometry.ground_z_m,
                   "margin": geometry.clearance_m}
        self._set_buffer("clearance", np.array([scalars[name] for name in TICK_CLEARANCE]))
        self._config[TICK_CONFIG.index("obstacles")] = len(obstacles)
        self._config[TICK_CONFIG.index("clearance")] = 1

    @property
    def contact_queries(self) -> int:
        """How many physics steps had their contacts queried (the others had every drone
        clear of everything) since the plugin was loaded."""
        return int(self._config[TICK_CONFIG.index("contact_queries")])

    def step(self, substeps: int, current: int
             ) -> tuple[int, list[tuple[int, int, int, tuple[float, ...], tuple[float, ...]]]]:
        """One control step of `substeps` physics steps (`cinema_tick_run`) from the bound
        inputs, actor ends and velocities, the actors moving linearly from the bound start,
        with the loop state in array `current`. Returns the array now holding it and the
        contacts as (physics step index, body A, body B, point on A, point on B)."""
        n_contacts = self._run(
            self._slot_argument, ctypes.c_int(substeps), ctypes.c_int(current), *self._outputs
        )
        if self._dropped.value:
            _LOG.warning("tick plugin: %d contact points of this control step did not fit its "
                         "buffer and were not examined", self._dropped.value)
        if not n_contacts:
            return self._current.value, []
        contacts = [
            (substep, a, b, tuple(points[:3]), tuple(points[3:]))
            for (substep, a, b), points in zip(
                self._contacts[:n_contacts].tolist(),
                self._contact_positions[:n_contacts].tolist(), strict=True,
            )
        ]
        return self._current.value, contacts

    def release(self) -> None:
        """Free the slot (the client's disconnect unloads the plugin)."""
        self._library.cinema_tick_release(self.slot)
