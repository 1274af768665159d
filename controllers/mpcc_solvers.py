"""Solvers for `MPCCProblem`: real-time iteration (Gauss-Newton SQP + hpipm) and full NLPs.

* ``"rti"``: real-time iteration (Diehl): a fixed number of Gauss-Newton SQP steps per control
  step (`MPCCPolicy(rti_steps=...)`, 2 by default). One CasADi Function
  evaluates, at the shifted guess, the exact cost gradient, the Gauss-Newton Hessian
  ``2 J_r^T J_r`` of the residual form (block diagonal per stage), the constraints and their
  Jacobian; hpipm (Riccati-based interior point, ``mode: speed``) solves the structured QP in
  the step. The gradient comes from the costs module's objective, so a converged iterate is a
  KKT point of the same objective the env rewards; only the Hessian is approximated.
* ``"fatrop"``: the full NLP with fatrop's structure detection (exact Hessian).
* ``"ipopt"``: the full NLP with Ipopt, the reference.

All take and return the same `SolveResult`; none raises on a failed solve.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import casadi as ca
import numpy as np

from controllers.mpcc_problem import MPCCProblem

SolverName = Literal["rti", "fatrop", "ipopt"]
SOLVER_NAMES: tuple[SolverName, ...] = ("rti", "fatrop", "ipopt")
_QP_INFINITY = 1e3
"""Infinite QP bounds are replaced by this step size: hpipm's interior point then converges in
about 10 iterations, where CasADi's default 1e8 makes it run out of its iteration budget."""


@dataclass
class SolveResult:
    """A solver's answer: primal w, multipliers of the bounds and constraints, status."""

    w: np.ndarray
    lam_w: np.ndarray
    lam_g: np.ndarray
    success: bool
    status: str
    iterations: int


class Solver(Protocol):
    problem: MPCCProblem

    def solve(
        self, guess: np.ndarray, lam_w: np.ndarray, lam_g: np.ndarray, p: np.ndarray,
        lbw: np.ndarray, ubw: np.ndarray, sqp_steps: int,
    ) -> SolveResult:
        """Improve `guess` (warm start with multipliers) for parameters p within the bounds;
        `sqp_steps` Gauss-Newton steps for the RTI (the NLP solvers iterate to convergence)."""
        ...


class RTISolver:
    """Gauss-Newton SQP steps with a structured QP solved by hpipm."""

    def __init__(self, problem: MPCCProblem, hessian_regularization: float = 1e-8) -> None:
        if problem.gap_sign != -1.0:
            raise ValueError("hpipm needs the gaps as F(z_k, v_k) - z_{k+1} (gap_sign = -1)")
        self.problem = problem
        w, p = problem.w, problem.p
        jac_r = ca.jacobian(problem.residuals, w)
        hessian = 2 * ca.mtimes(jac_r.T, jac_r) + hessian_regularization * ca.SX.eye(problem.n_w)
        gradient = ca.gradient(problem.f, w)
        jac_g = ca.jacobian(problem.g, w)
        self._prepare = ca.Function(
            "mpcc_rti_prepare", [w, p], [hessian, gradient, jac_g, problem.g],
            {"cse": True},
        )
        n = problem.config.horizon
        options = {
            "N": n,
            "nx": [problem.state_index.shape[1]] * (n + 1),
            "nu": problem.nu_per_stage,
            "ng": problem.ng_per_stage,
            "hpipm": {
                "mode": "speed", "iter_max": 50, "res_g_max": 1e-4, "res_b_max": 1e-6,
                "res_d_max": 1e-6, "res_m_max": 1e-5,
            },
            "inf": _QP_INFINITY,
            "error_on_fail": False,
        }
        self._qp = ca.conic(
            "mpcc_qp", "hpipm",
            {"h": self._prepare.sparsity_out(0), "a": self._prepare.sparsity_out(2)},
            options,
        )
        self._lbg, self._ubg = problem.lbg, problem.ubg

    def solve(
        self, guess: np.ndarray, lam_w: np.ndarray, lam_g: np.ndarray, p: np.ndarray,
        lbw: np.ndarray, ubw: np.ndarray, sqp_steps: int,
    ) -> SolveResult:
        w = guess.copy()
        success, status, done = True, "ok", 0
        for _ in range(sqp_steps):
            hessian, gradient, jac_g, g = self._prepare(w, p)
            g = np.asarray(g).ravel()
            done += 1
            try:
                sol = self._qp(
                    h=hessian, g=gradient, a=jac_g, lba=self._lbg - g, uba=self._ubg - g,
                    lbx=lbw - w, ubx=ubw - w, lam_x0=lam_w, lam_a0=lam_g,
                )
            except RuntimeError as error:  # CasADi rejects ill-posed (e.g. NaN) QP data
                return SolveResult(w, lam_w, lam_g, False, _first_line(error), done)
            step = np.asarray(sol["x"]).ravel()
            stats = self._qp.stats()
            if not stats["success"] or not np.all(np.isfinite(step)):
                success, status = False, str(stats.get("return_status", "qp failed"))
                break
            w = w + step
            lam_w = np.asarray(sol["lam_x"]).ravel()
            lam_g = np.asarray(sol["lam_a"]).ravel()
        return SolveResult(w, lam_w, lam_g, success, status, done)


class NLPSolver:
    """The full NLP with fatrop (structure detection) or Ipopt; warm-started primal."""

    def __init__(
        self, problem: MPCCProblem, name: Literal["fatrop", "ipopt"], max_iter: int = 100
    ) -> None:
        self.problem = problem
        nlp = {"x": problem.w, "p": problem.p, "f": problem.f, "g": problem.g}
        if name == "fatrop":
            options = {
                "structure_detection": "auto",
                "equality": problem.equality.tolist(),
                "expand": True,
                "print_time": False,
                "error_on_fail": False,
                "fatrop": {"print_level": 0, "max_iter": max_iter, "mu_init": 1e-2},
            }
        else:
            options = {
                "expand": True,
                "print_time": False,
                "error_on_fail": False,
                "ipopt": {
                    "print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-6,
                    "mu_strategy": "adaptive",
                },
            }
        self._solver = ca.nlpsol(f"mpcc_{name}", name, nlp, options)

    def solve(
        self, guess: np.ndarray, lam_w: np.ndarray, lam_g: np.ndarray, p: np.ndarray,
        lbw: np.ndarray, ubw: np.ndarray, sqp_steps: int,
    ) -> SolveResult:
        solver = self._solver
        try:
            sol = solver(
                x0=guess, p=p, lbx=lbw, ubx=ubw, lbg=self.problem.lbg, ubg=self.problem.ubg,
                lam_x0=lam_w, lam_g0=lam_g,
            )
        except RuntimeError as error:  # CasADi rejects ill-posed (e.g. NaN) problem data
            return SolveResult(guess, lam_w, lam_g, False, _first_line(error), 0)
        stats = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        success = bool(stats["success"]) and bool(np.all(np.isfinite(w)))
        return SolveResult(
            w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel(), success,
            str(stats["return_status"]), int(stats.get("iter_count", 0)),
        )


def _first_line(error: Exception) -> str:
    return str(error).strip().splitlines()[-1][:200]


def build_solver(problem: MPCCProblem, name: SolverName) -> Solver:
    """The solver `name` for a problem built with the gap sign that solver needs."""
    if name == "rti":
        return RTISolver(problem)
    return NLPSolver(problem, name)


def gap_sign(name: SolverName) -> float:
    """+1: gaps as z_{k+1} - F (fatrop, Ipopt); -1: F - z_{k+1} (hpipm in the RTI)."""
    return -1.0 if name == "rti" else 1.0
