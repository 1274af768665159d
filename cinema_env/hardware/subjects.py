"""Where the runner's subject measurements come from (`SubjectSource`): positions pushed in by a
motion-capture client (`MocapSubjects`), or a script of shot time (`ScriptedSubjects`)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np


class SubjectSource(Protocol):
    """Where a runner gets subject position measurements (world ENU, m)."""

    def fresh(self) -> list[np.ndarray | None]:
        """Each subject's newest measurement (3,) taken since the previous call, else None."""
        ...

    def seen_all(self) -> bool:
        """True once every subject has been measured at least once."""
        ...


class MocapSubjects:
    """Thread-safe latest-measurement store for `n_subjects` subjects.

    A mocap client thread calls `push` for each rigid body it tracks; measurements with a
    non-finite position or a stamp not newer than the last accepted one are refused.
    Stamps are seconds on `clock` (default `time.monotonic`).
    """

    def __init__(self, n_subjects: int, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._lock = threading.Lock()
        self._latest: list[tuple[float, np.ndarray] | None] = [None] * n_subjects
        self._taken = [-np.inf] * n_subjects

    def push(self, index: int, position: np.ndarray, stamp_s: float | None = None) -> bool:
        """Record subject `index`'s position (3,) (world ENU, m); False if refused."""
        p = np.asarray(position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            return False
        stamp = self._clock() if stamp_s is None else float(stamp_s)
        with self._lock:
            last = self._latest[index]
            if last is not None and stamp <= last[0]:
                return False
            self._latest[index] = (stamp, p.copy())
        return True

    def fresh(self) -> list[np.ndarray | None]:
        result: list[np.ndarray | None] = []
        with self._lock:
            for k, latest in enumerate(self._latest):
                if latest is None or latest[0] <= self._taken[k]:
                    result.append(None)
                else:
                    self._taken[k] = latest[0]
                    result.append(latest[1].copy())
        return result

    def seen_all(self) -> bool:
        with self._lock:
            return all(latest is not None for latest in self._latest)


class ScriptedSubjects:
    """Imaginary subjects whose positions (world ENU, m) are a function of shot time (s):
    every `fresh` call measures each of them at ``shot_time()``, so a runner on a
    `lockstep.LockstepClock` sees the same subjects whatever the machine's load."""

    def __init__(
        self, positions_at: Callable[[float], Sequence[np.ndarray]], shot_time: Callable[[], float]
    ) -> None:
        self._positions_at = positions_at
        self._shot_time = shot_time

    def fresh(self) -> list[np.ndarray | None]:
        return [np.asarray(p, dtype=float).copy() for p in self._positions_at(self._shot_time())]

    def seen_all(self) -> bool:
        return True
