"""Policies by name, as the benchmark suite and `cinema run` know them.

``mpcc`` (the default solver mode, RTI), ``mpcc-fatrop`` and ``mpcc-ipopt`` (full NLP solves),
``mpcc-priority`` (priority planning instead of Algorithm 2's sequential consensus),
``mpcc-novis`` (the MPCC with both visibility weights at 0: what visibility planning buys),
``heuristic`` (look at the subjects, follow the rail), ``hover``, ``random``, and
``rl:PATH`` (a stable-baselines3 checkpoint, found from the working directory first, then the
repository's ``checkpoints/``; paths outside it need ``trusted=True``, since SB3 zips carry
pickles: `controllers.checkpoints`). Importing this module is cheap (no numpy): the CLI's
options read its names.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cinema_env.scene import Scenario
    from controllers.base import Policy

POLICY_NAMES = (
    "mpcc", "mpcc-fatrop", "mpcc-ipopt", "mpcc-priority", "mpcc-novis",
    "heuristic", "hover", "random",
)
DEFAULT_POLICIES = ("mpcc", "heuristic")


def _mpcc(visibility: bool = True, **options: Any) -> Callable[..., Policy]:
    def build(scenario: Scenario, seed: int, solve_budget_s: float | None = None) -> Policy:
        from cinema_env.costs import DEFAULT_WEIGHTS
        from controllers.mpcc import MPCCPolicy

        weights = DEFAULT_WEIGHTS if visibility else DEFAULT_WEIGHTS.without_visibility()
        return MPCCPolicy(scenario, weights=weights, solve_budget_s=solve_budget_s, **options)

    return build


def _heuristic(scenario: Scenario, seed: int) -> Policy:
    from controllers.heuristic import HeuristicPolicy

    return HeuristicPolicy(scenario)


def _hover(scenario: Scenario, seed: int) -> Policy:
    from controllers.base import HoverPolicy

    return HoverPolicy(len(scenario.actors), len(scenario.drones))


def _random(scenario: Scenario, seed: int) -> Policy:
    from controllers.base import RandomPolicy

    return RandomPolicy(seed)


_BUILDERS: dict[str, Callable[..., Policy]] = {
    "mpcc": _mpcc(solver="rti"),
    "mpcc-fatrop": _mpcc(solver="fatrop"),
    "mpcc-ipopt": _mpcc(solver="ipopt"),
    "mpcc-priority": _mpcc(solver="rti", cooperation="priority"),
    "mpcc-novis": _mpcc(visibility=False, solver="rti"),
    "heuristic": _heuristic,
    "hover": _hover,
    "random": _random,
}


def make_policy(name: str, scenario: Scenario, seed: int = 0, trusted: bool = False,
                solve_budget_s: float | None = None) -> Policy:
    """The policy called `name` for `scenario`; raises ValueError naming the unknown policy.
    `solve_budget_s` is the MPCC policies' solve-time budget per control step (s; None: their
    default, ``math.inf``: none); the other policies ignore it."""
    if name.startswith("rl:"):
        from cinema_env.observation import ObservationLayout
        from controllers.rl import RLPolicy

        layout = ObservationLayout(len(scenario.actors), len(scenario.drones))
        return RLPolicy(name[3:], trusted=trusted, layout=layout)
    builder = _BUILDERS.get(name)
    if builder is None:
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(POLICY_NAMES)} or rl:PATH")
    if name.startswith("mpcc"):
        return builder(scenario, seed, solve_budget_s)
    return builder(scenario, seed)
