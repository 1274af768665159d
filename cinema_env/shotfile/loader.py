"""Load and validate scenario files (YAML) into `cinema_env.scene.Scenario`.

`load("dolly")` reads the library file ``cinema_env/shotfile/library/dolly.yaml``; `load(path)`
reads any file; `loads(text)` parses a string. Anything wrong raises one `ScenarioError` that
lists every problem found as ``<file>: <field path>: <what is wrong>``, with field paths written
as in the file (``drones[1].shot.rail``, ``actors[0].motion.speed_m_s``) and YAML syntax errors
located by line. The format is documented in ``docs/scenarios.md``; the per-value checks live in
`cinema_env.shotfile.schema`, the checks across the file here. A file is read only where it is a
regular file within `limits.MAX_FILE_BYTES`, decoded as UTF-8 and parsed by
`cinema_env.shotfile.yaml_reader` (bounded depth and alias expansion, YAML 1.2 scalars); rail
lengths are checked before any rail is built.
"""

from __future__ import annotations

import importlib.resources
import math
import os
import stat
import types
from collections.abc import Sequence
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Annotated, Any, Union, get_args, get_origin

import numpy as np
import yaml
from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from cinema_env.actors import RANDOM_WALK_CLEARANCE_M
from cinema_env.model import DEFAULT_PARAMS
from cinema_env.obstacles import UnmodelledObstacleError, planner_primitives
from cinema_env.procedural import GENERATED_PREFIX, generated_scenario, parse_generated_name
from cinema_env.rails import RailError, VirtualRail
from cinema_env.scene import (
    BetaChange,
    FlightVolume,
    FramingChange,
    FramingTarget,
    RailChange,
    RandomMotion,
    Scenario,
    Vec3,
    WaypointMotion,
    primitive_obstacles,
)
from cinema_env.shotfile import limits
from cinema_env.shotfile.schema import ScenarioFile
from cinema_env.shotfile.yaml_reader import read_yaml, short_repr

Problem = tuple[str, str]
"""(field path or "line N", what is wrong)."""

_DRONE_MARGIN_M = DEFAULT_PARAMS.bounding_radius_m
"""A drone must start at least its bounding radius (m) away from every obstacle."""
_FREE_GRID = 16
"""Points per side of the grid on which a random walk's region must have a free point."""
_EVENT_KEYS: dict[type, str] = {
    RailChange: "rail_change", FramingChange: "framing_change", BetaChange: "beta_change",
}


class ScenarioError(ValueError):
    """A scenario that cannot be loaded: the file, and each bad field's path and problem."""

    def __init__(self, source: str, problems: Sequence[Problem]) -> None:
        self.source = source
        """The file (or the ``source`` given to `loads`)."""
        self.problems = tuple(problems)
        """Every (field path, what is wrong) found; a YAML syntax error's path is "line N"."""
        super().__init__(
            "\n".join(f"{source}: {path}: {why}" if path else f"{source}: {why}"
                      for path, why in self.problems)
        )


def names() -> list[str]:
    """The library's scenario names, sorted (the stems of
    ``cinema_env/shotfile/library/*.yaml``)."""
    return sorted(
        entry.name.removesuffix(".yaml")
        for entry in _library().iterdir()
        if entry.name.endswith(".yaml")
    )


def load(name_or_path: str | os.PathLike[str]) -> Scenario:
    """The scenario named `name_or_path` in the library, or the one in that file.

    A string without a directory separator or a ``.yaml``/``.yml`` suffix is a library name;
    anything else (including every `os.PathLike`) is a path.
    """
    if isinstance(name_or_path, str) and name_or_path.startswith(GENERATED_PREFIX):
        return _generated(name_or_path)
    if isinstance(name_or_path, str) and not _looks_like_path(name_or_path):
        entry = _library() / f"{name_or_path}.yaml"
        if not entry.is_file():
            raise ScenarioError(
                name_or_path, [("", f"no such library scenario; known: {', '.join(names())}")]
            )
        source = f"cinema_env/shotfile/library/{entry.name}"
        return loads(_decoded(entry.read_bytes(), source), source=source)
    path = Path(name_or_path)
    return loads(_decoded(_read_bounded(path), str(path)), source=str(path))


def _generated(name: str) -> Scenario:
    """The procedural shot ``generated:SEED[:DRONES]`` (`cinema_env.procedural`)."""
    try:
        parsed = parse_generated_name(name)
        assert parsed is not None
        return generated_scenario(*parsed)
    except ValueError as error:
        raise ScenarioError(name, [("", str(error))]) from None


def loads(text: str, source: str = "<string>") -> Scenario:
    """The scenario described by YAML `text`; `source` names it in error messages."""
    return from_document(_parse_yaml(text, source), source)


def from_document(data: object, source: str = "<document>") -> Scenario:
    """The scenario described by already-parsed shot data (what a YAML file holds), validated
    and cross-checked like a file; `source` names it in error messages."""
    try:
        parsed = ScenarioFile.model_validate(data)
    except ValidationError as error:
        raise ScenarioError(source, [_describe(e) for e in error.errors()]) from None
    scenario = parsed.to_scene()
    problems = _cross_check(scenario)
    if problems:
        raise ScenarioError(source, problems)
    return scenario


def _read_bounded(path: Path) -> bytes:
    """The bytes of the regular file `path`, refused unread where it is larger than
    `limits.MAX_FILE_BYTES` or not a regular file (a device, a pipe or a folder could block
    or never end)."""
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            status = os.fstat(descriptor)
            if not stat.S_ISREG(status.st_mode):
                raise ScenarioError(str(path), [("", "not a regular file")])
            if status.st_size > limits.MAX_FILE_BYTES:
                raise ScenarioError(str(path), [("", _too_large(status.st_size, "bytes"))])
            data = os.read(descriptor, limits.MAX_FILE_BYTES + 1)
        finally:
            os.close(descriptor)
    except OSError as error:
        why = error.strerror or str(error)
        raise ScenarioError(str(path), [("", f"cannot read the file: {why}")]) from None
    if len(data) > limits.MAX_FILE_BYTES:
        raise ScenarioError(str(path), [("", _too_large(len(data), "bytes"))])
    return data


def _decoded(data: bytes, source: str) -> str:
    """`data` as UTF-8 text (a byte-order mark dropped); a ScenarioError locating the first
    byte that is not UTF-8."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        raise ScenarioError(source, [(
            f"line {line}",
            f"not UTF-8 text: byte 0x{data[error.start]:02x} at offset {error.start} "
            f"({error.reason})",
        )]) from None


def _too_large(size: int, unit: str) -> str:
    return f"the file has {size} {unit}, more than the limit of {limits.MAX_FILE_BYTES}"


def _library() -> Traversable:
    return importlib.resources.files("cinema_env.shotfile") / "library"


def _looks_like_path(text: str) -> bool:
    separators = {os.sep, "/"} | ({os.altsep} if os.altsep else set())
    return any(s in text for s in separators) or text.endswith((".yaml", ".yml"))


def _parse_yaml(text: str, source: str) -> dict[str, Any]:
    if len(text) > limits.MAX_FILE_BYTES:
        raise ScenarioError(source, [("", _too_large(len(text), "characters"))])
    try:
        data = read_yaml(text)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f"line {mark.line + 1}" if mark is not None else ""
        column = f" (column {mark.column + 1})" if mark is not None else ""
        syntax = isinstance(error, yaml.scanner.ScannerError | yaml.parser.ParserError)
        kind = "YAML syntax error" if syntax else "YAML error"
        problem = f"{kind}: {error.problem}{column}"
        raise ScenarioError(source, [(where, problem)]) from None
    except yaml.YAMLError as error:
        raise ScenarioError(source, [("", f"YAML error: {error}")]) from None
    if not isinstance(data, dict):
        kind = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ScenarioError(source, [("", f"expected a mapping of scenario keys, got {kind}")])
    return data


# --- pydantic errors, with paths as written in the file ---------------------------------------


def _describe(error: ErrorDetails) -> Problem:
    path, _ = _walk(error["loc"])
    kind = error["type"]
    if kind == "extra_forbidden":
        _, parent = _walk(error["loc"][:-1])
        allowed = f"; allowed keys: {', '.join(parent.model_fields)}" if parent else ""
        return path, f"unknown key{allowed}"
    if kind == "missing":
        return path, "missing required key"
    if kind == "value_error":
        return path, error["msg"].removeprefix("Value error, ")
    if kind.startswith("union_tag"):
        return path, error["msg"]
    return path, f"{error['msg']} (got {short_repr(error['input'])})"


def _walk(loc: tuple[int | str, ...]) -> tuple[str, type[BaseModel] | None]:
    """The file's field path for a pydantic error location, and the model found there (if any).

    Pydantic puts the ``type`` tag of a discriminated union in the location; the file has no
    such level, so it is dropped.
    """
    node: Any = ScenarioFile
    path = ""
    for key in loc:
        node = _strip_annotated(node)
        members = _union_models(node)
        if members and isinstance(key, str):
            node = next((m for m in members if key in get_args(m.model_fields["type"].annotation)),
                        None)
            continue
        if isinstance(key, int):
            path += f"[{key}]"
            args = get_args(node)
            node = args[0] if get_origin(node) in (list, tuple) and args else None
        else:
            path += f".{key}" if path else key
            is_model = isinstance(node, type) and issubclass(node, BaseModel)
            field = node.model_fields.get(key) if is_model else None
            node = _strip_optional(field.annotation) if field is not None else None
    node = _strip_annotated(node)
    model = node if isinstance(node, type) and issubclass(node, BaseModel) else None
    return path, model


def _union_models(node: Any) -> tuple[type[BaseModel], ...]:
    if get_origin(node) not in (Union, types.UnionType):
        return ()
    members = get_args(node)
    is_models = all(isinstance(m, type) and issubclass(m, BaseModel) for m in members)
    return members if is_models else ()


def _strip_annotated(annotation: Any) -> Any:
    return get_args(annotation)[0] if get_origin(annotation) is Annotated else annotation


def _strip_optional(annotation: Any) -> Any:
    if get_origin(annotation) in (Union, types.UnionType):
        rest = [a for a in get_args(annotation) if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return annotation


# --- checks across the file ---------------------------------------------------------------


def _cross_check(scenario: Scenario) -> list[Problem]:
    """Every problem that involves more than one value of a parsed scenario."""
    problems = _subject_rail_problems(scenario) or _rail_length_problems(scenario)
    if problems:  # (building such rails is what the limits exist to avoid)
        return problems
    ratio = scenario.physics_hz / scenario.control_hz
    if ratio < 1 or not math.isclose(ratio, round(ratio), abs_tol=1e-9):
        problems.append((
            "control_hz",
            f"physics_hz / control_hz = {scenario.physics_hz:g} / {scenario.control_hz:g} = "
            f"{ratio:g} must be a whole number of physics steps per control step",
        ))
    unmodelled = _unmodelled_obstacle_problems(scenario)
    if unmodelled:  # (the checks below need every obstacle's geometry)
        return problems + unmodelled
    obstacles = primitive_obstacles(scenario.obstacles)
    volume = scenario.flight_volume
    n_actors, n_drones = len(scenario.actors), len(scenario.drones)
    for i, drone in enumerate(scenario.drones):
        where = f"drones[{i}].start_position"
        start = np.asarray(drone.start_position)
        on_rail = drone.start_position == drone.shot.rail_points[0]
        note = " (the rail's first point)" if on_rail else ""
        if not volume.contains(start):
            problems.append((where, f"{drone.start_position}{note} {_outside(volume)}"))
        for obstacle in obstacles:
            if obstacle.contains(start, _DRONE_MARGIN_M):
                problems.append((
                    where,
                    f"{drone.start_position}{note} is inside obstacle {obstacle.name!r} "
                    f"(grown by the drone's {_DRONE_MARGIN_M} m radius)",
                ))
        relative = drone.shot.subject_rail is not None
        problems += _rail_problems(
            f"drones[{i}].shot.{'subject_rail' if relative else 'rail'}", drone.shot.rail_points,
            volume, " at time 0" if relative else "",
        )
        problems += _framing_problems(f"drones[{i}].shot.framing", drone.shot.framing, n_actors)
        if drone.zoom is not None:
            problems += [(f"drones[{i}].zoom.{name}", why) for name, why in drone.zoom.check()]
    for i, actor in enumerate(scenario.actors):
        motion = actor.motion
        where = f"actors[{i}].motion"
        if isinstance(motion, WaypointMotion):
            problems += _waypoint_problems(where, motion)
            points = [(f"{where}.waypoints[{k}]", p) for k, p in enumerate(motion.waypoints)]
        elif isinstance(motion, RandomMotion) and motion.start_xy is not None:
            x, y = motion.start_xy
            points = [(f"{where}.start_xy", (x, y, actor.height_m / 2))]
        else:
            points = []
            if isinstance(motion, RandomMotion) and not _has_free_point(
                motion, obstacles, actor.radius_m + RANDOM_WALK_CLEARANCE_M
            ):
                problems.append((where, (
                    f"the walking region {motion.region_min_xy} .. {motion.region_max_xy} has "
                    f"no point clear of the obstacles (on a {_FREE_GRID} x {_FREE_GRID} grid)"
                )))
        for path, point in points:
            for obstacle in obstacles:
                if obstacle.contains(np.asarray(point), actor.radius_m):
                    problems.append((path, f"{point} is inside obstacle {obstacle.name!r}"))
    for k, event in enumerate(scenario.events):
        where = f"events[{k}]"
        if not 0 <= event.time_s <= scenario.duration_s:
            problems.append((
                f"{where}.time_s",
                f"{_EVENT_KEYS[type(event)]} at {event.time_s:g} s is outside the shot "
                f"[0, {scenario.duration_s:g}] s",
            ))
        if event.drone >= n_drones:
            problems.append((
                f"{where}.drone", f"drone index {event.drone} does not exist (drones: {n_drones})"
            ))
        if isinstance(event, RailChange):
            problems += _rail_problems(f"{where}.rail", event.rail_points, volume)
        elif isinstance(event, FramingChange):
            problems += _framing_problems(f"{where}.framing", event.framing, n_actors)
    return problems


def _unmodelled_obstacle_problems(scenario: Scenario) -> list[Problem]:
    """Every obstacle the MPCC has no signed distance for (`planner_primitives`), by index and
    name: a shot the planner would fly blind into must not load."""
    problems: list[Problem] = []
    for i, obstacle in enumerate(scenario.obstacles):
        try:
            planner_primitives((obstacle,))
        except UnmodelledObstacleError as error:
            problems.append((f"obstacles[{i}]", str(error)))
    return problems


def _rail_length_problems(scenario: Scenario) -> list[Problem]:
    """Rails longer than `limits.MAX_RAIL_LENGTH_M`, or all of them where their summed length
    passes `limits.MAX_TOTAL_RAIL_LENGTH_M` (polylines: no rail is built)."""
    rails = [(f"drones[{i}].shot.rail", d.shot.rail_points) for i, d in enumerate(scenario.drones)]
    rails += [(f"events[{k}].rail", e.rail_points) for k, e in enumerate(scenario.events)
              if isinstance(e, RailChange)]
    lengths = [(where, float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()))
               for where, points in rails]
    problems = [
        (where, f"a rail {length:.6g} m long (at most {limits.MAX_RAIL_LENGTH_M:g} m)")
        for where, length in lengths if length > limits.MAX_RAIL_LENGTH_M
    ]
    total = sum(length for _, length in lengths)
    if not problems and total > limits.MAX_TOTAL_RAIL_LENGTH_M:
        problems.append(("", f"the rails are {total:.6g} m long together (at most "
                             f"{limits.MAX_TOTAL_RAIL_LENGTH_M:g} m)"))
    return problems


def _rail_problems(where: str, points: tuple[Vec3, ...], volume: FlightVolume,
                   when: str = "") -> list[Problem]:
    """A rail that cannot be built, or its points outside the volume (`when`: " at time 0"
    for a subject-relative rail's first placement, whose points are samples: the first
    outside one is named)."""
    try:
        VirtualRail(np.asarray(points, dtype=float))
    except RailError as error:
        return [(where, str(error))]
    outside = [k for k, p in enumerate(points) if not volume.contains(np.asarray(p))]
    if when and outside:
        point = tuple(round(v, 3) for v in points[outside[0]])
        return [(where, f"the rail{when} passes {point}, {_outside(volume)}")]
    return [(f"{where}[{k}]", f"rail point {points[k]} {_outside(volume)}") for k in outside]


def _subject_rail_problems(scenario: Scenario) -> list[Problem]:
    """Subject-relative rails naming a subject that does not exist, or one whose start (where
    the rail is first placed) is unknown."""
    problems: list[Problem] = []
    n_actors = len(scenario.actors)
    for i, drone in enumerate(scenario.drones):
        rail = drone.shot.subject_rail
        if rail is None:
            continue
        where = f"drones[{i}].shot.subject_rail.subject"
        if rail.subject >= n_actors:
            problems.append((where, f"subject index {rail.subject} does not exist "
                                    f"(actors: {n_actors})"))
        elif not drone.shot.rail_points:
            problems.append((where, (
                f"subject {rail.subject} walks randomly from an unknown start: give its "
                "motion a start_xy (the rail is first placed at the subject's start)"
            )))
    return problems


def _framing_problems(
    where: str, framing: tuple[FramingTarget, ...], n_actors: int
) -> list[Problem]:
    return [
        (f"{where}[{j}].subject",
         f"subject index {target.subject} does not exist (actors: {n_actors})")
        for j, target in enumerate(framing)
        if target.subject >= n_actors
    ]


def _has_free_point(motion: RandomMotion, obstacles: Sequence[Any], margin_m: float) -> bool:
    """Whether the region's centre or a point of a grid over it is clear of every obstacle
    (grown by `margin_m`), where a random walk could start."""
    (x0, y0), (x1, y1) = motion.region_min_xy, motion.region_max_xy
    grid = [((x0 + x1) / 2, (y0 + y1) / 2)] + [
        (x0 + (x1 - x0) * (i + 0.5) / _FREE_GRID, y0 + (y1 - y0) * (j + 0.5) / _FREE_GRID)
        for i in range(_FREE_GRID) for j in range(_FREE_GRID)
    ]
    return any(
        not any(o.contains_xy(np.array(xy), margin_m) for o in obstacles) for xy in grid
    )


def _waypoint_problems(where: str, motion: WaypointMotion) -> list[Problem]:
    problems: list[Problem] = []
    n = len(motion.waypoints)
    closed = motion.loop and n > 1
    n_legs = n if closed else n - 1
    for leg in range(n_legs):
        a, b = motion.waypoints[leg], motion.waypoints[(leg + 1) % n]
        if math.dist(a, b) == 0:
            problems.append((
                f"{where}.waypoints[{(leg + 1) % n}]",
                f"repeats waypoint {leg}: a leg of zero length",
            ))
    for key, values, count in (
        ("speeds_m_s", motion.speeds_m_s, max(n_legs, 1)),
        ("pauses_s", motion.pauses_s, n),
    ):
        if len(values) not in (1, count):
            problems.append((
                f"{where}.{key}", f"needs 1 value or {count} (got {len(values)})"
            ))
    return problems


def _outside(volume: FlightVolume) -> str:
    return f"is outside the flight volume {volume.min_corner} .. {volume.max_corner}"
