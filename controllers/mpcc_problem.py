"""The MPCC optimal control problem of eq. 8 for one drone, built once per configuration.

Every run-time quantity is a parameter, so a live rail, framing, beta or weight change, new
subject estimates and other drones' new plans reach a built solver as numbers (no rebuild).

Augmented state ``z`` (nz,) = ``[x (10,), theta (m)]``, and for a drone whose shot zooms its
camera's zoom factor last (`cinema_env.zoom`: ``[x, theta, zoom]``); augmented input ``v``
(nv,) = ``[a (6,) normalised action, theta_dot (m/s), zoom rate (normalised, zooming drones
only), zeta (one slack, when there is an ellipsoid)]``. A zooming drone's stage costs use the
camera at the planned zoom (`Intrinsics.at_zoom`), its zoom follows `cinema_env.zoom.zoom_rate`
(the env's rate limit) and stays in the shot's zoom range (a state bound).
Decision variables are ordered ``w = [z0 v0 z1 v1 ... z_{N-1} v_{N-1} zN]`` and constraints
``[gap0, path0, gap1, path1, ..., gap_{N-1}, path_{N-1}]`` (the order that fatrop's structure
detection and hpipm need), where ``path0`` starts with ``z0 - z0_param = 0``.

The ellipsoid constraints of stage k are written on the predicted next state
``z_{k+1} = F(z_k, v_k)`` with the slacks of stage k, so every future state 1..N is protected,
the terminal stage needs no inputs (hpipm allows none there) and no slack sits uselessly on the
fixed initial state. When the control period is shorter than the planning step, stage 0 also
constrains the state one control period ahead (the only piece of a plan that is flown).

Slack norm (**choice**; the paper's eq. 8 writes lambda ||zeta||_inf): each stage has one slack
zeta_k shared by all its ellipsoid rows (every subject and every other drone), so zeta_k is the
stage's largest violation: the infinity norm over the ellipsoids of a stage. Over the stages
the penalty is ``slack_l1 sum_k zeta_k + slack_l2 sum_k zeta_k^2``, an exact L1 penalty plus a
small quadratic term. It is stage-separable (one infinity norm over the whole horizon couples
all stages through one extra variable and breaks the block structure that fatrop and hpipm
exploit), and one slack instead of one per ellipsoid keeps the QP's input dimension at 8 for
any number of drones, which is what the structured solvers' cost grows with.

The parameter vector's layout is `controllers.mpcc_parameters.ParameterLayout`. The objective
calls `cinema_env.costs.stage_cost_terms`, the function the env's reward uses:
stage cost ``J_k + u_k^T R u_k`` for k < N and terminal cost ``a_N J_N`` (zero action and rail
speed). For Gauss-Newton, `cinema_env.costs.stage_residuals` gives the same cost as a sum of
squares plus a linear part (``-a_p beta theta_dot``), built from the same blocks; tests check
that both agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from cinema_env.camera import (
    BEBOP2_INTRINSICS,
    Intrinsics,
)
from cinema_env.costs import (
    DRONE_ELLIPSOID,
    SUBJECT_ELLIPSOID,
    WEIGHT_NAMES,
    ellipsoid_value,
    stage_cost_terms,
    stage_residuals,
)
from cinema_env.model import (
    DEFAULT_PARAMS,
    INPUT_DIM,
    PX,
    PZ,
    STATE_DIM,
    QuadrotorParams,
    action_to_input,
    discrete_step,
)
from cinema_env.occlusion import occlusion_residuals
from cinema_env.rails import local_rail
from cinema_env.symbolic import dual
from cinema_env.zoom import ZoomSpec, zoom_rate
from controllers.mpcc_obstacles import keep_out_rows
from controllers.mpcc_parameters import ParameterLayout

THETA = STATE_DIM
"""Index of theta (m along the rail) in the augmented state."""
NZ = STATE_DIM + 1
"""Augmented state size of a fixed lens; a zooming drone's zoom factor is at ZOOM = NZ."""
ZOOM = NZ
THETA_DOT = INPUT_DIM
"""Index of theta_dot (m/s) in the augmented input; the zoom rate and the slacks follow it."""
N_CONTROLS = INPUT_DIM + 1
"""Inputs before a fixed lens's slacks; a zooming drone's zoom rate is at ZOOM_RATE."""
ZOOM_RATE = N_CONTROLS


@dataclass(frozen=True)
class ProblemConfig:
    """What fixes the problem's structure: sizes, the planning step and the model constants."""

    n_subjects: int
    n_others: int
    horizon: int = 20
    dt_s: float = 0.1
    """Planning step Ts (s), integrated with RK4 (docs/math.md)."""
    control_period_s: float | None = None
    """The period at which the plan's first input is actually applied (s), when shorter than
    dt_s: the state reached after it gets the ellipsoid constraints too (with stage 0's
    slacks), since only that piece of each plan is ever flown and stage 1 alone lets the
    executed path cut the ellipsoid between planning stages. None: equal to dt_s."""
    intrinsics: Intrinsics = BEBOP2_INTRINSICS
    params: QuadrotorParams = DEFAULT_PARAMS
    n_obstacles: int = 0
    """Static obstacle slots: keep-out rows per protected state (`controllers.mpcc_obstacles`)."""
    n_occluders: int = 0
    """Obstacle slots of the occlusion cost (`cinema_env.occlusion`)."""
    n_avoided: int | None = None
    """How many of the other drones (the first ones) get ellipsoid constraints: None all of
    them (Algorithm 2); priority planning gives drone i only the i drones it yields to. The
    cost terms cover every other drone either way."""
    zoom: ZoomSpec | None = None
    """The drone's zoom (`cinema_env.zoom`): a zoom state and rate input; None a fixed lens."""

    @property
    def nz(self) -> int:
        """Augmented state size: NZ, plus the zoom factor for a zooming drone."""
        return NZ + int(self.zoom is not None)

    @property
    def n_controls(self) -> int:
        """Inputs before the slacks: action, theta_dot and (zooming) the zoom rate."""
        return N_CONTROLS + int(self.zoom is not None)

    def action_columns(self) -> np.ndarray:
        """Where the env's action sits in v: the six of the model, then (zooming) the rate."""
        extra = [ZOOM_RATE] if self.zoom is not None else []
        return np.array([*range(INPUT_DIM), *extra])

    @property
    def n_avoided_others(self) -> int:
        """Other drones with ellipsoid constraints."""
        return self.n_others if self.n_avoided is None else min(self.n_avoided, self.n_others)

    @property
    def n_ellipsoids(self) -> int:
        """Ellipsoid rows per protected state: every subject, then every avoided drone."""
        return self.n_subjects + self.n_avoided_others

    @property
    def n_keep_out(self) -> int:
        """Keep-out rows per protected state: the ellipsoids, then the obstacle slots."""
        return self.n_ellipsoids + self.n_obstacles

    @property
    def n_slacks(self) -> int:
        """Slacks per stage: one shared by all keep-out rows of the stage (none without any)."""
        return min(1, self.n_keep_out)

    @property
    def nv(self) -> int:
        """Augmented input size: action, theta_dot, (zooming) zoom rate, the stage's slack."""
        return self.n_controls + self.n_slacks


@dual
def augmented_step(
    z: ca.SX, v: ca.SX, dt_s: float, params: QuadrotorParams, zoom: ZoomSpec | None = None
) -> ca.SX:
    """F(z, v): the model's RK4 step with the action mapped to physical units, theta, and
    (a zooming drone, `zoom` its spec) the zoom factor at `cinema_env.zoom.zoom_rate` (numpy
    arrays in, a numpy array out, as well as CasADi symbols)."""
    x_next = discrete_step(z[:STATE_DIM], action_to_input(v[:INPUT_DIM], params), dt_s, params)
    theta_next = z[THETA] + dt_s * v[THETA_DOT]
    if zoom is None:
        return ca.vertcat(x_next, theta_next)
    return ca.vertcat(x_next, theta_next, z[ZOOM] + dt_s * zoom_rate(v[ZOOM_RATE], zoom))


def _weight(weights: ca.SX, name: str) -> ca.SX:
    return weights[WEIGHT_NAMES.index(name)]


class MPCCProblem:
    """Symbolic eq. 8 for one configuration: variables, parameters, cost, constraints.

    `gap_sign` +1 writes the dynamics as ``z_{k+1} - F(z_k, v_k)`` (fatrop), -1 as
    ``F(z_k, v_k) - z_{k+1}`` (hpipm). Attributes (CasADi SX): ``w``, ``p``, ``f`` (objective),
    ``g`` (constraints), ``residuals`` and ``linear`` (``f = ||residuals||^2 + linear``).
    """

    def __init__(self, config: ProblemConfig, gap_sign: float = 1.0) -> None:
        self.config = config
        self.gap_sign = gap_sign
        self.layout = ParameterLayout(
            config.n_subjects, config.n_others, config.horizon, config.n_obstacles,
            config.n_occluders, config.zoom is not None,
        )
        n, nv, j_other, nz = config.horizon, config.nv, config.n_others, config.nz
        zoom = config.zoom
        self.state_index = np.array([np.arange(nz) + k * (nz + nv) for k in range(n + 1)])
        """(N+1, nz) positions of z_k in w."""
        self.input_index = np.array([np.arange(nv) + nz + k * (nz + nv) for k in range(n)])
        """(N, nv) positions of v_k in w."""
        self.n_w = (n + 1) * nz + n * nv
        self.w = ca.SX.sym("w", self.n_w)
        self.p = ca.SX.sym("p", self.layout.size)
        par = self.layout.unpack_symbols(self.p)
        weights, beta, targets = par["weights"], par["beta"], par["targets"]
        position, velocity = par["subjects"][0:3, :], par["subjects"][3:6, :]
        z = [self.w[self.state_index[k]] for k in range(n + 1)]
        v = [self.w[self.input_index[k]] for k in range(n)]
        slack_l1, slack_l2 = _weight(weights, "slack_l1"), _weight(weights, "slack_l2")
        first_fraction = (config.control_period_s or config.dt_s) / config.dt_s

        def stage_args(k: int, zk: ca.SX, action: ca.SX, theta_dot: ca.SX) -> tuple:
            rail_point, rail_tangent = local_rail(par["rail"], zk[THETA])
            columns = slice(k * j_other, (k + 1) * j_other)
            others = ca.vertcat(par["others"][:, columns], par["other_views"][:, columns])
            camera = config.intrinsics if zoom is None else config.intrinsics.at_zoom(zk[ZOOM])
            return (
                zk[:STATE_DIM], action, theta_dot, position + k * config.dt_s * velocity,
                targets, rail_point, rail_tangent, others, weights, beta,
                camera, config.params,
            )

        def occlusion(k: int, zk: ca.SX) -> ca.SX:
            k_subjects = config.n_subjects
            return occlusion_residuals(
                zk[PX : PZ + 1], position + k * config.dt_s * velocity, targets[3, :].T,
                par["occluders"], par["sight"][:, k * k_subjects : (k + 1) * k_subjects],
                _weight(weights, "occlusion_per_m2"),
                par["spread"][k] if config.n_occluders else 0.0,
            )

        cost, linear = ca.SX(0), ca.SX(0)
        residuals, constraints, equality = [], [], []
        action_columns = config.action_columns()
        for k in range(n):
            action = ca.vertcat(*[v[k][c] for c in action_columns])
            theta_dot, slacks = v[k][THETA_DOT], v[k][config.n_controls:]
            args = stage_args(k, z[k], action, theta_dot)
            occluded = occlusion(k, z[k])
            cost += stage_cost_terms(*args)[-1] + slack_l1 * ca.sum1(slacks)
            cost += slack_l2 * ca.sumsqr(slacks) + ca.sumsqr(occluded)
            r, lin = stage_residuals(*args)
            residuals += [r, ca.sqrt(slack_l2) * slacks, occluded]
            linear += lin + slack_l1 * ca.sum1(slacks)
            z_next = augmented_step(z[k], v[k], config.dt_s, config.params, zoom)
            constraints.append(gap_sign * (z[k + 1] - z_next))
            equality += [True] * nz
            if k == 0:
                constraints.append(z[0] - ca.vertcat(par["x0"], par["theta0"], par["zoom0"]))
                equality += [True] * nz
            protected = [(z_next, k + 1.0)]
            if k == 0 and first_fraction < 1.0:
                z_first = augmented_step(
                    z[0], v[0], first_fraction * config.dt_s, config.params, zoom
                )
                protected.insert(0, (z_first, first_fraction))
            for z_protected, stage in protected:
                constraints.append(self._ellipsoids(
                    z_protected, stage, position, velocity, par["others"], ca.sum1(slacks)
                ))
                constraints.append(keep_out_rows(
                    z_protected[PX : PZ + 1], par["obstacles"], ca.sum1(slacks),
                    config.params,
                ))
                equality += [False] * config.n_keep_out
        a_terminal = _weight(weights, "terminal")
        zero_action = ca.SX.zeros(len(action_columns))
        terminal_args = stage_args(n, z[n], zero_action, ca.SX(0))
        occluded = occlusion(n, z[n])
        cost += a_terminal * (stage_cost_terms(*terminal_args)[-1] + ca.sumsqr(occluded))
        residuals.append(ca.sqrt(a_terminal) * stage_residuals(*terminal_args)[0])
        residuals.append(ca.sqrt(a_terminal) * occluded)
        self.f = cost
        self.g = ca.vertcat(*constraints)
        self.residuals = ca.vertcat(*residuals)
        self.linear = linear
        self.equality = np.array(equality)
        self.lbg = np.zeros(self.g.shape[0])
        self.ubg = np.where(self.equality, 0.0, np.inf)
        n_first = 2 if first_fraction < 1.0 else 1
        self.ng_per_stage = (
            [nz + n_first * config.n_keep_out] + [config.n_keep_out] * (n - 1) + [0]
        )
        """Path constraints per stage 0..N (for the structured solvers)."""
        self.nu_per_stage = [nv] * n + [0]
        self._bound_templates: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}

    def _ellipsoids(
        self, z: ca.SX, stage: float, subjects: ca.SX, velocities: ca.SX, others: ca.SX,
        slack: ca.SX,
    ) -> ca.SX:
        """value - 1 + zeta >= 0 rows for every subject and avoided drone at a (fractional)
        stage, all with the stage's one slack zeta: subjects predicted at stage dt, other
        drones' plans interpolated linearly."""
        config = self.config
        j_other, p = config.n_others, z[PX : PZ + 1]
        rows = [
            ellipsoid_value(p, subjects[:, s] + stage * config.dt_s * velocities[:, s],
                            SUBJECT_ELLIPSOID) - 1 + slack
            for s in range(config.n_subjects)
        ]
        lower = int(np.floor(stage))
        frac = stage - lower
        for j in range(config.n_avoided_others):
            center = others[:, lower * j_other + j]
            if frac > 0:
                center = (1 - frac) * center + frac * others[:, (lower + 1) * j_other + j]
            rows.append(
                ellipsoid_value(p, center, DRONE_ELLIPSOID) - 1 + slack
            )
        return ca.vertcat(*rows)

    def bounds(self, x0: np.ndarray, rail: np.ndarray, rail_speed_m_s: tuple[float, float],
               zoom0: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds (lbw, ubw) on w: actions (and a zoom rate) in [-1, 1], theta_dot in
        `rail_speed_m_s`, slacks >= 0, theta_k in the rail window intersected with [0, L],
        a zooming drone's zoom in its range (widened to contain `zoom0`), and the model's
        state box on z_1..z_N widened to contain x0 (a slightly out-of-box measured state must
        not make the plan infeasible). z_0 is free: path0 fixes it.
        """
        template = self._bound_templates.get(rail_speed_m_s)
        if template is None:
            template = self._bound_templates[rail_speed_m_s] = self._bound_template(
                rail_speed_m_s
            )
        lbw, ubw = template[0].copy(), template[1].copy()
        params = self.config.params
        states = self.state_index[1:, :STATE_DIM]
        lbw[states] = np.minimum(params.state_lower, x0)
        ubw[states] = np.maximum(params.state_upper, x0)
        center, half, length = float(rail[0]), float(rail[1]), float(rail[2])
        thetas = self.state_index[1:, THETA]
        lbw[thetas], ubw[thetas] = max(0.0, center - half), min(length, center + half)
        zoom = self.config.zoom
        if zoom is not None:
            zooms = self.state_index[1:, ZOOM]
            lbw[zooms] = min(zoom.min_factor, zoom0)
            ubw[zooms] = max(zoom.max_factor, zoom0)
        return lbw, ubw

    def _bound_template(self, rail_speed_m_s: tuple[float, float]
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The bounds that depend on neither x0 nor the rail: inputs, slacks, free z_0."""
        n_zoom, n_slacks = self.config.n_controls - N_CONTROLS, self.config.n_slacks
        lbv = np.concatenate(
            [-np.ones(INPUT_DIM), [rail_speed_m_s[0]], -np.ones(n_zoom), np.zeros(n_slacks)]
        )
        ubv = np.concatenate(
            [np.ones(INPUT_DIM), [rail_speed_m_s[1]], np.ones(n_zoom), np.full(n_slacks, np.inf)]
        )
        lbw, ubw = np.full(self.n_w, -np.inf), np.full(self.n_w, np.inf)
        lbw[self.input_index], ubw[self.input_index] = lbv, ubv
        return lbw, ubw

    def slack_values(self, w: np.ndarray) -> np.ndarray:
        """(N, 1) stage slacks of a solution w ((N, 0) without ellipsoids)."""
        return w[self.input_index[:, self.config.n_controls:]]
