"""Names of the controllers' choices, importable without numpy or CasADi (the CLI's options)."""

from __future__ import annotations

from typing import Literal, get_args

SolverName = Literal["rti", "fatrop", "ipopt"]
SOLVER_NAMES: tuple[SolverName, ...] = get_args(SolverName)
"""The MPCC's solvers (`controllers.mpcc_solvers`)."""

Cooperation = Literal["sequential", "priority"]
COOPERATION_MODES: tuple[Cooperation, ...] = get_args(Cooperation)
"""Algorithm 2's sequential consensus, or priority planning (paper Fig. 4)."""
