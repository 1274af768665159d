"""Fly the paper's quadrotor model forward from hover and compare with its terminal speed.

A first demo that needs only `cinema_env.model`: from a level hover, hold a constant pitch
command, integrate `discrete_step` (RK4) and print time, world position and horizontal speed.
With a constant pitch Θ the model's forward acceleration is ``g tan Θ − C v``, so the speed
tends to ``g tan Θ / C``; the last line compares the two.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from cinema_env.model import (
    DEFAULT_PARAMS,
    GRAVITY_M_S2,
    INPUT_DIM,
    PX,
    PY,
    PZ,
    U_PITCH,
    VX,
    VY,
    discrete_step,
    hover_state,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cinema demo``."""
    parser.add_argument("--pitch-deg", type=float, default=10.0, help="pitch command (deg)")
    parser.add_argument("--duration-s", type=float, default=12.0, help="simulated time (s)")
    parser.add_argument("--dt-s", type=float, default=0.05, help="integration step (s)")
    parser.add_argument("--print-every-s", type=float, default=1.0, help="table row spacing (s)")


def run(args: argparse.Namespace) -> int:
    """Integrate, print the table and the terminal-speed check; 0 on success."""
    pitch = math.radians(args.pitch_deg)
    if not abs(pitch) <= DEFAULT_PARAMS.max_tilt_rad:
        max_deg = math.degrees(DEFAULT_PARAMS.max_tilt_rad)
        message = f"--pitch-deg must lie within +-{max_deg:.1f} deg, got {args.pitch_deg}"
        print(message, file=sys.stderr)
        return 2
    n_steps = round(args.duration_s / args.dt_s)
    every = max(1, round(args.print_every_s / args.dt_s))
    u = np.zeros(INPUT_DIM)
    u[U_PITCH] = pitch
    x = hover_state(np.array([0.0, 0.0, 2.0]))
    print(f"pitch command {args.pitch_deg:.1f} deg, RK4 step {args.dt_s:.3f} s")
    print(f"{'t [s]':>7} {'x [m]':>8} {'y [m]':>8} {'z [m]':>8} {'speed [m/s]':>12}")
    for k in range(n_steps + 1):
        if k % every == 0:
            speed = math.hypot(x[VX], x[VY])
            print(f"{k * args.dt_s:7.2f} {x[PX]:8.3f} {x[PY]:8.3f} {x[PZ]:8.3f} {speed:12.3f}")
        x = discrete_step(x, u, args.dt_s)
    terminal = GRAVITY_M_S2 * math.tan(abs(pitch)) / DEFAULT_PARAMS.drag_per_s
    speed = math.hypot(x[VX], x[VY])
    print(
        f"speed after {n_steps * args.dt_s:.2f} s: {speed:.3f} m/s; "
        f"terminal g tan(tilt) / C = {terminal:.3f} m/s"
    )
    return 0
