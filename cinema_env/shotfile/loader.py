"""Load and validate scenario files (YAML) into `cinema_env.scene.Scenario`.

`load("dolly")` reads the library file ``cinema_env/shotfile/library/dolly.yaml``; `load(path)`
reads any file; `loads(text)` parses a string. Anything wrong raises one `ScenarioError` that
lists every problem found as ``<file>: <field path>: <what is wrong>``, with field paths written
as in the file (``drones[1].shot.rail``, ``actors[0].motion.speed_m_s``) and YAML syntax errors
located by line. The format is documented in ``docs/scenarios.md``; the per-value checks live in
`cinema_env.shotfile.schema`, the checks across the file in `cinema_env.shotfile.cross_checks`
(rail lengths before any rail is built). A file is read only where it is a regular file within
`limits.MAX_FILE_BYTES`, decoded as UTF-8 and parsed by `cinema_env.shotfile.yaml_reader`
(bounded depth and alias expansion, YAML 1.2 scalars).
"""

from __future__ import annotations

import importlib.resources
import os
import stat
import types
from collections.abc import Sequence
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Annotated, Any, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from cinema_env.procedural import GENERATED_PREFIX, generated_scenario, parse_generated_name
from cinema_env.scene import Scenario
from cinema_env.shotfile import limits
from cinema_env.shotfile.cross_checks import Problem, cross_check
from cinema_env.shotfile.schema import ScenarioFile
from cinema_env.shotfile.yaml_reader import read_yaml, short_repr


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
    problems = cross_check(scenario)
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
