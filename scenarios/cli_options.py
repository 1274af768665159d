"""What every ``cinema`` subcommand shares: argument types, common options and one-line errors.

- Lists are comma-separated everywhere (`comma_list`); counts are checked by `int_at_least`.
- ``--no-progress`` on every subcommand that draws a bar; a bar is also off whenever stderr is
  not a terminal (`progress_enabled`).
- ``--trusted`` wherever a checkpoint can load (`add_trusted`).
- `CommandError`: bad input found after parsing; ``cinema`` prints ``cinema SUB: message`` on
  one line and exits 2. `MissingExtraError` is one: a module of an optional extra that is not
  installed, named with the ``pip install`` line that fixes it (`require`, `missing_extra`).

Standard library only: importing this module must not slow down ``cinema --help``.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from collections.abc import Callable, Iterable
from typing import TypeVar

T = TypeVar("T")

EXTRA_OF_MODULE: dict[str, tuple[str, str]] = {
    "matplotlib": ("matplotlib", "viz"),
    "imageio": ("imageio", "viz"),
    "imageio_ffmpeg": ("imageio-ffmpeg", "viz"),
    "rerun": ("rerun-sdk", "viz"),
    "moviepy": ("moviepy", "viz"),
    "torch": ("torch", "rl"),
    "stable_baselines3": ("stable-baselines3", "rl"),
    "tensorboard": ("tensorboard", "rl"),
    "ray": ("ray", "ray"),
    "pymavlink": ("pymavlink", "hardware"),
    "olympe": ("parrot-olympe", "parrot"),
}
"""Top-level import name -> (distribution, extra of pyproject.toml that installs it)."""


class CommandError(Exception):
    """Bad input or a missing prerequisite of a subcommand: one line for the user, exit 2."""


class MissingExtraError(CommandError):
    """A module of an optional extra is not installed."""

    def __init__(self, module: str, needed_for: str = "") -> None:
        distribution, extra = EXTRA_OF_MODULE[module]
        purpose = f" for {needed_for}" if needed_for else ""
        super().__init__(
            f"{distribution} is not installed; it is needed{purpose}: "
            f'pip install "cinema-env[{extra}]"'
        )
        self.module = module
        self.extra = extra


def missing_extra(error: ImportError) -> MissingExtraError | None:
    """The MissingExtraError for an ImportError of an extra's module, None for any other."""
    name = (getattr(error, "name", None) or "").partition(".")[0]
    return MissingExtraError(name) if name in EXTRA_OF_MODULE else None


def is_installed(module: str) -> bool:
    """Whether a top-level module can be imported (without importing it)."""
    if module in sys.modules:
        return sys.modules[module] is not None
    return importlib.util.find_spec(module) is not None


def require(modules: Iterable[str], needed_for: str = "") -> None:
    """Raise MissingExtraError for the first of `modules` (keys of EXTRA_OF_MODULE) that is
    not installed, before a command starts any work."""
    for module in modules:
        if not is_installed(module):
            raise MissingExtraError(module, needed_for)


def comma_list(
    item: Callable[[str], T], choices: Iterable[str] | None = None, what: str = "valid"
) -> Callable[[str], list[T]]:
    """An argparse type: ``a,b,c`` -> [item("a"), item("b"), item("c")], none empty; with
    `choices`, every item must be one of them; `what` names a valid item in errors."""
    allowed = None if choices is None else tuple(choices)

    def parse(text: str) -> list[T]:
        parts = [part.strip() for part in text.split(",")]
        if not text.strip() or any(not part for part in parts):
            raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
        values = []
        for part in parts:
            if allowed is not None and part not in allowed:
                raise argparse.ArgumentTypeError(
                    f"{part!r} is not one of {', '.join(allowed)}"
                )
            try:
                values.append(item(part))
            except argparse.ArgumentTypeError as error:
                raise argparse.ArgumentTypeError(f"item {part!r}: {error}") from None
            except (TypeError, ValueError):
                raise argparse.ArgumentTypeError(
                    f"{part!r} in {text!r} is not {what}"
                ) from None
        return values

    return parse


def int_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= `minimum`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def add_progress(parser: argparse.ArgumentParser) -> None:
    """``--no-progress``."""
    parser.add_argument(
        "--no-progress", action="store_true",
        help="no progress bar (also off when stderr is not a terminal)",
    )


def progress_enabled(args: argparse.Namespace) -> bool:
    """Draw a bar: not ``--no-progress`` and stderr is a terminal."""
    return not getattr(args, "no_progress", False) and sys.stderr.isatty()


def add_trusted(parser: argparse.ArgumentParser) -> None:
    """``--trusted``."""
    parser.add_argument(
        "--trusted", action="store_true",
        help="allow rl:PATH checkpoints from outside the repository's checkpoints/ "
        "(they carry pickles that can run code)",
    )


def check_policies(policies: Iterable[str], known: Iterable[str], trusted: bool) -> None:
    """CommandError for an unknown policy name; for ``rl:PATH``, the checkpoint's existence,
    trust and files are checked here, before any episode runs (and `require` the rl extra)."""
    from controllers.checkpoints import checked_checkpoint

    names = tuple(known)
    for policy in policies:
        if policy.startswith("rl:"):
            require(("torch", "stable_baselines3"), "rl: policies")
            try:
                checked_checkpoint(policy[3:], trusted)
            except OSError as error:
                raise CommandError(str(error)) from None
        elif policy not in names:
            raise CommandError(f"unknown policy {policy!r}; known: {', '.join(names)} or rl:PATH")
