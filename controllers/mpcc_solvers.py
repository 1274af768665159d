"""Solvers for `MPCCProblem`: real-time iteration (Gauss-Newton SQP + hpipm) and full NLPs.

* ``"rti"``: real-time iteration (Diehl): a fixed number of Gauss-Newton SQP steps per control
  step (`MPCCPolicy(rti_steps=...)`, 1 by default). Compiled code
  evaluates, at the shifted guess, the exact cost gradient, the Gauss-Newton Hessian
  ``2 J_r^T J_r`` of the residual form (block diagonal per stage), the constraints and their
  Jacobian; hpipm (Riccati-based interior point, ``mode: speed_abs``) solves the structured QP in
  the step. The gradient comes from the costs module's objective, so a converged iterate is a
  KKT point of the same objective the env rewards; only the Hessian is approximated.
* ``"fatrop"``: the full NLP with fatrop's structure detection (exact Hessian).
* ``"ipopt"``: the full NLP with Ipopt, the reference.

All take and return the same `SolveResult`; none raises on a failed solve.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal, Protocol

import casadi as ca
import numpy as np

from cinema_env.symbolic import array_buffer, native
from controllers.mpcc_problem import MPCCProblem
from controllers.names import SolverName

_QP_INFINITY = 1e3
"""Infinite QP bounds are replaced by this step size: hpipm's interior point then converges in
about 10 iterations, where CasADi's default 1e8 makes it run out of its iteration budget."""


HPIPM_OPTIONS: Mapping[str, str | int | float] = MappingProxyType({
    "mode": "speed_abs", "iter_max": 50, "mu0": 0.1, "res_m_max": 1e-4,
})
"""hpipm's interior point in the RTI: `speed_abs` mode (the absolute formulation, stopping on
the complementarity measure mu <= res_m_max = 1e-4 alone, without computing the other
residuals), and an initial barrier mu0 = 0.1 (the mode's default is 10) for these
warm-started QPs, whose step is small (docs/design/history.md gives the measurements)."""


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
    """Gauss-Newton SQP steps with a structured QP solved by hpipm.

    One SQP step is one CasADi Function (`mpcc_rti_step`, an MX graph of two calls): an SX
    function evaluates, at the iterate w, everything the QP needs in the step dw (the Gauss-Newton
    Hessian, the cost gradient, the constraint Jacobian and the bounds shifted by w and g(w)), and
    hpipm solves that QP. The SX function is compiled to machine code once per configuration
    (`cinema_env.symbolic.native` at -O1, cached on disk). The step runs through CasADi's buffer API
    over preallocated numpy arrays, without SWIG's conversion of each argument to a CasADi matrix
    and back. The buffer's statistics are the QP's (success, return status, iterations). (A buffer
    of the bare QP Function gives wrong steps from its second call on: the hpipm interface adds into
    its outputs; the MX wrapper's buffer does not.)
    """

    def __init__(self, problem: MPCCProblem, hessian_regularization: float = 1e-8) -> None:
        if problem.gap_sign != -1.0:
            raise ValueError("hpipm needs the gaps as F(z_k, v_k) - z_{k+1} (gap_sign = -1)")
        self.problem = problem
        w, p = problem.w, problem.p
        lbw, ubw = ca.SX.sym("lbw", problem.n_w), ca.SX.sym("ubw", problem.n_w)
        jac_r = ca.jacobian(problem.residuals, w)
        hessian = 2 * ca.mtimes(jac_r.T, jac_r) + hessian_regularization * ca.SX.eye(problem.n_w)
        jac_g = ca.jacobian(problem.g, w)
        prepare = ca.Function(
            "mpcc_rti_prepare", [w, p, lbw, ubw],
            [hessian, ca.gradient(problem.f, w), jac_g, problem.lbg - problem.g,
             problem.ubg - problem.g, lbw - w, ubw - w],
            {"cse": True},
        )
        prepare = native(prepare, optimization="-O1")
        n = problem.config.horizon
        options: dict[str, Any] = {
            "N": n,
            "nx": [problem.state_index.shape[1]] * (n + 1),
            "nu": problem.nu_per_stage,
            "ng": problem.ng_per_stage,
            "hpipm": dict(HPIPM_OPTIONS),
            "inf": _QP_INFINITY,
            "error_on_fail": False,
        }
        qp = ca.conic(
            "mpcc_qp", "hpipm", {"h": prepare.sparsity_out(0), "a": prepare.sparsity_out(2)},
            options,
        )
        symbols = [
            ca.MX.sym(name, size)
            for name, size in (("w", problem.n_w), ("p", problem.layout.size),
                               ("lbw", problem.n_w), ("ubw", problem.n_w),
                               ("lam_x0", problem.n_w), ("lam_a0", problem.g.shape[0]))
        ]
        h, g, a, lba, uba, lbx, ubx = prepare(*symbols[:4])
        sol = qp(h=h, g=g, a=a, lba=lba, uba=uba, lbx=lbx, ubx=ubx,
                 lam_x0=symbols[4], lam_a0=symbols[5])
        self.step_function = ca.Function(
            "mpcc_rti_step", symbols, [symbols[0] + sol["x"], sol["lam_x"], sol["lam_a"]]
        )
        self._inputs, self._outputs, self._buffer, self._run = array_buffer(self.step_function)

    def solve(
        self, guess: np.ndarray, lam_w: np.ndarray, lam_g: np.ndarray, p: np.ndarray,
        lbw: np.ndarray, ubw: np.ndarray, sqp_steps: int,
    ) -> SolveResult:
        w_in, p_in, lbw_in, ubw_in, lam_x_in, lam_a_in = self._inputs
        w_out, lam_x_out, lam_a_out = self._outputs
        w_in[:], p_in[:], lbw_in[:], ubw_in[:] = guess, p, lbw, ubw
        lam_x_in[:], lam_a_in[:] = lam_w, lam_g
        if not (np.all(np.isfinite(w_in)) and np.all(np.isfinite(p_in))):
            return SolveResult(guess.copy(), lam_w, lam_g, False, "non-finite QP data", 0)
        success, status, done = True, "ok", 0
        for _ in range(sqp_steps):  # each accepted iterate is checked finite below
            self._run()
            done += 1
            stats = self._buffer.stats()
            if not stats["success"] or not np.all(np.isfinite(w_out)):
                success, status = False, str(stats.get("return_status", "qp failed"))
                break
            w_in[:], lam_x_in[:], lam_a_in[:] = w_out, lam_x_out, lam_a_out
        return SolveResult(w_in.copy(), lam_x_in.copy(), lam_a_in.copy(), success, status, done)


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
            return SolveResult(guess, lam_w, lam_g, False, error_summary(error), 0)
        stats = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        success = bool(stats["success"]) and bool(np.all(np.isfinite(w)))
        return SolveResult(
            w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel(), success,
            str(stats["return_status"]), int(stats.get("iter_count", 0)),
        )


def error_summary(error: BaseException) -> str:
    """An exception's message in one line of at most 200 characters: its last line (CasADi's
    messages end with the cause)."""
    lines = str(error).strip().splitlines()
    return (lines[-1] if lines else type(error).__name__)[:200]


def build_solver(problem: MPCCProblem, name: SolverName) -> Solver:
    """The solver `name` for a problem built with the gap sign that solver needs."""
    if name == "rti":
        return RTISolver(problem)
    return NLPSolver(problem, name)


def gap_sign(name: SolverName) -> float:
    """+1: gaps as z_{k+1} - F (fatrop, Ipopt); -1: F - z_{k+1} (hpipm in the RTI)."""
    return -1.0 if name == "rti" else 1.0
