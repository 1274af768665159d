#!/usr/bin/env python3
"""Bootstrap cinema-env on a fresh machine with only Python 3.11+ and git, then run a command.

    python3 quickstart.py demo [ARGS...]   install the package with the `viz` extra, run
                                           `cinema demo ARGS...`
    python3 quickstart.py test [ARGS...]   install every extra, run `ruff check .`, `mypy`
                                           (the packages, configured in pyproject.toml), then
                                           `pytest -n 2 ARGS...`
    python3 quickstart.py test-parrot [ARGS...]
                                           in `.venv-parrot`, install the `parrot` extra
                                           (Parrot's Olympe, whose protobuf pin cannot share a
                                           venv with the `rl` extra), run the Olympe tests
    python3 quickstart.py upgrade          upgrade every dependency of every extra in `.venv`
                                           to the newest release pyproject.toml allows and
                                           write their versions to constraints.txt

The virtual environment is `.venv` beside this file (`.venv-parrot` for test-parrot); it is
created when missing. `demo` and `test` install with ``-c constraints.txt``: the versions the
test suite last passed with, so that a fresh machine gets what was tested, not whatever is
newest (test-parrot's own venv resolves Olympe's pins without it). `upgrade` is how that file
moves on: run it, then `python3 quickstart.py test`, and commit constraints.txt if the suite
passes. Installing is skipped when a stamp file in the venv, keyed by a hash of
`pyproject.toml`, the constraints and the extras, says the same install already succeeded.
torch is installed first at the exact pin of the `rl` extra, so that pip never resolves an
unpinned (multi-gigabyte CUDA) build. Standard library only; the exit code is that of the step
that failed, or of the last one.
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
CONSTRAINTS = ROOT / "constraints.txt"
MIN_PYTHON = (3, 11)
ALL_EXTRAS = ("dev", "rl", "viz", "ray", "hardware")
CONSTRAINTS_HEADER = """\
# The versions the test suite passed with (pip freeze of .venv with every extra, without
# cinema-env itself). quickstart.py installs with -c constraints.txt; to move to newer
# releases run `python3 quickstart.py upgrade`, then `python3 quickstart.py test`, and commit
# this file if the suite passes.
"""


@dataclass(frozen=True)
class Command:
    """What one quickstart command installs and runs."""

    extras: tuple[str, ...]
    needs_torch: bool
    steps: tuple[tuple[str, ...], ...]
    """Programs in the venv's bin with their arguments; the user's extra arguments go to the
    last."""
    venv_dir: Path = VENV
    constraints: Path | None = CONSTRAINTS
    """The versions to install with (pip's -c), or None."""


COMMANDS: dict[str, Command] = {
    "demo": Command(extras=("viz",), needs_torch=False, steps=(("cinema", "demo"),)),
    "test": Command(
        extras=ALL_EXTRAS,
        needs_torch=True,
        steps=(("ruff", "check", "."), ("mypy",), ("pytest", "-n", "2")),
    ),
    "test-parrot": Command(
        extras=("dev", "parrot"),
        needs_torch=False,
        steps=(("pytest", "-q", "tests/test_hardware_olympe.py"),),
        venv_dir=ROOT / ".venv-parrot",
        constraints=None,
    ),
    "upgrade": Command(extras=ALL_EXTRAS, needs_torch=True, steps=(), constraints=None),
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


def _pip(command: Command) -> list[str]:
    """The venv's pip, quiet."""
    return [str(command.venv_dir / "bin" / "python"), "-m", "pip", "--disable-pip-version-check"]


def _pip_install(command: Command, options: list[str]) -> int:
    """pip install torch (when needed), then the package with the command's extras."""
    pip = [*_pip(command), "-q", "install", *options]
    if command.needs_torch:
        code = run([*pip, torch_pin()])
        if code != 0:
            return code
    return run([*pip, "-e", f".[{','.join(command.extras)}]"])


def install(command: Command) -> int:
    """Install what `command` needs, with its constraints (the tested versions), unless its
    stamp is current; pip's exit code (0: done)."""
    extras = ",".join(command.extras)
    constraints = command.constraints
    pinned = constraints.read_bytes() if constraints is not None and constraints.exists() else b""
    key = hashlib.sha256(
        PYPROJECT.read_bytes() + b"\0" + pinned + b"\0" + extras.encode()
    ).hexdigest()
    stamp = command.venv_dir / f".quickstart-stamp-{'-'.join(command.extras)}"
    if stamp.exists() and stamp.read_text().strip() == key:
        say(f"dependencies for [{extras}] are up to date (stamp {stamp.name})")
        return 0
    options = ["-c", str(constraints)] if pinned else []
    code = _pip_install(command, options)
    if code == 0:
        stamp.write_text(key + "\n")
    return code


def upgrade(command: Command) -> int:
    """Upgrade every dependency to the newest allowed release and record them all in
    constraints.txt; pip's exit code."""
    code = _pip_install(command, ["--upgrade", "--upgrade-strategy", "eager"])
    if code != 0:
        return code
    frozen = subprocess.run(
        [*_pip(command), "freeze", "--exclude-editable"], cwd=ROOT, capture_output=True,
        text=True, check=False,
    )
    if frozen.returncode != 0:
        print(frozen.stderr, file=sys.stderr)
        return frozen.returncode
    lines = sorted(
        (line for line in frozen.stdout.splitlines()
         if line and not line.startswith("#") and not line.lower().startswith("cinema-env")),
        key=str.lower,
    )
    CONSTRAINTS.write_text(CONSTRAINTS_HEADER + "\n".join(lines) + "\n")
    for stamp in command.venv_dir.glob(".quickstart-stamp-*"):
        stamp.unlink()
    say(f"wrote {len(lines)} versions to {CONSTRAINTS.name}; now run `python3 quickstart.py "
        "test` and commit it if the suite passes")
    return 0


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
    if argv[0] == "upgrade":
        return upgrade(command)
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
