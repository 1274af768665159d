"""Benchmark the MPCC in closed loop: solve times, safety and shot quality per solver and team size.

The runs are `scenarios.bench_mpcc_runs.run_benchmark`'s: the first 1-8 drones of the library
shots ``four_drones``, ``six_drones`` and ``eight_drones`` (or of ``--scenario``, e.g.
``house``, ``clutter`` or ``four_drones_pillars`` with their static obstacles), each solver
(fatrop and ipopt up to ``--nlp-max-drones``), ``--steps`` control steps each. Prints a table, or
``{"results": [...]}`` with ``--json``; ``--plot`` also draws the solve and step times against
the number of drones.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from controllers.names import COOPERATION_MODES, SOLVER_NAMES
from scenarios.cli_options import (
    CommandError,
    add_progress,
    comma_list,
    int_at_least,
    progress_enabled,
    require,
)

COLUMNS = ("drones", "solver", "solve_ms_median", "solve_ms_p95", "solve_ms_max",
           "solve_cpu_ms_median", "step_ms_median", "step_cpu_ms_median", "collisions",
           "min_separation_m", "framing_error_px_median", "contour_error_m_rms",
           "closed_loop_cost", "fallbacks")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema bench-mpcc``."""
    positive = int_at_least(1)
    parser.add_argument("--drones", type=comma_list(positive, what="an integer >= 1"),
                        default=[1, 2, 3, 4, 6, 8], help="comma-separated team sizes")
    parser.add_argument("--solvers", type=comma_list(str, choices=SOLVER_NAMES),
                        default=list(SOLVER_NAMES),
                        help=f"comma-separated, from {', '.join(SOLVER_NAMES)}")
    parser.add_argument("--steps", type=positive, default=300, help="control steps per run")
    parser.add_argument("--rti-steps", type=positive, default=1,
                        help="Gauss-Newton steps per RTI")
    parser.add_argument(
        "--cooperation", choices=COOPERATION_MODES, default="sequential",
        help="Algorithm 2 (every drone yields to all others) or priority planning (paper Fig. 4: "
        "drone i yields only to drones 0..i-1)",
    )
    parser.add_argument("--scenario",
                        help="library shot or YAML path whose first drones fly (default: the "
                        "smallest of four_drones, six_drones, eight_drones with that many)")
    parser.add_argument("--nlp-max-drones", type=positive, default=4,
                        help="run fatrop and ipopt only up to this many drones")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--plot", type=Path, help="also write a timing plot (PNG) here")
    add_progress(parser)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print it; 0 on success."""
    if args.plot is not None:
        require(("matplotlib",), "--plot")
    from scenarios.bench_mpcc_runs import benchmark_scenario, plot_timings, run_benchmark

    for n in args.drones:
        try:
            benchmark_scenario(n, args.scenario)
        except ValueError as error:
            raise CommandError(f"--drones: {error}") from None
    report = run_benchmark(
        args.drones, args.solvers, args.steps, args.rti_steps, args.cooperation,
        progress=progress_enabled(args), nlp_max_drones=args.nlp_max_drones,
        scenario_name=args.scenario,
    )
    if args.plot is not None:
        plot_timings(report["results"], args.plot)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(" ".join(f"{c:>12.12}" for c in COLUMNS))
    for row in report["results"]:
        cells = [row[c] for c in COLUMNS]
        print(" ".join(f"{c:>12.3f}" if isinstance(c, float) else f"{c!s:>12}" for c in cells))
    return 0
