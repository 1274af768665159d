"""Check that shots can be filmed: each drone's best framing with every other drone out of view.

``cinema check SCENARIO[,SCENARIO...] [--json] [--plot PATH]`` runs
`cinema_env.feasibility.check_feasibility` on each named library shot or YAML file and prints,
per drone, the best achievable framing error (median and worst over the take, px) with every
other drone outside its image, and every conflict: which drone blocks which drone's subjects,
when, and how (in its image, or it stands in the blocker's image), and per framed subject the
share of the take in which an obstacle hides it even on the path along the rail (within the
speed limit) that sees it most, with the spans where that share is over
``--max-hidden-fraction``. Exit status: 0 when
every shot is feasible, 1 when conflicts or too long hidden spans are found, 2 on bad input (a
file that does not load, a bad option).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from scenarios.cli_options import (
    CommandError,
    add_progress,
    comma_list,
    progress_enabled,
    require,
)

if TYPE_CHECKING:
    from cinema_env.feasibility import FeasibilityReport


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema check``."""
    parser.add_argument("scenarios", metavar="SCENARIO", type=comma_list(str),
                        help="comma-separated library names or YAML paths")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.add_argument("--plot", type=Path,
                        help="write a PNG of each drone's best clear framing error over time "
                             "(one file per shot: PATH, or PATH with the shot's name added)")
    parser.add_argument("--tolerance-px", type=_positive, default=10.0,
                        help="framing error above which a sample is a conflict (px)")
    parser.add_argument("--distance-tolerance-m", type=_positive, default=math.inf,
                        help="let each drone stand at most this much further from its "
                             "requested distance than the nearest its rail allows (m; "
                             "default: anywhere on its rail)")
    parser.add_argument("--max-hidden-fraction", type=_fraction, default=None,
                        help="share of the samples framing a subject in which obstacles may "
                             "hide it even on the best path along the rail (default 0.1)")
    parser.add_argument("--step-s", type=_positive, default=0.5,
                        help="time between samples (s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of random-walking actors")
    add_progress(parser)


def run(args: argparse.Namespace) -> int:
    """Check every shot; 0 all feasible, 1 conflicts (bad input: CommandError, exit 2)."""
    if args.plot is not None:
        require(("matplotlib",), "--plot")
    from tqdm import tqdm

    from cinema_env.feasibility import MAX_HIDDEN_FRACTION, check_feasibility
    from cinema_env.shotfile import ScenarioError, load

    try:
        scenarios = [load(name) for name in args.scenarios]
    except (ScenarioError, FileNotFoundError) as error:
        raise CommandError(str(error)) from None
    reports = []
    for scenario in tqdm(scenarios, desc="check", unit="shot", disable=not progress_enabled(args)):
        reports.append(check_feasibility(
            scenario, step_s=args.step_s, tolerance_px=args.tolerance_px, seed=args.seed,
            distance_tolerance_m=args.distance_tolerance_m,
            max_hidden_fraction=(MAX_HIDDEN_FRACTION if args.max_hidden_fraction is None
                                 else args.max_hidden_fraction),
        ))
    if args.plot is not None:
        for report in reports:
            plot_report(report, _plot_path(args.plot, report.scenario, len(reports)))
    if args.json:
        print(json.dumps({"reports": [r.as_dict() for r in reports]}, indent=1))
    else:
        print("\n".join(format_report(r) for r in reports))
    return 0 if all(r.feasible for r in reports) else 1


def _plot_path(path: Path, scenario: str, count: int) -> Path:
    return path if count == 1 else path.with_name(f"{path.stem}_{scenario}{path.suffix}")


def format_report(report: FeasibilityReport) -> str:
    """The report as text: a verdict, one line per drone, one per conflict."""
    hidden = report.hidden_subjects
    verdict = "feasible" if report.feasible else ", ".join(
        ([f"{len(report.conflicts)} conflict(s)"] if report.conflicts else [])
        + ([f"{len(hidden)} subject(s) hidden too long"] if hidden else [])
    )
    lines = [f"{report.scenario}: {verdict} (tolerance {report.tolerance_px:g} px)"]
    for drone in report.drones:
        s = drone.summary()
        fractions = drone.hidden_fractions()
        lines.append(
            f"  {drone.name}: best framing with the others out of view "
            f"{_px(s['clear_error_px_median'])} median, {_px(s['clear_error_px_max'])} worst "
            f"(unconstrained {_px(s['free_error_px_median'])} median)"
            + (f", zoom {min(drone.zoom):.2f}-{max(drone.zoom):.2f}"
               if drone.zoom and max(drone.zoom) > 1.0 else "")
            + ("; hidden even on the best path along the rail: " + ", ".join(
                f"{name} {100 * fraction:.0f} %" for name, fraction in fractions.items())
               if fractions else "")
        )
    for c in report.conflicts:
        why = {
            "in_image": f"{c.blocker} is in its image",
            "in_their_image": f"{c.blocker} has it in view",
            "unreachable": "no pose on its rail frames them so, even alone",
        }[c.kind]
        lines.append(
            f"  conflict {c.start_s:g}-{c.end_s:g} s: {c.drone} cannot frame "
            f"{', '.join(c.subjects)} within tolerance ({_px(c.best_error_px)}): {why}"
        )
    over = {(drone, subject) for drone, subject, _ in hidden}
    for c in report.occlusions:
        if (c.drone, c.subjects[0]) in over:
            lines.append(
                f"  hidden {c.start_s:g}-{c.end_s:g} s: {c.drone} cannot see {c.subjects[0]} "
                "past the obstacles on the path along its rail that sees it most"
            )
    return "\n".join(lines)


def _px(value: float) -> str:
    return "no clear pose" if math.isinf(value) else f"{value:.1f} px"


def plot_report(report: FeasibilityReport, path: Path) -> None:
    """Each drone's best clear framing error over the take, conflicts shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    figure, axis = plt.subplots(figsize=(9, 3.5), constrained_layout=True)
    for drone in report.drones:
        values = np.array(drone.clear_error_px, float)
        axis.plot(report.times_s, np.where(np.isfinite(values), values, np.nan), label=drone.name)
    for conflict in report.conflicts:
        axis.axvspan(conflict.start_s - 0.25, conflict.end_s + 0.25, color="red", alpha=0.08)
    axis.axhline(report.tolerance_px, color="grey", linestyle="--", linewidth=1)
    axis.set_yscale("symlog", linthresh=10.0)
    axis.set_xlabel("time (s)")
    axis.set_ylabel("best clear framing error (px)")
    axis.set_title(f"{report.scenario}: {'feasible' if report.feasible else 'conflicts'}")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
