"""Shots as data, their loader and validator, the benchmark runner and the ``cinema`` CLI."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from scenarios.loader import ScenarioError, load, loads, names

__all__ = ["ScenarioError", "load", "loads", "names"]


def __getattr__(name: str) -> Any:
    """The loader's public names, imported on first use: ``cinema --help`` stays fast."""
    if name in __all__:
        from scenarios import loader

        return getattr(loader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
