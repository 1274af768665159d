"""The ``cinema`` command line: a registry of subcommands, each imported only when it runs.

`SUBCOMMANDS` maps a subcommand's name to the dotted path of the module that implements it.
Such a module exposes ``add_arguments(parser: argparse.ArgumentParser) -> None`` and
``run(args: argparse.Namespace) -> int``. Only the chosen subcommand's module is imported, so
``cinema --help`` stays fast and never pulls in PyBullet or torch.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

SUBCOMMANDS: dict[str, str] = {
    "demo": "scenarios.demo",
    "bench-env": "scenarios.bench_env",
    "fly": "scenarios.fly",
    "bench-mpcc": "controllers.benchmark_mpcc",
    "train": "scenarios.train",
    "bench": "scenarios.bench",
    "run": "scenarios.run",
    "check": "scenarios.check",
}


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``), run the chosen subcommand, return its code."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="cinema", description="Multi-drone aerial cinematography in simulation."
    )
    subparsers = parser.add_subparsers(dest="command", required=True)
    commands = {name: subparsers.add_parser(name) for name in SUBCOMMANDS}
    chosen = next((a for a in args_in if not a.startswith("-")), None)
    if chosen in SUBCOMMANDS:
        _report_compilation()
        module = importlib.import_module(SUBCOMMANDS[chosen])
        sub = commands[chosen]
        sub.description = (module.__doc__ or "").strip().splitlines()[0]
        module.add_arguments(sub)
        args = parser.parse_args(args_in)
        return int(module.run(args))
    parser.parse_args(args_in)
    return 2


def _report_compilation() -> None:
    """Show on stderr when a CasADi Function is compiled to C (seconds, once per machine),
    so a first run that pauses says why."""
    logger = logging.getLogger("cinema_env.symbolic")
    if logger.handlers:
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("cinema: %(message)s"))
    logger.setLevel(logging.INFO)
    logger.addHandler(handler)
