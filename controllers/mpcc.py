"""The paper's MPCC (eq. 8) as a policy, with Algorithm 2 for several drones.

Each control step every drone builds its parameter vector from its own observation only
(`cinema_env.observation`): its state, the subjects' Kalman estimates (constant-velocity
prediction over the horizon), the local rail vector, beta, the framing targets and the other
drones' latest plans. The solver is built once per configuration (subjects, other drones,
horizon, step, solver; `SOLVER_CACHE` counts builds): rails, framing, beta and weights are
parameters, so live changes never rebuild it.

Warm start (`controllers.mpcc_warm_start`): the previous solution shifted by one control
period (``1/control_hz``; the planning step ``dt_s`` is at least that long and stages are
interpolated), with its multipliers. Theta is the drone's own state: it starts at the
observation's theta* and then follows the shifted plan; it is re-synchronised to theta* when the
rail changed (the rail vector no longer describes the old curve at theta) or theta drifted more
than ``resync_distance_m`` from theta*, and it is always kept inside the observation's rail
window.

Several drones (Algorithm 2): in ``"sequential"`` mode drones plan one after another each step
(in index order, except that drones whose last solve the solve-time budget skipped go first);
drone i puts an ellipsoid constraint and the mutual-visibility cost on every other drone, at
their latest plans (re-planned this step, else last step's plan shifted, else the constant
position from the observation's ``others`` field). The visibility cost is cooperative: drone i
pays both for other drones in its own image and for standing in their planned images, so
either side of a pair can resolve a conflict. In ``"priority"`` mode every cost term stays and
only who yields changes: drone i avoids (ellipsoids) and keeps out of the images of only the
drones of higher priority (lower index); it still pays for any drone in its own image.

Static obstacles (`controllers.mpcc_obstacles`): every box, cylinder and house wall of the
scenario is a keep-out row with the stages' slack, in a fixed number of slots per drone filled
each step with the obstacles nearest to its plan, and the occlusion cost of
`cinema_env.occlusion` sees the obstacles nearest to its sight lines.

Never dies in the loop: a solver that raises, fails, answers with a non-finite number or after
the step's solve-time budget, a plan that `controllers.slack_recovery.SlackMonitor` rejects
(its leading slacks too deep and not leading out), or an error in the policy's own step code
(`controllers.mpcc_guard`) falls back to the shifted previous plan, or, without one, to
`brake_action` (the level hover where even that is not finite). `last_stats` reports each
step; `fallback_counts` counts them by kind and `fallback_reasons` by cause; ``alarm`` rises
when the monitor finds the trouble persistent.
"""

from __future__ import annotations

import time

import numpy as np

from cinema_env.camera import BEBOP2_INTRINSICS, Intrinsics
from cinema_env.costs import DEFAULT_WEIGHTS, CostWeights
from cinema_env.model import (
    DEFAULT_PARAMS,
    INPUT_DIM,
    PX,
    PZ,
    YAW,
    QuadrotorParams,
)
from cinema_env.observation import ObservationLayout, agent_index, agent_name, model_state
from cinema_env.obstacles import OBSTACLE_SIZE
from cinema_env.occlusion import sight_fraction_values
from cinema_env.scene import Scenario
from controllers.base import Fallback, PolicyStats, brake_action
from controllers.mpcc_guard import (
    default_solve_budget_s,
    finite_action,
    guarded_solve,
)
from controllers.mpcc_obstacles import (
    DEFAULT_OBSTACLE_SLOTS,
    DEFAULT_OCCLUDER_SLOTS,
    OCCLUSION_SPREAD_M_S,
    ObstacleSlots,
)
from controllers.mpcc_problem import MPCCProblem, ProblemConfig
from controllers.mpcc_solvers import Solver, SolverName, build_solver, error_summary, gap_sign
from controllers.mpcc_team import TeamPlans
from controllers.mpcc_warm_start import (
    NLP_SLACK_FLOOR,
    DroneMemory,
    resynced_theta,
    shifted_plan,
    warm_start_guess,
)
from controllers.names import Cooperation
from controllers.slack_recovery import SlackMonitor, SlackRules


class SolverCache:
    """Built problems and solvers by (configuration, solver name); counts builds."""

    def __init__(self) -> None:
        self._solvers: dict[tuple[ProblemConfig, SolverName], Solver] = {}
        self.builds = 0

    def get(self, config: ProblemConfig, name: SolverName) -> Solver:
        key = (config, name)
        solver = self._solvers.get(key)
        if solver is None:
            solver = build_solver(MPCCProblem(config, gap_sign(name)), name)
            self._solvers[key] = solver
            self.builds += 1
        return solver

SOLVER_CACHE = SolverCache()
"""Shared by all policies of the process: a configuration is built once."""

class MPCCPolicy:
    """Model predictive contouring control of every drone of a scenario (Algorithm 2).

    `dt_s` is the planning step (s); the env's control period ``1 / scenario.control_hz``
    must not be longer. `rail_speed_m_s` bounds theta_dot (m/s), by default +-max horizontal
    speed (a negative lower bound lets framing pull the drone back along its rail). A shifted
    plan serves as fallback for at most `max_shifted_steps` control steps (it goes stale as
    the plant departs from it), then the drone brakes to a hover. The RTI takes `rti_steps`
    Gauss-Newton steps per control step (`rti_cold_steps` without a plan to start from).
    `solve_budget_s` bounds the wall time of a whole `act` call's solves (s; default the
    control period less `controllers.mpcc_guard.DEFAULT_SOLVE_MARGIN` of it, ``inf``: no
    budget): a late answer is replaced by the shifted plan, and drones whose turn comes after
    the budget is spent fly their shifted plans unsolved (a drone without a usable shifted plan
    always solves and applies its answer); the drones with the stalest plans take their turns
    first (`_turn`), so the skipped ones solve at the next step. `slack_tolerance`,
    `alarm_slack` and `alarm_after` are the `SlackRules` fields of the same names
    (`slack_rules` gives all of them);
    `obstacle_slots` and `occluder_slots` bound the static obstacles each drone's problem
    carries (at most the scenario's primitive count), and `occlusion_spread_m_s` (m/s) widens
    the occlusion margin along the horizon (`controllers.mpcc_obstacles`). An obstacle the
    planner cannot model stops a shot file from loading (`cinema_env.shotfile`), and a
    scenario built in Python with one raises `cinema_env.obstacles.UnmodelledObstacleError`
    here, naming it.
    """

    def __init__(
        self, scenario: Scenario, *, horizon: int = 20, dt_s: float = 0.1,
        solver: SolverName = "rti", weights: CostWeights = DEFAULT_WEIGHTS,
        cooperation: Cooperation = "sequential", intrinsics: Intrinsics = BEBOP2_INTRINSICS,
        params: QuadrotorParams = DEFAULT_PARAMS, rail_speed_m_s: tuple[float, float] | None = None,
        slack_tolerance: float = 0.3, alarm_slack: float = 0.6, alarm_after: int = 5,
        resync_distance_m: float = 1.0, max_shifted_steps: int = 5, rti_steps: int = 1,
        rti_cold_steps: int = 10, solve_budget_s: float | None = None,
        slack_rules: SlackRules | None = None, obstacle_slots: int = DEFAULT_OBSTACLE_SLOTS,
        occluder_slots: int = DEFAULT_OCCLUDER_SLOTS,
        occlusion_spread_m_s: float = OCCLUSION_SPREAD_M_S,
        cache: SolverCache = SOLVER_CACHE,
    ) -> None:
        control_period = 1.0 / scenario.control_hz
        if solve_budget_s is None:
            solve_budget_s = default_solve_budget_s(control_period)
        if not solve_budget_s > 0:
            raise ValueError(f"solve_budget_s must be > 0 s (inf: none), got {solve_budget_s!r}")
        if dt_s < control_period - 1e-9:
            raise ValueError(f"dt_s = {dt_s} s is shorter than the control period {control_period}")
        if cooperation not in ("sequential", "priority"):
            raise ValueError(f"cooperation must be 'sequential' or 'priority', got {cooperation!r}")
        self.n_drones, self.n_subjects = len(scenario.drones), len(scenario.actors)
        self.layout = ObservationLayout(self.n_subjects, self.n_drones)
        self._zooms = tuple(d.zoom for d in scenario.drones)
        """Each drone's zoom spec (`cinema_env.zoom`; None: a fixed lens)."""
        self._layouts = [
            ObservationLayout(self.n_subjects, self.n_drones, zoom is not None)
            for zoom in self._zooms
        ]
        self.horizon, self.dt_s, self.solver_name = horizon, dt_s, solver
        self._visibility_forms = tuple(d.shot.visibility for d in scenario.drones)
        self.weights = weights
        self.cooperation = cooperation
        self.intrinsics, self.params = intrinsics, params
        v = params.max_horizontal_speed_m_s
        self.rail_speed_m_s = (-v, v) if rail_speed_m_s is None else rail_speed_m_s
        self.slack_rules = slack_rules or SlackRules(
            tolerance=slack_tolerance, alarm_slack=alarm_slack, alarm_after=alarm_after
        )
        self._slots = ObstacleSlots(
            scenario.obstacles, params, horizon * dt_s, obstacle_slots, occluder_slots,
            spread_m_s=occlusion_spread_m_s,
        )
        self.resync_distance_m = resync_distance_m
        self.max_shifted_steps = max_shifted_steps
        self.rti_steps, self.rti_cold_steps = rti_steps, rti_cold_steps
        self.control_period_s = control_period
        self.solve_budget_s = solve_budget_s
        self.shift_fraction = control_period / dt_s
        self._cache = cache
        self._solvers = [cache.get(self._config(i), solver) for i in range(self.n_drones)]
        self._memory = [DroneMemory() for _ in range(self.n_drones)]
        self._team = TeamPlans(self.n_drones, horizon, cooperation == "priority")
        self._monitors = [
            SlackMonitor(self.slack_rules, dt_s, control_period) for _ in range(self.n_drones)
        ]
        self.last_stats: dict[str, PolicyStats] = {}

    @property
    def weights(self) -> CostWeights:
        """The cost weights every drone plans with (a live edit applies from the next step)."""
        return self._weights_set

    @weights.setter
    def weights(self, weights: CostWeights) -> None:
        self._weights_set = weights
        self._weights = [weights.with_visibility(form).vector() for form in self._visibility_forms]
        """Each drone's weight vector: `weights` with its shot's visibility form."""

    def _config(self, drone: int) -> ProblemConfig:
        avoided = None if self.cooperation == "sequential" else drone
        return ProblemConfig(
            self.n_subjects, self.n_drones - 1, self.horizon, self.dt_s, self.control_period_s,
            self.intrinsics, self.params, n_obstacles=self._slots.n_obstacles,
            n_occluders=self._slots.n_occluders, n_avoided=avoided, zoom=self._zooms[drone],
        )

    @property
    def solver_builds(self) -> int:
        """Solvers built so far by this policy's cache (all policies sharing it)."""
        return self._cache.builds

    @property
    def fallback_counts(self) -> dict[str, dict[str, int]]:
        """Per agent: how many steps used each of "none", "shifted", "hover"."""
        return {agent_name(i): dict(m.counts) for i, m in enumerate(self._memory)}

    @property
    def fallback_reasons(self) -> dict[str, dict[str, int]]:
        """Per agent: how many fallbacks each `FaultReason` caused."""
        return {agent_name(i): dict(m.reasons) for i, m in enumerate(self._memory)}

    def plans(self) -> dict[str, np.ndarray]:
        """Each drone's latest planned positions (N+1, 3), world ENU, at t + k dt_s."""
        result = {}
        for i, memory in enumerate(self._memory):
            if memory.plan is not None:
                problem = self._solvers[i].problem
                result[agent_name(i)] = memory.plan[problem.state_index[:, PX : PZ + 1]]
        return result

    def inject_failure(self, agent: str, steps: int = 1) -> None:
        """Make the next `steps` solves of `agent` fail: their parameters carry NaN, so the
        solver itself fails (the real code path) and the fallback logic runs."""
        self._memory[agent_index(agent)].fail_next += steps

    def reset(self, seed: int | None = None) -> None:
        """Forget plans, theta and statistics (the built solvers stay)."""
        self._memory = [DroneMemory() for _ in range(self.n_drones)]
        self._team.clear()
        for monitor in self._monitors:
            monitor.reset()
        self.last_stats = {}

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every observed drone's action; a fault of any kind in a drone's step (solver or
        policy code) is a counted fallback, never an exception or a non-finite action."""
        deadline = time.perf_counter() + self.solve_budget_s
        for i, memory in enumerate(self._memory):
            if memory.plan is not None:
                problem = self._solvers[i].problem
                memory.plan = shifted_plan(
                    problem, memory.plan, self.shift_fraction, self.dt_s, self.params
                )
                memory.plan_age += 1
                self._team.publish(i, memory.plan, problem)
        actions, stats = {}, {}
        for agent in sorted(observations, key=self._turn):
            i = agent_index(agent)
            try:
                fields = self._layouts[i].split(np.asarray(observations[agent], dtype=float))
                action, stats[agent] = self._act_one(i, fields, self._weights[i], deadline)
            except Exception as error:  # the loop carries on: counted, reported, braking
                action, stats[agent] = self._policy_fault(i, error)
            actions[agent] = action.astype(np.float32)
        self.last_stats = stats
        return actions

    def _turn(self, agent: str) -> tuple[float, int]:
        """The order of the drones' solves in a step: the stalest plan first (no plan at all
        before any), ties by index. When every drone solved last step this is the index
        order; when the solve-time budget cut the last step short, the drones it skipped
        solve first, so the budget passes round the team instead of always skipping the same
        drones."""
        i = agent_index(agent)
        memory = self._memory[i]
        age = float("inf") if memory.plan is None else float(memory.plan_age)
        return -age, i

    def _policy_fault(self, drone: int, error: Exception) -> tuple[np.ndarray, PolicyStats]:
        """The shifted plan's first input (where usable), else the level-hover command, after
        the policy's own code failed for `drone` (counted as "policy_error")."""
        memory = self._memory[drone]
        memory.reasons["policy_error"] += 1
        action: np.ndarray | None = None
        problem = self._solvers[drone].problem
        columns = problem.config.action_columns()
        if memory.plan is not None and memory.plan_age <= self.max_shifted_steps:
            first = memory.plan[problem.input_index[0, columns]]
            action = first if np.isfinite(first).all() else None
        fallback: Fallback = "shifted" if action is not None else "hover"
        if action is None:
            memory.plan = None
            self._team.publish(drone, None, problem)
            action = np.zeros(len(columns))
        memory.counts[fallback] += 1
        status = f"policy error {type(error).__name__}: {error_summary(error)}"
        alarm = self._monitors[drone].update(False, np.zeros(0))
        return np.clip(action, -1.0, 1.0), PolicyStats(
            0.0, status, float("nan"), fallback, 0, alarm, "policy_error"
        )

    def _act_one(
        self, drone: int, fields: dict[str, np.ndarray], weights: np.ndarray, deadline_s: float
    ) -> tuple[np.ndarray, PolicyStats]:
        memory = self._memory[drone]
        solver = self._solvers[drone]
        problem = solver.problem
        x0 = model_state(fields)
        zoom0 = float(fields["zoom"][0]) if "zoom" in fields else 1.0
        columns = problem.config.action_columns()
        if memory.plan is not None:  # observed yaw wraps at +-pi; the planned yaw does not
            planned_yaw = memory.plan[problem.state_index[0, YAW]]
            x0[YAW] = planned_yaw + (x0[YAW] - planned_yaw + np.pi) % (2 * np.pi) - np.pi
        rail = fields["rail_params"].copy()
        theta0 = resynced_theta(
            memory, problem, rail, float(fields["rail_progress"][0]), self.resync_distance_m
        )
        subjects = fields["subjects"].copy()
        subjects[:, 0:3] += fields["position"]
        obstacles, occluders, sight = self._obstacle_rows(memory, problem, x0, subjects, fields)
        spread = self._slots.spreads(np.arange(self.horizon + 1) * self.dt_s)
        p = problem.layout.pack(
            x0, theta0, subjects, rail, fields["framing"], weights,
            float(fields["beta"][0]),
            *self._team.others(drone, fields["position"], fields["others"]),
            obstacles=obstacles, occluders=occluders, sight=sight, zoom0=zoom0, spread=spread,
        )
        if memory.fail_next > 0:
            memory.fail_next -= 1
            p[problem.layout.slices["x0"]] = np.nan
        lbw, ubw = problem.bounds(x0, rail, self.rail_speed_m_s, zoom0)
        cold = memory.plan is None
        slack_floor = 0.0 if self.solver_name == "rti" else NLP_SLACK_FLOOR
        guess = warm_start_guess(memory, problem, x0, theta0, slack_floor, zoom0)
        guess = np.clip(guess, lbw, ubw)
        lam_w = np.zeros(problem.n_w) if cold or memory.lam_w is None else memory.lam_w
        lam_g = np.zeros(problem.g.shape[0]) if cold or memory.lam_g is None else memory.lam_g
        # The budget only ever trades a late plan for the shifted one: a drone without one
        # to fall back to keeps its (late) answer, or it might never get a plan under load.
        shifted_usable = memory.plan is not None and memory.plan_age <= self.max_shifted_steps
        result, spent, fault = guarded_solve(
            solver, guess, lam_w, lam_g, p, lbw, ubw,
            self.rti_cold_steps if cold else self.rti_steps,
            deadline_s if shifted_usable else float("inf"),
        )
        slacks = problem.slack_values(result.w).ravel() if fault is None else np.zeros(0)
        max_slack = float(np.max(slacks, initial=0.0)) if fault is None else float("nan")
        monitor = self._monitors[drone]
        if fault is None and not monitor.judge(slacks):
            fault = "slack"
        accepted = fault is None
        fallback: Fallback
        if fault is None:
            memory.plan, memory.lam_w, memory.lam_g = result.w, result.lam_w, result.lam_g
            memory.plan_age, memory.rail = 0, rail
            self._team.publish(drone, memory.plan, problem)
            action = result.w[problem.input_index[0, columns]]
            fallback = "none"
        else:
            memory.reasons[fault] += 1
            if memory.plan is not None and memory.plan_age <= self.max_shifted_steps:
                action = memory.plan[problem.input_index[0, columns]]
                fallback = "shifted"
            else:
                memory.plan = None
                self._team.publish(drone, None, problem)
                # (The level hover where a non-finite observation makes the brake non-finite.)
                action, _ = finite_action(brake_action(x0[3:5], float(x0[YAW]), self.params))
                action = np.append(action, np.zeros(len(columns) - INPUT_DIM))  # zoom held
                fallback = "hover"
        memory.counts[fallback] += 1
        alarm = monitor.update(accepted, slacks)
        stats = PolicyStats(
            spent.wall_s, result.status, max_slack, fallback, result.iterations, bool(alarm),
            fault or "", spent.cpu_s,
        )
        return np.clip(action, -1.0, 1.0), stats

    def _obstacle_rows(
        self, memory: DroneMemory, problem: MPCCProblem, x0: np.ndarray,
        subjects: np.ndarray, fields: dict[str, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This step's keep-out and occluder slot rows and sight fractions (N+1, S, K): the
        obstacles nearest to the latest plan's positions (the measured position throughout
        without a plan) and to its sight segments to the predicted subjects, whose fractions
        are taken at that plan (the point the RTI linearises about)."""
        slots = self._slots
        n = self.horizon
        if slots.n_obstacles == 0 and slots.n_occluders == 0:
            empty = np.zeros((0, OBSTACLE_SIZE))
            return empty, empty, np.zeros((n + 1, 0, self.n_subjects))
        if memory.plan is None:
            positions = np.tile(x0[PX : PZ + 1], (n + 1, 1))
        else:
            positions = memory.plan[problem.state_index[:, PX : PZ + 1]]
        times = np.arange(n + 1) * self.dt_s
        predicted = subjects[None, :, 0:3] + times[:, None, None] * subjects[None, :, 3:6]
        sampled = [0, n // 2, n]
        occluders = slots.occluders(
            positions[sampled], predicted[sampled], fields["framing"][:, 3]
        )
        sight = sight_fraction_values(positions, predicted, occluders)
        return slots.keep_out(positions), occluders, sight
