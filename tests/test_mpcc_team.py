"""The team's published plans as each drone of Algorithm 2 reads the others."""

from __future__ import annotations

import numpy as np

from cinema_env.model import GIMBAL_PITCH, GIMBAL_YAW, PX, PY, PZ, YAW
from controllers.mpcc_problem import MPCCProblem, ProblemConfig
from controllers.mpcc_team import TeamPlans

HORIZON = 4


def _plan(problem: MPCCProblem, offset: float) -> np.ndarray:
    """A plan whose every number is distinct: w_i = offset + i."""
    return offset + np.arange(problem.n_w, dtype=float)


def test_others_read_published_plans_and_observed_positions_in_observation_order() -> None:
    problem = MPCCProblem(ProblemConfig(n_subjects=1, n_others=2, horizon=HORIZON))
    team = TeamPlans(3, HORIZON, priority=False)
    plan = _plan(problem, 1000.0)
    team.publish(1, plan, problem)
    own = np.array([1.0, 2.0, 3.0])
    offsets = np.array([[10.0, 0.0, 0.0], [0.0, 20.0, 0.0]])  # drone 1, drone 2 seen by 0
    positions, views = team.others(0, own, offsets)
    assert positions.shape == (HORIZON + 1, 2, 3) and views.shape == (HORIZON + 1, 2, 4)
    for k in range(HORIZON + 1):
        z = problem.state_index[k]
        np.testing.assert_array_equal(positions[k, 0], plan[z[[PX, PY, PZ]]])
        assert views[k, 0, 0] == plan[z[YAW]] + plan[z[GIMBAL_YAW]]
        assert views[k, 0, 1] == plan[z[GIMBAL_PITCH]]
        assert views[k, 0, 2:].tolist() == [1.0, 1.0]  # cooperative, fixed lens
    # Drone 2 has no plan: its observed position at every stage, camera unknown.
    np.testing.assert_array_equal(positions[:, 1], np.tile([1.0, 22.0, 3.0], (HORIZON + 1, 1)))
    np.testing.assert_array_equal(views[:, 1], np.tile([0.0, 0.0, 0.0, 1.0], (HORIZON + 1, 1)))
    # Dropping the plan (a brake) turns drone 1 back into its observed position.
    team.publish(1, None, problem)
    positions, views = team.others(0, own, offsets)
    np.testing.assert_array_equal(positions[:, 0], np.tile([11.0, 2.0, 3.0], (HORIZON + 1, 1)))
    assert np.all(views[:, 0, 2] == 0.0)


def test_priority_mode_is_cooperative_only_towards_the_drones_it_yields_to() -> None:
    problem = MPCCProblem(ProblemConfig(n_subjects=1, n_others=2, horizon=HORIZON))
    team = TeamPlans(3, HORIZON, priority=True)
    for drone in range(3):
        team.publish(drone, _plan(problem, 100.0 * drone), problem)
    offsets = np.zeros((2, 3))
    factors = [team.others(i, np.zeros(3), offsets)[1][0, :, 2].tolist() for i in range(3)]
    # Drone i's others in index order without i; factor 1 for j < i only.
    assert factors == [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]
    team.clear()
    positions, _ = team.others(2, np.array([5.0, 5.0, 5.0]), offsets)
    np.testing.assert_array_equal(positions, np.full((HORIZON + 1, 2, 3), 5.0))
