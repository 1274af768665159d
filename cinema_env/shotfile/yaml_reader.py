"""A bounded, safe YAML reader for scenario files, with the YAML 1.2 core schema's scalars.

`read_yaml(text)` gives the Python data of one YAML document, or raises `yaml.YAMLError`
(a `yaml.MarkedYAMLError` where the problem has a place in the file) for a syntax error, a
key repeated in one mapping, a document nested deeper than `limits.MAX_DEPTH`, one that
expands to more than `limits.MAX_VALUES` values (every alias counted at each use: an alias bomb
is refused before it is expanded), a recursive alias or more than one document.

Plain scalars follow the YAML 1.2 core schema rather than PyYAML's YAML 1.1: ``2e1`` and
``1e-6`` are numbers, ``012`` is twelve (``0o12`` is octal, ``0x1f`` hexadecimal), only
``true``/``false`` (any case style) are booleans (``yes``, ``no``, ``on``, ``off`` are strings)
and dates are strings. Only PyYAML's safe constructors run (no Python objects).
"""

from __future__ import annotations

import re
import reprlib
from collections.abc import Callable
from typing import Any

import yaml
from yaml.composer import Composer, ComposerError
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.events import Event, MappingStartEvent, SequenceStartEvent
from yaml.nodes import CollectionNode, MappingNode, Node, SequenceNode
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import BaseResolver
from yaml.scanner import Scanner

from cinema_env.shotfile import limits

_TAG = "tag:yaml.org,2002:"


class _CoreResolver(BaseResolver):
    """The YAML 1.2 core schema's implicit tags (null, bool, int, float) and the merge key."""

    yaml_implicit_resolvers: dict[str | None, list[tuple[str, re.Pattern[str]]]] = {}


for _tag, _pattern, _first in (
    ("bool", r"^(?:true|True|TRUE|false|False|FALSE)$", "tTfF"),
    ("null", r"^(?:~|null|Null|NULL|)$", ["~", "n", "N", ""]),
    ("int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$", "-+0123456789"),
    ("float", r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
              r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$", "-+0123456789."),
    ("merge", r"^(?:<<)$", "<"),
):
    _CoreResolver.add_implicit_resolver(_TAG + _tag, re.compile(_pattern), list(_first))


class _CoreConstructor(SafeConstructor):
    """PyYAML's safe constructors, with core-schema integers and no repeated keys."""

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        text = str(self.construct_scalar(node)).replace("_", "")
        sign, digits = (-1, text[1:]) if text.startswith("-") else (1, text.lstrip("+"))
        base = 8 if digits.startswith("0o") else 16 if digits.startswith("0x") else 10
        digits = digits[2:] if base != 10 else digits
        if not 0 < len(digits) <= limits.MAX_INTEGER_DIGITS:
            raise ConstructorError(
                None, None, f"an integer of {len(digits)} digits (at most "
                f"{limits.MAX_INTEGER_DIGITS})", node.start_mark,
            )
        try:
            return sign * int(digits, base)
        except ValueError:
            raise ConstructorError(
                None, None, f"not an integer: {text[:40]!r}", node.start_mark
            ) from None

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        mapping = super().construct_mapping(node, deep)
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node)
            if key in seen:
                raise ConstructorError(
                    "while reading a mapping", node.start_mark,
                    f"duplicate key {short_repr(key)}", key_node.start_mark,
                )
            seen.add(key)
        return mapping


# types-PyYAML bounds add_constructor's class to PyYAML's own loaders; any constructor works.
_CoreConstructor.add_constructor(  # type: ignore[type-var]
    _TAG + "int", _CoreConstructor.construct_yaml_int
)
_CoreConstructor.add_constructor(  # type: ignore[type-var]
    _TAG + "map", _CoreConstructor.construct_yaml_map
)


class _DepthLimit(Composer):
    """PyYAML's composer with a nesting limit (its recursion would otherwise overflow)."""

    _depth = 0
    check_event: Callable[..., bool]
    peek_event: Callable[[], Event]
    """(The parser's, from the loader class this composer is mixed into.)"""

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        if not self.check_event(SequenceStartEvent, MappingStartEvent):
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > limits.MAX_DEPTH:
                # (types-PyYAML gives libyaml's marks a type of their own, which PyYAML's
                # errors take alike.)
                raise ComposerError(
                    None, None, f"nested deeper than {limits.MAX_DEPTH} levels",
                    self.peek_event().start_mark,  # type: ignore[arg-type]
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _PythonLoader(Reader, Scanner, Parser, _DepthLimit, _CoreConstructor, _CoreResolver):
    """PyYAML's pure-Python scanner and parser under the bounded composer."""

    def __init__(self, text: str) -> None:
        Reader.__init__(self, text)
        Scanner.__init__(self)
        Parser.__init__(self)
        _DepthLimit.__init__(self)
        _CoreConstructor.__init__(self)
        _CoreResolver.__init__(self)


try:
    from yaml._yaml import CParser
except ImportError:
    _LIBYAML = False
else:
    _LIBYAML = True
"""Whether PyYAML was built with libyaml, whose scanner and parser (C) are then used; else
PyYAML's Python ones."""

if _LIBYAML:

    class _CLoader(_DepthLimit, CParser, _CoreConstructor, _CoreResolver):
        """libyaml's scanner and parser (their events) under the bounded Python composer."""

        def __init__(self, text: str) -> None:
            CParser.__init__(self, text)
            _DepthLimit.__init__(self)
            _CoreConstructor.__init__(self)
            _CoreResolver.__init__(self)


def read_yaml(text: str) -> Any:
    """The data of the single YAML document `text` (see the module docstring)."""
    loader = _CLoader(text) if _LIBYAML else _PythonLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expansion(node)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def _check_expansion(root: Node) -> None:
    """Refuse a node graph whose aliases expand it past `limits.MAX_VALUES` values or
    `limits.MAX_DEPTH` levels, or that contains itself; iterative, each node visited once."""
    sizes: dict[int, tuple[int, int]] = {}
    """id(node) -> (values, depth) of its expansion."""
    open_nodes: set[int] = set()
    stack: list[tuple[Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if key in sizes:
            continue
        children = _children(node)
        if children_done:
            open_nodes.discard(key)
            values = 1 + sum(sizes[id(c)][0] for c in children)
            depth = (1 if isinstance(node, CollectionNode) else 0) + max(
                (sizes[id(c)][1] for c in children), default=0
            )
            if values > limits.MAX_VALUES or depth > limits.MAX_DEPTH:
                what = (f"more than {limits.MAX_VALUES} values" if values > limits.MAX_VALUES
                        else f"nesting deeper than {limits.MAX_DEPTH} levels")
                raise ComposerError(
                    None, None, f"aliases expand the document to {what}", node.start_mark
                )
            sizes[key] = (values, depth)
            continue
        if key in open_nodes:
            raise ComposerError(None, None, "a recursive alias (a value containing itself)",
                                node.start_mark)
        open_nodes.add(key)
        stack.append((node, True))
        for child in children:
            if id(child) in open_nodes:
                raise ComposerError(None, None, "a recursive alias (a value containing itself)",
                                    child.start_mark)
            if id(child) not in sizes:
                stack.append((child, False))


def _children(node: Node) -> list[Node]:
    if isinstance(node, SequenceNode):
        return list(node.value)
    if isinstance(node, MappingNode):
        return [item for pair in node.value for item in pair]
    return []


def short_repr(value: Any, width: int = 60) -> str:
    """`value`'s repr in at most `width` characters, in bounded work for any value (nested,
    shared or huge: only the first few items of the first levels are looked at)."""
    shown = _REPR.repr(value)
    return shown if len(shown) <= width else shown[: width - 3] + "..."


_REPR = reprlib.Repr()
for _name, _limit in (("maxlevel", 2), ("maxlist", 4), ("maxtuple", 4), ("maxdict", 4),
                      ("maxset", 4), ("maxfrozenset", 4), ("maxstring", 50), ("maxother", 50),
                      ("maxlong", 40)):
    setattr(_REPR, _name, _limit)
