"""Solver faults and the solve-time budget of the MPCC: what makes a solve's answer unusable.

`guarded_solve` calls a solver so that nothing it does reaches the control loop: an exception
of any type, a result of the wrong size, a failed status, a non-finite number anywhere in the
plan or its multipliers, or an answer that came back after the step's deadline each give a
`FaultReason` (and the result is not applied); the policy then falls back (shifted plan, else
brake-and-hover, `controllers.mpcc`). A CasADi call cannot be interrupted: the budget discards
a late answer (its plan starts from a state the drone has already left) and skips the solves
of drones whose turn comes after the deadline has passed, so one step overruns by at most one
solve (the policy gives an infinite deadline to a drone with no shifted plan to fall back on).
`finite_action` is the last line: a non-finite action becomes the level-hover command.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from cinema_env.model import INPUT_DIM
from controllers.base import FaultReason
from controllers.mpcc_solvers import Solver, SolveResult, error_summary

DEFAULT_SOLVE_MARGIN = 0.2
"""The default solve-time budget is the control period less this fraction of it (a 30 Hz
loop: 26.7 ms), leaving the rest of the period to the env or the vehicle link."""


def default_solve_budget_s(control_period_s: float) -> float:
    """The control period (s) less `DEFAULT_SOLVE_MARGIN` of it."""
    return (1.0 - DEFAULT_SOLVE_MARGIN) * control_period_s


class SolveTime(NamedTuple):
    """How long a solver call took: wall time and the calling thread's CPU time (s)."""

    wall_s: float
    cpu_s: float


def guarded_solve(
    solver: Solver, guess: np.ndarray, lam_w: np.ndarray, lam_g: np.ndarray, p: np.ndarray,
    lbw: np.ndarray, ubw: np.ndarray, sqp_steps: int, deadline_s: float,
) -> tuple[SolveResult, SolveTime, FaultReason | None]:
    """`solver.solve(...)`, its wall and thread CPU time and why its answer must not be
    applied (None: it may, subject to the policy's slack check). `deadline_s` is a
    `time.perf_counter()` instant (inf: no budget); past it the solver is not called. A
    faulty result carries the guess and the given multipliers."""
    unused = SolveResult(guess, lam_w, lam_g, False, "", 0)
    start = time.perf_counter()
    if start >= deadline_s:
        unused.status = "skipped: the step's solve-time budget was spent"
        return unused, SolveTime(0.0, 0.0), "deadline"
    cpu_start = time.thread_time()
    try:
        result = solver.solve(guess, lam_w, lam_g, p, lbw, ubw, sqp_steps)
    except Exception as error:  # any solver fault falls back; the loop carries on
        unused.status = f"raised {type(error).__name__}: {error_summary(error)}"
        spent = SolveTime(time.perf_counter() - start, time.thread_time() - cpu_start)
        return unused, spent, "solver_error"
    spent = SolveTime(time.perf_counter() - start, time.thread_time() - cpu_start)
    elapsed = spent.wall_s
    try:
        w, lam_x, lam_a = (np.asarray(v, dtype=float).reshape(-1)
                           for v in (result.w, result.lam_w, result.lam_g))
        shapes_ok = w.shape == guess.shape and lam_x.shape == lam_w.shape
        shapes_ok = shapes_ok and lam_a.shape == lam_g.shape
        success, status = bool(result.success), str(result.status)[:200]
    except (TypeError, ValueError, AttributeError) as error:
        unused.status = f"unreadable result: {error_summary(error)}"
        return unused, spent, "solver_error"
    if not shapes_ok:
        unused.status = "result of the wrong size"
        return unused, spent, "solver_error"
    checked = SolveResult(w, lam_x, lam_a, success, status, int(result.iterations))
    if not success:
        return checked, spent, "solver_failed"
    if not (np.isfinite(w).all() and np.isfinite(lam_x).all() and np.isfinite(lam_a).all()):
        checked.success, checked.status = False, f"{status}; non-finite result"
        return checked, spent, "non_finite"
    if start + elapsed > deadline_s:
        checked.success = False
        checked.status = f"{status}; late by {1e3 * (start + elapsed - deadline_s):.1f} ms"
        return checked, spent, "deadline"
    return checked, spent, None


def finite_action(action: np.ndarray) -> tuple[np.ndarray, bool]:
    """`action` (6,) clipped to [-1, 1], or the level-hover command (zeros) where it is not
    six finite numbers; and whether it was replaced."""
    try:
        values = np.asarray(action, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return np.zeros(INPUT_DIM), True
    if values.shape != (INPUT_DIM,) or not np.isfinite(values).all():
        return np.zeros(INPUT_DIM), True
    return np.clip(values, -1.0, 1.0), False
