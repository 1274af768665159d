"""The ``cinema`` command line: a registry of subcommands, each imported only when it runs.

`SUBCOMMANDS` maps a subcommand's name to the dotted path of the module that implements it.
Such a module exposes ``add_arguments(parser: argparse.ArgumentParser) -> None`` and
``run(args: argparse.Namespace) -> int``; the first line of its docstring is the subcommand's
description (read from the source, so ``cinema --help`` imports none of them). A subcommand
module imports numpy, PyBullet, CasADi or torch only inside ``run``, so ``cinema SUB --help``
stays fast too.

Every subcommand shares one style (`scenarios.cli_options`): comma-separated lists,
``--no-progress``, ``--trusted`` where a checkpoint loads, defaults shown in the help. Bad
arguments and missing optional extras give one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.metadata
import importlib.util
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from scenarios.cli_options import CommandError, missing_extra

SUBCOMMANDS: dict[str, str] = {
    "demo": "scenarios.demo",
    "run": "scenarios.run",
    "bench": "scenarios.bench",
    "bench-env": "scenarios.bench_env",
    "bench-mpcc": "scenarios.bench_mpcc",
    "bench-train": "scenarios.bench_train",
    "train": "scenarios.train",
    "imitate": "scenarios.imitate",
    "fly": "scenarios.fly",
    "check": "scenarios.check",
}


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit 2), naming the argument."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows every option's default (a list as it is typed, comma-separated), but not for
    flags or options without one."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        default = action.default
        if default in (None, False, argparse.SUPPRESS) or action.help is None:
            return action.help
        if isinstance(default, list | tuple):
            shown = ",".join(str(v) for v in default).replace("%", "%%")
            return f"{action.help} (default: {shown})"
        return super()._get_help_string(action)


def summary(module_name: str) -> str:
    """The first line of a module's docstring, read from its source without importing it."""
    spec = importlib.util.find_spec(module_name)
    if spec is None or spec.origin is None:
        return ""
    docstring = ast.get_docstring(ast.parse(Path(spec.origin).read_text(encoding="utf-8")))
    return (docstring or "").strip().splitlines()[0] if docstring else ""


def version() -> str:
    """The installed distribution's version (the source tree's when not installed)."""
    try:
        return importlib.metadata.version("cinema-env")
    except importlib.metadata.PackageNotFoundError:
        import tomllib

        pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
        return str(tomllib.loads(pyproject.read_text())["project"]["version"])


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The top-level parser and one (still empty) parser per subcommand."""
    parser = _Parser(
        prog="cinema", description="Multi-drone aerial cinematography in simulation.",
        formatter_class=_HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"cinema-env {version()}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands: dict[str, argparse.ArgumentParser] = {}
    for name, module_name in SUBCOMMANDS.items():
        line = summary(module_name)
        commands[name] = subparsers.add_parser(
            name, help=line, description=line, formatter_class=_HelpFormatter
        )
    return parser, commands


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``), run the chosen subcommand, return its exit
    code (also for ``--help``, ``--version`` and bad arguments: argparse's exit is caught)."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    parser, commands = build_parser()
    chosen = next((a for a in args_in if not a.startswith("-")), None)
    try:
        if chosen not in SUBCOMMANDS:
            parser.parse_args(args_in)
            return 2
        module = importlib.import_module(SUBCOMMANDS[chosen])
        module.add_arguments(commands[chosen])
        args = parser.parse_args(args_in)
        _report_compilation()
        return int(module.run(args))
    except SystemExit as exit_info:  # argparse: --help, --version (0) or a bad argument (2)
        return exit_info.code if isinstance(exit_info.code, int) else 2
    except CommandError as error:
        print(f"cinema {chosen}: {error}", file=sys.stderr)
        return 2
    except ImportError as error:
        extra = missing_extra(error)
        if extra is None:
            raise
        print(f"cinema {chosen}: {extra}", file=sys.stderr)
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
