"""The result of a feasibility check (`cinema_env.feasibility`): per drone and sample the best
framing errors (px) with and without every other drone out of view, whether each framed
subject is hidden by an obstacle even on the rail path that sees it most, and the conflicts found,
with their JSON form (`FeasibilityReport.as_dict`). Times in s, rail positions in m.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Conflict:
    """Drone `drone` cannot frame its subjects within tolerance between `start_s` and `end_s`
    (s) because `blocker` is in its image ("in_image"), it stands in `blocker`'s image
    ("in_their_image"), or no pose frames them so even alone ("unreachable", no blocker);
    `best_error_px` the worst best-clear framing error in that span."""

    drone: str
    blocker: str
    kind: str
    subjects: tuple[str, ...]
    start_s: float
    end_s: float
    best_error_px: float


@dataclass
class DroneFeasibility:
    """One drone over the take: per sample, the best framing error with every other drone out
    of the image (px; inf where no clear pose was found) and without that requirement."""

    name: str
    clear_error_px: list[float] = field(default_factory=list)
    free_error_px: list[float] = field(default_factory=list)
    theta_m: list[float] = field(default_factory=list)
    zoom: list[float] = field(default_factory=list)
    """Per sample, the zoom factor of the chosen pose (1 for a fixed lens)."""
    hidden: dict[str, list[bool]] = field(default_factory=dict)
    """Per framed subject (name), one entry per sample in which the drone frames it: True when
    an obstacle cuts the sight line to it there even on the path along the rail that sees it
    most (`cinema_env.feasibility_sight`)."""

    def hidden_fractions(self) -> dict[str, float]:
        """Per framed subject, the fraction of its framed samples in which it is hidden so."""
        return {name: float(np.mean(flags)) for name, flags in self.hidden.items() if flags}

    def summary(self) -> dict[str, float]:
        clear = np.array(self.clear_error_px)
        finite = clear[np.isfinite(clear)]
        return {
            "clear_error_px_median": float(np.median(clear)) if clear.size else math.nan,
            "clear_error_px_max": float(np.max(clear)) if clear.size else math.nan,
            "clear_fraction": float(finite.size / clear.size) if clear.size else math.nan,
            "free_error_px_median": float(np.median(self.free_error_px))
            if self.free_error_px else math.nan,
            "hidden_fraction_max": max(self.hidden_fractions().values(), default=0.0),
        }


@dataclass
class FeasibilityReport:
    """The whole check: sample times (s), per-drone results, the framing conflicts found and
    the spans in which a framed subject is hidden even on the rail path that sees it most
    (`occlusions`, kind "hidden", no blocker). Feasible: no conflict, and no drone's framed
    subject hidden so in more than `max_hidden_fraction` of the samples that frame it."""

    scenario: str
    tolerance_px: float
    times_s: list[float]
    drones: list[DroneFeasibility]
    conflicts: list[Conflict]
    occlusions: list[Conflict] = field(default_factory=list)
    max_hidden_fraction: float = 1.0

    @property
    def hidden_subjects(self) -> list[tuple[str, str, float]]:
        """(drone, subject, hidden fraction) above `max_hidden_fraction`."""
        return [(d.name, subject, fraction) for d in self.drones
                for subject, fraction in d.hidden_fractions().items()
                if fraction > self.max_hidden_fraction + 1e-12]

    @property
    def feasible(self) -> bool:
        return not self.conflicts and not self.hidden_subjects

    def as_dict(self) -> dict[str, object]:
        """Plain JSON values; no clear pose (inf) becomes None."""
        return _finite_dict({
            "scenario": self.scenario,
            "feasible": self.feasible,
            "tolerance_px": self.tolerance_px,
            "times_s": self.times_s,
            "max_hidden_fraction": self.max_hidden_fraction,
            "drones": {d.name: {**d.summary(), "clear_error_px": d.clear_error_px,
                                "theta_m": d.theta_m, "zoom": d.zoom,
                                "hidden_fraction": d.hidden_fractions()} for d in self.drones},
            "conflicts": [dataclasses.asdict(c) for c in self.conflicts],
            "occlusions": [dataclasses.asdict(c) for c in self.occlusions],
        })


def _finite_dict(values: dict[str, object]) -> dict[str, object]:
    return {key: _finite_or_none(value) for key, value in values.items()}


def _finite_or_none(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_none(v) for v in value]
    return value


def merge_conflicts(raw: list[tuple[float, str, str, str, tuple[str, ...], float]], step_s: float
           ) -> list[Conflict]:
    """The conflicts of `raw` samples (time s, drone, blocker, kind, subjects, framing error
    px): consecutive samples (at most `step_s` apart) with the same drone, blocker, kind and
    subjects as one conflict, by start time."""
    conflicts: list[Conflict] = []
    spans: dict[tuple[str, str, str, tuple[str, ...]], list[float]] = {}
    for time_s, drone, blocker, kind, subjects, error in sorted(raw, key=lambda r: r[0]):
        key = (drone, blocker, kind, subjects)
        span = spans.get(key)
        if span is not None and time_s - span[1] <= step_s + 1e-9:
            span[1], span[2] = time_s, max(span[2], error)
            continue
        if span is not None:
            conflicts.append(Conflict(*key, span[0], span[1], span[2]))
        spans[key] = [time_s, time_s, error]
    conflicts += [Conflict(*key, *span) for key, span in spans.items()]
    return sorted(conflicts, key=lambda c: (c.start_s, c.drone))
