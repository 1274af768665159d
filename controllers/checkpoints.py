"""Where an ``rl:PATH`` checkpoint is found and whether it may be loaded (no torch needed).

A checkpoint is a run directory of `controllers.rl_train.train` (``model.zip``,
``vecnormalize.pkl``, ``run.json``), its ``model.zip``, or a ``periodic/rl_model_<N>_steps.zip``
snapshot. A relative path is looked up in the working directory first, then from the repository's
root (so ``checkpoints/ppo_single`` works from anywhere inside or outside a clone), then inside the
repository's ``checkpoints/`` (so ``ppo_single`` does too). SB3 zips and VecNormalize files carry
pickles, which can run code: a checkpoint outside ``checkpoints/`` is refused unless the caller
trusts it. Both checks run before any episode (`checked_checkpoint`).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

CHECKPOINTS_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
"""The repository's trusted checkpoint directory: elsewhere only trusted paths load."""

MODEL_FILE = "model.zip"
NORMALIZE_FILE = "vecnormalize.pkl"
RUN_FILE = "run.json"
PERIODIC_DIR = "periodic"
SNAPSHOT_PREFIX = "rl_model"
SNAPSHOT_PATTERN = re.compile(rf"^{SNAPSHOT_PREFIX}_(\d+)_steps\.zip$")


class CheckpointNotFoundError(FileNotFoundError):
    """No checkpoint at the given path, or a path that is not a complete checkpoint."""


class UntrustedCheckpointError(PermissionError):
    """A checkpoint outside the repository's checkpoints/ was loaded without trust."""


def candidate_paths(path: str | Path) -> list[Path]:
    """Where a checkpoint path is looked for, in order (one place for an absolute path)."""
    given = Path(path).expanduser()
    if given.is_absolute():
        return [given]
    candidates = [Path.cwd() / given, CHECKPOINTS_DIR.parent / given, CHECKPOINTS_DIR / given]
    return list(dict.fromkeys(c.resolve() for c in candidates))


def resolve_checkpoint(path: str | Path) -> Path:
    """The first existing candidate of `candidate_paths`, resolved; CheckpointNotFoundError
    listing every place looked at when none exists."""
    candidates = candidate_paths(path)
    for candidate in candidates:
        if candidate.exists():
            return candidate.resolve()
    looked = ", ".join(str(c) for c in candidates)
    raise CheckpointNotFoundError(f"checkpoint {str(path)!r} does not exist (looked for {looked})")


def snapshot_files(zip_path: Path) -> tuple[Path, Path]:
    """The VecNormalize and replay-buffer files CheckpointCallback writes beside a snapshot."""
    steps = SNAPSHOT_PATTERN.match(zip_path.name)
    if steps is None:
        raise CheckpointNotFoundError(
            f"{zip_path} is not a checkpoint: neither a run directory, its {MODEL_FILE}, nor a "
            f"'{SNAPSHOT_PREFIX}_<N>_steps.zip' snapshot"
        )
    n = steps.group(1)
    return (
        zip_path.with_name(f"{SNAPSHOT_PREFIX}_vecnormalize_{n}_steps.pkl"),
        zip_path.with_name(f"{SNAPSHOT_PREFIX}_replay_buffer_{n}_steps.pkl"),
    )


def checkpoint_files(path: Path) -> tuple[Path, Path, Path]:
    """(model zip, VecNormalize pickle, run.json) of a run directory or one of its zips."""
    if path.is_dir():
        return path / MODEL_FILE, path / NORMALIZE_FILE, path / RUN_FILE
    if path.name == MODEL_FILE:
        return path, path.with_name(NORMALIZE_FILE), path.with_name(RUN_FILE)
    normalize_path, _ = snapshot_files(path)
    return path, normalize_path, path.parent.parent / RUN_FILE


def checked_checkpoint(path: str | Path, trusted: bool = False) -> tuple[Path, Path, Path]:
    """The files of the checkpoint at `path` (see `resolve_checkpoint`), after checking that it
    exists (CheckpointNotFoundError), that it may be loaded (UntrustedCheckpointError unless it
    lies in ``checkpoints/`` or `trusted`) and that every file it needs is there."""
    resolved = resolve_checkpoint(path)
    if not trusted and not resolved.is_relative_to(CHECKPOINTS_DIR):
        raise UntrustedCheckpointError(
            f"refusing to load checkpoint {resolved}: it lies outside {CHECKPOINTS_DIR}, and "
            "SB3 checkpoints contain pickles that can run arbitrary code; trust it (--trusted, "
            "trusted=True) only if you made it or trust its author"
        )
    files = checkpoint_files(resolved)
    for required in files:
        if not required.is_file():
            raise CheckpointNotFoundError(f"checkpoint {resolved} is incomplete: no {required}")
    return files


class LayoutMismatchError(ValueError):
    """A checkpoint trained on another observation layout than the env's."""


def check_layout(
    run: dict[str, object], source: str, fields: tuple[tuple[str, tuple[int, ...]], ...],
    observation_size: int,
) -> None:
    """Raise LayoutMismatchError, naming the first differing field, when the checkpoint's
    observation layout (run.json's ``observation_layout``: [name, shape] pairs) is not the
    env's `fields`; for a run.json without one, compare the network's input size
    `observation_size` with the env's."""
    size = sum(int(math.prod(shape)) for _, shape in fields)
    recorded = run.get("observation_layout")
    if not isinstance(recorded, list):
        if observation_size != size:
            raise LayoutMismatchError(
                f"checkpoint {source}: its network takes {observation_size} observation values, "
                f"the env gives {size} (fields {', '.join(n for n, _ in fields)})")
        return
    theirs = [(str(name), tuple(int(v) for v in shape)) for name, shape in recorded]
    for index, (mine, other) in enumerate(zip(fields, theirs, strict=False)):
        if tuple(mine) != other:
            raise LayoutMismatchError(
                f"checkpoint {source}: observation field {index} is {other[0]!r} of shape "
                f"{other[1]}, the env's is {mine[0]!r} of shape {mine[1]}")
    if len(theirs) != len(fields):
        extra = theirs[len(fields):] or fields[len(theirs):]
        raise LayoutMismatchError(
            f"checkpoint {source}: {len(theirs)} observation fields, the env has {len(fields)} "
            f"(first unmatched: {extra[0][0]!r})")


def latest_snapshot(out: Path) -> tuple[int, Path] | None:
    """(timesteps, zip) of the newest CheckpointCallback snapshot under ``out/periodic``."""
    found = [
        (int(m.group(1)), p)
        for p in (out / PERIODIC_DIR).glob(f"{SNAPSHOT_PREFIX}_*_steps.zip")
        if (m := SNAPSHOT_PATTERN.match(p.name))
    ]
    return max(found) if found else None
