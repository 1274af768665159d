"""Every cost term of the paper (docs/math.md), written once for the env's reward and the MPCC.

Each formula is a `dual` function: called with CasADi symbols it builds the expression the
solver minimises; called with numpy arrays it evaluates the same expression numerically (the
env's reward). Frames: world ENU positions (m); R_c rotates world vectors into the camera's
optical frame (`cinema_env.camera`). The input cost is on the normalised action a in [-1, 1]^6
(`cinema_env.model.action_to_input` maps it to physical units), which makes R unit-free.

Run-time quantities (framing targets, weights, beta) are numeric inputs, not constants, so a
solver built once takes new values without a rebuild: weights travel as `CostWeights.vector()`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal

import casadi as ca
import numpy as np

from cinema_env.camera import (
    Intrinsics,
    camera_rotation,
    camera_rotation_from_angles,
    cone_slope,
    viewing_direction,
)
from cinema_env.model import (
    DEFAULT_PARAMS,
    GIMBAL_PITCH,
    GIMBAL_YAW,
    PX,
    PZ,
    YAW,
    QuadrotorParams,
)
from cinema_env.rails import lag_contour_errors, lag_contour_vector
from cinema_env.scene import FramingTarget
from cinema_env.symbolic import dual
from cinema_env.visibility import image_visibility_residual

TARGET_SIZE = 5
"""A framing target as numbers: [u (px), v (px), distance (m), image weight, distance weight]."""
OTHER_ROWS = 7
"""Another drone as numbers: [position (3, world m), camera yaw (rad, body + gimbal yaw),
camera pitch (rad, positive down), cooperative factor (0..1: how much this drone pays for
standing in that drone's image), zoom factor of its camera (1: widest, `cinema_env.zoom`)]."""
VisibilityForm = Literal["image", "paper"]
VISIBILITY_FORMS: tuple[VisibilityForm, ...] = ("image", "paper")


@dataclass(frozen=True)
class CostWeights:
    """Weights of eq. 7-8 (dimensionless unless stated), with the defaults the project tunes.

    `image_*` weights Q_m on the unit-ray error (a 0.1 rad framing error costs about 1 at the
    defaults); `distance_per_m2` is Q_sigma; `lag_per_m2`/`contour_per_m2` the rail's Q;
    `input_*` the diagonal of R on the normalised action; `theta_dot_per_m2_s2` a small
    penalty on rail speed (m/s) that keeps theta's input well-posed.
    """

    a_image: float = 1.0
    a_distance: float = 1.0
    a_rail: float = 1.0
    image_x: float = 100.0
    image_y: float = 100.0
    image_z: float = 100.0
    distance_per_m2: float = 2.0
    lag_per_m2: float = 2.0
    contour_per_m2: float = 10.0
    visibility_per_m2: float = 2.0
    """Q_v of the paper's eq. 10 (used when `visibility_paper` is 1). d_surf grows with depth
    (the cone widens), so a drone far inside the view costs Q_v (0.8 depth)^2."""
    visibility_image: float = 500.0
    """Q on the squared image intrusion h of `cinema_env.visibility` (dimensionless, ~ rad):
    another drone 0.1 rad inside the image costs 5, as much as a 0.22 rad framing error."""
    visibility_paper: float = 0.0
    """Which visibility cost: 0 the image-rectangle form, cooperative (the default), 1 the
    paper's eq. 10 cone (viewer only); values between blend the two."""
    input_vz: float = 0.2
    input_roll: float = 0.2
    input_pitch: float = 0.2
    input_yaw_rate: float = 0.1
    input_gimbal_pitch_rate: float = 0.05
    input_gimbal_yaw_rate: float = 0.05
    input_zoom_rate: float = 0.05
    """R on the normalised zoom rate, the seventh action entry of a zooming drone."""
    theta_dot_per_m2_s2: float = 0.05
    terminal: float = 5.0
    """a_N: weight of the terminal cost J_N."""
    slack_l1: float = 1.0e4
    """lambda on the L1 norm of the ellipsoid slacks (stage-separable exact penalty)."""
    slack_l2: float = 1.0e3
    """Quadratic slack penalty added to the L1 term for a strictly convex slack subproblem."""
    collision_penalty: float = 1.0e4
    """P: reward penalty (env only) of a drone on the step it collides or leaves the flight
    volume, on top of `step_cost_bound` times the steps the take loses."""
    step_cost_bound: float = 1.0e3
    """B: the reward's per-step cost bound (env only). Every drone's reward is minus its step
    cost clipped at B, and on a step that ends the take early (any drone collides or leaves
    the flight volume) every drone also pays B for each control step left in the take: the
    rest of a take can never cost more than that, so ending it early never pays. Step costs
    measured on the library shots stay below 600 even for random actions (a hovering drone
    whose subject walks off: about 330), so the clip does not bind in practice."""
    occlusion_per_m2: float = 10.0
    """Q_o of `cinema_env.occlusion.occlusion_cost`: a sight line through the middle of a
    0.3 m pillar costs 2.5 (m^2 Q_o). 40 trapped drones behind a pillar's shadow edge (a
    barrier the plan would not cross within its horizon: 0.64 of frames unoccluded in a
    pillar_gallery seed); 10 crosses shadows quickly."""

    def with_visibility(self, form: str | None) -> CostWeights:
        """A copy that selects the visibility cost `form` ("image" or "paper"; None: self)."""
        if form is None:
            return self
        if form not in VISIBILITY_FORMS:
            raise ValueError(f"visibility must be one of {VISIBILITY_FORMS}, got {form!r}")
        return self.replace(visibility_paper=float(form == "paper"))

    def without_visibility(self) -> CostWeights:
        """A copy with both visibility weights at 0 (the drones ignore each other's views)."""
        return self.replace(visibility_per_m2=0.0, visibility_image=0.0)

    def vector(self) -> np.ndarray:
        """The weights as numbers in field order (WEIGHT_SIZE,), the solver's parameter."""
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=float)

    def replace(self, **changes: float) -> CostWeights:
        """A copy with some weights changed; unknown names raise ValueError."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown cost weight(s): {sorted(unknown)}")
        return CostWeights(**{**{f.name: getattr(self, f.name) for f in fields(self)}, **changes})


WEIGHT_NAMES = tuple(f.name for f in fields(CostWeights))
WEIGHT_SIZE = len(WEIGHT_NAMES)
DEFAULT_WEIGHTS = CostWeights()


def _w(weights: ca.SX, name: str) -> ca.SX:
    return weights[WEIGHT_NAMES.index(name)]


@dataclass(frozen=True)
class Ellipsoid:
    """Collision ellipsoid of eq. 3: horizontal and vertical semi-axes (m)."""

    horizontal_m: float
    vertical_m: float


SUBJECT_ELLIPSOID = Ellipsoid(horizontal_m=1.0, vertical_m=1.4)
"""Keep-out around a walking person (centre at the body's mid-height)."""
DRONE_ELLIPSOID = Ellipsoid(horizontal_m=0.9, vertical_m=0.6)
"""Keep-out between two drones (downwash makes the vertical axis count)."""


def other_row(x: ca.SX, cooperative: ca.SX | float = 1.0, zoom: ca.SX | float = 1.0) -> ca.SX:
    """Another drone's column (OTHER_ROWS,) from its state x (10,), cooperative factor and
    zoom factor."""
    return ca.vertcat(
        x[PX : PZ + 1], x[YAW] + x[GIMBAL_YAW], x[GIMBAL_PITCH], cooperative, zoom
    )


def targets_array(framing: tuple[FramingTarget, ...], n_subjects: int) -> np.ndarray:
    """Framing targets as a (TARGET_SIZE, n_subjects) array; unframed subjects get weight 0."""
    array = np.zeros((TARGET_SIZE, n_subjects))
    array[2, :] = 1.0
    for target in framing:
        if not 0 <= target.subject < n_subjects:
            raise ValueError(f"framing target subject {target.subject} not in [0, {n_subjects})")
        array[:, target.subject] = [
            target.pixel[0], target.pixel[1], target.distance_m,
            target.image_weight, target.distance_weight,
        ]
    return array


def image_ray_error(
    rotation: ca.SX, camera_position: ca.SX, subject: ca.SX, pixel: ca.SX,
    intrinsics: Intrinsics,
) -> ca.SX:
    """eps_m (3,) of eq. 1: unit ray to the subject minus the unit desired ray (camera frame).

    `rotation` R_c (3,3), positions (3,) world, `pixel` (2,) the desired (u, v).
    """
    m_d = ca.vertcat(
        (pixel[0] - intrinsics.cx) / intrinsics.fx, (pixel[1] - intrinsics.cy) / intrinsics.fy, 1
    )
    ray = rotation @ (subject - camera_position)
    return ray / ca.norm_2(ray) - m_d / ca.norm_2(m_d)


@dual
def image_position_cost(
    rotation: ca.SX, camera_position: ca.SX, subject: ca.SX, pixel: ca.SX, q_m: ca.SX,
    intrinsics: Intrinsics,
) -> ca.SX:
    """c_i of eq. 1: eps_m^T Q_m eps_m with `q_m` (3,) the diagonal of Q_m."""
    eps = image_ray_error(rotation, camera_position, subject, pixel, intrinsics)
    return ca.sum1(q_m * eps**2)


def distance_error(camera_position: ca.SX, subject: ca.SX, distance_m: ca.SX) -> ca.SX:
    """||p_s - p_c|| - sigma_d (m), the residual of eq. 2."""
    return ca.norm_2(subject - camera_position) - distance_m


@dual
def distance_cost(
    camera_position: ca.SX, subject: ca.SX, distance_m: ca.SX, q_sigma: ca.SX
) -> ca.SX:
    """c_d of eq. 2: Q_sigma (||p_s - p_c|| - sigma_d)^2."""
    return q_sigma * distance_error(camera_position, subject, distance_m) ** 2


@dual
def ellipsoid_value(position: ca.SX, center: ca.SX, ellipsoid: Ellipsoid) -> ca.SX:
    """(p - p_o)^T E (p - p_o) of eq. 3/9; the constraint is value >= 1 - slack."""
    d = position - center
    return (d[0] ** 2 + d[1] ** 2) / ellipsoid.horizontal_m**2 + d[2] ** 2 / ellipsoid.vertical_m**2


@dual
def rail_cost(
    rail_point: ca.SX, rail_tangent: ca.SX, position: ca.SX, theta_dot: ca.SX,
    lag_weight: ca.SX, contour_weight: ca.SX, beta: ca.SX,
) -> ca.SX:
    """c_p of eq. 6: [e_l, e_c] Q [e_l, e_c]^T - beta theta_dot, with diagonal Q."""
    lag, contour = lag_contour_errors(rail_point, rail_tangent, position)
    return lag_weight * lag**2 + contour_weight * contour**2 - beta * theta_dot


def visibility_surface_distance(
    rotation: ca.SX, camera_position: ca.SX, other_position: ca.SX, intrinsics: Intrinsics,
    other_radius_m: float,
) -> ca.SX:
    """d_surf of eq. 10 (m) while drone j is inside the view cone (in front), else 0.

    r_view = R_c^T e_z; depth c = r_ij . r_view; d_surf = |r_ij - c r_view| - c slope - r_j.
    """
    r_view = viewing_direction(rotation)
    r_ij = other_position - camera_position
    depth = ca.dot(r_ij, r_view)
    d_surf = ca.norm_2(r_ij - depth * r_view) - depth * cone_slope(intrinsics) - other_radius_m
    return ca.if_else(ca.logic_and(d_surf < 0, depth > 0), d_surf, 0)


@dual
def visibility_cost(
    rotation: ca.SX, camera_position: ca.SX, other_position: ca.SX, q_v: ca.SX,
    intrinsics: Intrinsics, other_radius_m: float,
) -> ca.SX:
    """c_v of eq. 10 (Appendix D): Q_v d_surf^2 when drone j is inside the view cone, else 0."""
    d_surf = visibility_surface_distance(
        rotation, camera_position, other_position, intrinsics, other_radius_m
    )
    return q_v * d_surf**2


def visibility_terms(
    rotation: ca.SX, position: ca.SX, others: ca.SX, weights: ca.SX, intrinsics: Intrinsics,
    params: QuadrotorParams = DEFAULT_PARAMS,
) -> list[tuple[ca.SX, ca.SX]]:
    """The visibility cost of one drone as (weight, residual) pairs: the stage's visibility
    term is the sum of weight * residual^2 (Gauss-Newton's residuals sqrt(weight) residual).

    `rotation` R_c (3,3) and `position` (3,) of this drone; `others` (OTHER_ROWS, J). Per
    other drone j, with sel = `visibility_paper`: (sel Q_v, d_surf) of eq. 10 (j inside this
    drone's cone); ((1 - sel) Q, h(this camera, j)) (j in this drone's image);
    ((1 - sel) Q c_j, h(j's camera, this drone)) (this drone in j's image, c_j the cooperative
    factor), with h from `cinema_env.visibility.image_visibility_residual`. `intrinsics` are
    this drone's live ones; drone j's camera is the same one at j's zoom factor.
    """
    select = _w(weights, "visibility_paper")
    paper = select * _w(weights, "visibility_per_m2")
    image = (1 - select) * _w(weights, "visibility_image")
    radius = params.bounding_radius_m
    terms = []
    for j in range(others.shape[1]):
        other = others[0:3, j]
        other_rotation = camera_rotation_from_angles(others[3, j], others[4, j])
        other_camera = intrinsics.at_zoom(others[6, j])
        terms += [
            (paper, visibility_surface_distance(rotation, position, other, intrinsics, radius)),
            (image, image_visibility_residual(rotation, position, other, intrinsics, radius)),
            (image * others[5, j],
             image_visibility_residual(other_rotation, other, position, other_camera, radius)),
        ]
    return terms


@dual
def input_cost(action: ca.SX, r_diag: ca.SX) -> ca.SX:
    """u^T R u on the normalised action (6,) with R = diag(r_diag)."""
    return ca.sum1(r_diag * action**2)


@dual
def stage_cost_terms(
    x: ca.SX, action: ca.SX, theta_dot: ca.SX, subjects: ca.SX, targets: ca.SX,
    rail_point: ca.SX, rail_tangent: ca.SX, others: ca.SX, weights: ca.SX, beta: ca.SX,
    intrinsics: Intrinsics, params: QuadrotorParams = DEFAULT_PARAMS,
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """The terms of J_k + u^T R u (eq. 7-8) for one drone at one stage.

    x (10,) drone state; action (6,) normalised, or (7,) with a zooming drone's zoom rate;
    `intrinsics` the camera's live ones (`Intrinsics.at_zoom`); theta_dot (m/s) rail speed;
    subjects (3, K) predicted positions; targets (TARGET_SIZE, K) from `targets_array`;
    rail_point and rail_tangent (3,) = s(theta), s'(theta); others (OTHER_ROWS, J) the other
    drones; weights (WEIGHT_SIZE,) from `CostWeights.vector()`; beta the progress weight.
    Returns (image, distance, rail, visibility, input, total) where image, distance and rail
    already carry a_i, a_d, a_p and total = their sum plus visibility and input.
    """
    rotation = camera_rotation(x)
    position = x[PX : PZ + 1]
    q_m = ca.vertcat(_w(weights, "image_x"), _w(weights, "image_y"), _w(weights, "image_z"))
    image: Any = 0  # (then an SX or MX expression, as the arguments)
    distance: Any = 0
    for k in range(subjects.shape[1]):
        subject = subjects[:, k]
        image += targets[3, k] * image_position_cost(
            rotation, position, subject, targets[0:2, k], q_m, intrinsics
        )
        distance += targets[4, k] * distance_cost(
            position, subject, targets[2, k], _w(weights, "distance_per_m2")
        )
    image = _w(weights, "a_image") * image
    distance = _w(weights, "a_distance") * distance
    rail = _w(weights, "a_rail") * rail_cost(
        rail_point, rail_tangent, position, theta_dot,
        _w(weights, "lag_per_m2"), _w(weights, "contour_per_m2"), beta,
    )
    visibility: Any = 0
    for weight, residual in visibility_terms(
        rotation, position, others, weights, intrinsics, params
    ):
        visibility += weight * residual**2
    theta_dot_weight = _w(weights, "theta_dot_per_m2_s2")
    effort = (input_cost(action, _input_weights(weights, action.shape[0]))
              + theta_dot_weight * theta_dot**2)
    total = image + distance + rail + visibility + effort
    return image, distance, rail, visibility, effort, total


def cost_terms_dict(
    image: float, distance: float, rail: float, visibility: float, effort: float, total: float
) -> dict[str, float]:
    """The terms `stage_cost_terms` returns, keyed by name."""
    return {"image": image, "distance": distance, "rail": rail, "visibility": visibility,
            "input": effort, "total": total}


COST_TERM_NAMES = tuple(cost_terms_dict(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
"""The names of `stage_cost_terms`' terms, in its order."""


def _input_weights(weights: ca.SX, size: int) -> ca.SX:
    """The first `size` input weights (the six of every drone, then the zoom rate's)."""
    names = [i for i, n in enumerate(WEIGHT_NAMES) if n.startswith("input_")]
    return ca.vertcat(*[weights[i] for i in names[:size]])


def stage_residuals(
    x: ca.SX, action: ca.SX, theta_dot: ca.SX, subjects: ca.SX, targets: ca.SX,
    rail_point: ca.SX, rail_tangent: ca.SX, others: ca.SX, weights: ca.SX, beta: ca.SX,
    intrinsics: Intrinsics, params: QuadrotorParams = DEFAULT_PARAMS,
) -> tuple[ca.SX, ca.SX]:
    """(r, l) with ||r||^2 + l = the total of `stage_cost_terms` (same arguments).

    The sum-of-squares form Gauss-Newton needs: r stacks sqrt(weight) times the image ray
    errors (3 per subject), the distance errors, the lag error, the contour vector (3,), the
    visibility surface distances, the action and theta_dot, all from the same building blocks
    as the cost terms; l = -a_p beta theta_dot is the linear progress term.
    """
    rotation = camera_rotation(x)
    position = x[PX : PZ + 1]
    q_m = ca.vertcat(_w(weights, "image_x"), _w(weights, "image_y"), _w(weights, "image_z"))
    a_image, a_distance = _w(weights, "a_image"), _w(weights, "a_distance")
    a_rail = _w(weights, "a_rail")
    residuals = []
    for k in range(subjects.shape[1]):
        subject = subjects[:, k]
        eps = image_ray_error(rotation, position, subject, targets[0:2, k], intrinsics)
        residuals.append(ca.sqrt(a_image * targets[3, k] * q_m) * eps)
        residuals.append(
            ca.sqrt(a_distance * targets[4, k] * _w(weights, "distance_per_m2"))
            * distance_error(position, subject, targets[2, k])
        )
    lag, contour_vector = lag_contour_vector(rail_point, rail_tangent, position)
    residuals.append(ca.sqrt(a_rail * _w(weights, "lag_per_m2")) * lag)
    residuals.append(ca.sqrt(a_rail * _w(weights, "contour_per_m2")) * contour_vector)
    residuals += [
        ca.sqrt(weight) * residual
        for weight, residual in visibility_terms(
            rotation, position, others, weights, intrinsics, params)
    ]
    residuals.append(ca.sqrt(_input_weights(weights, action.shape[0])) * action)
    residuals.append(ca.sqrt(_w(weights, "theta_dot_per_m2_s2")) * theta_dot)
    return ca.vertcat(*residuals), -a_rail * beta * theta_dot
