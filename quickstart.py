#!/usr/bin/env python3
"""Bootstrap cinema-env on a fresh machine with only Python 3.11+ and git, then run a command.

    python3 quickstart.py demo [ARGS...]   install the package with the `viz` extra, run
                                           `cinema demo ARGS...`
    python3 quickstart.py test [ARGS...]   install every extra, run `ruff check .`, then
                                           `pytest -n 2 ARGS...`
    python3 quickstart.py test-parrot [ARGS...]
                                           in `.venv-parrot`, install the `parrot` extra
                                           (Parrot's Olympe, whose protobuf pin cannot share a
                                           venv with the `rl` extra), run the Olympe tests

The virtual environment is `.venv` beside this file (`.venv-parrot` for test-parrot); it is
created when missing. Installing is
skipped when a stamp file in `.venv`, keyed by a hash of `pyproject.toml` and the extras, says the
same install already succeeded. torch is installed first at the exact pin of the `rl` extra, so
that pip never resolves an unpinned (multi-gigabyte CUDA) build. Standard library only; the exit
code is that of the step that failed, or of the last one.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import venv
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PYPROJECT = ROOT / "pyproject.toml"
MIN_PYTHON = (3, 11)


@dataclass(frozen=True)
class Command:
    """What one quickstart command installs and runs."""

    extras: tuple[str, ...]
    needs_torch: bool
    steps: tuple[tuple[str, ...], ...]
    """Programs in the venv's bin with their arguments; the user's extra arguments go to the
    last."""
    venv_dir: Path = VENV


COMMANDS: dict[str, Command] = {
    "demo": Command(extras=("viz",), needs_torch=False, steps=(("cinema", "demo"),)),
    "test": Command(
        extras=("dev", "rl", "viz", "ray", "hardware"),
        needs_torch=True,
        steps=(("ruff", "check", "."), ("pytest", "-n", "2")),
    ),
    "test-parrot": Command(
        extras=("dev", "parrot"),
        needs_torch=False,
        steps=(("pytest", "-q", "tests/test_hardware_olympe.py"),),
        venv_dir=ROOT / ".venv-parrot",
    ),
}


def say(message: str) -> None:
    """Print one progress line, flushed so that it precedes the subprocess's own output."""
    print(f"quickstart: {message}", flush=True)


def run(argv: list[str]) -> int:
    """Run a program from the repository root, echoing it; its exit code."""
    say(" ".join(argv))
    return subprocess.call(argv, cwd=ROOT)


def torch_pin() -> str:
    """The `rl` extra's exact torch requirement (``torch==X.Y.Z``) read from pyproject.toml."""
    import tomllib

    extras = tomllib.loads(PYPROJECT.read_text())["project"]["optional-dependencies"]
    pins = [r.replace(" ", "") for r in extras["rl"] if r.replace(" ", "").startswith("torch==")]
    if len(pins) != 1:
        raise SystemExit("quickstart: pyproject.toml's `rl` extra must pin torch with ==")
    return pins[0]


def ensure_venv(venv_dir: Path) -> None:
    """Create the venv `venv_dir` with pip when it has no Python yet."""
    if (venv_dir / "bin" / "python").exists():
        return
    say(f"creating virtual environment {venv_dir.relative_to(ROOT)}")
    venv.EnvBuilder(with_pip=True).create(venv_dir)


def install(command: Command) -> int:
    """Install what `command` needs unless its stamp is current; pip's exit code (0: done)."""
    extras = ",".join(command.extras)
    key = hashlib.sha256(PYPROJECT.read_bytes() + b"\0" + extras.encode()).hexdigest()
    stamp = command.venv_dir / f".quickstart-stamp-{'-'.join(command.extras)}"
    if stamp.exists() and stamp.read_text().strip() == key:
        say(f"dependencies for [{extras}] are up to date (stamp {stamp.name})")
        return 0
    python = str(command.venv_dir / "bin" / "python")
    pip = [python, "-m", "pip", "--disable-pip-version-check", "-q", "install"]
    if command.needs_torch:
        code = run([*pip, torch_pin()])
        if code != 0:
            return code
    code = run([*pip, "-e", f".[{extras}]"])
    if code == 0:
        stamp.write_text(key + "\n")
    return code


def main(argv: list[str]) -> int:
    """Entry point: ``argv`` is ``sys.argv[1:]``; returns the exit code."""
    if sys.version_info < MIN_PYTHON:
        print(f"quickstart: Python {'.'.join(map(str, MIN_PYTHON))}+ is required", file=sys.stderr)
        return 2
    if not argv or argv[0] not in COMMANDS:
        print(__doc__, file=sys.stderr)
        return 2
    command = COMMANDS[argv[0]]
    ensure_venv(command.venv_dir)
    code = install(command)
    if code != 0:
        return code
    for i, step in enumerate(command.steps):
        extra = argv[1:] if i == len(command.steps) - 1 else []
        code = run([str(command.venv_dir / "bin" / step[0]), *step[1:], *extra])
        if code != 0:
            return code
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except KeyboardInterrupt:
        sys.exit(130)
