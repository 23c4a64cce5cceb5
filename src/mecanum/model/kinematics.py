"""Kinematic model of a 4-mecanum-wheeled robot (the *robot* block of the paper's Fig. 3).

Conventions (see ``docs/architecture.md``): SI units, world frame (O, x, y), body frame x forward,
y left, θ counter-clockwise. Wheels are ordered 1 front-left, 2 front-right, 3 rear-left,
4 rear-right, as in the paper's eq. (4). A pose is ``(x, y, θ)`` in (m, m, rad); a body twist is
``(ẋ_R, ẏ_R, θ̇)`` in (m/s, m/s, rad/s); wheel speeds are in rad/s.

Every function accepts arrays with arbitrary leading (batch) dimensions: a pose array has shape
``(..., 3)``, a wheel-speed array ``(..., 4)``, an angle array ``(...)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "PLANNING_HEADROOM",
    "MecanumGeometry",
    "ActuationModel",
    "wrap_angle",
    "rotation",
    "body_jacobian",
    "body_jacobian_pinv",
    "body_twist",
    "world_twist",
    "B",
    "B_pinv",
    "inverse_kinematics",
    "body_to_world",
    "world_to_body",
    "max_abs_wheel_speed",
    "wheel_limit_scale",
    "max_path_speed",
    "se2_exp_step",
]

Array = NDArray[np.float64]


#: The fraction of the wheel-speed limit a plan may use, by default: all of it (the robot's ``planning_headroom``).
PLANNING_HEADROOM = 1.0


@dataclass(frozen=True, slots=True)
class MecanumGeometry:
    """Geometry of the chassis.

    Parameters
    ----------
    wheel_radius : float
        Wheel radius R_w (m), > 0.
    lx : float
        Half the distance between the left and right wheels (m), > 0 (the paper's l_x).
    ly : float
        Half the distance between the front and rear wheels (m), > 0 (the paper's l_y).
    max_wheel_speed : float or None
        Wheel angular-speed limit ω_max (rad/s), > 0, or ``None`` for no limit.
    planning_headroom : float
        Fraction of ω_max the planner may use, in (0, 1] (1: plan up to the limit; below 1 leaves the
        controller's feedback room before the limit scales its commands).
    """

    wheel_radius: float
    lx: float
    ly: float
    max_wheel_speed: float | None = None
    planning_headroom: float = PLANNING_HEADROOM

    def __post_init__(self) -> None:
        for name in ("wheel_radius", "lx", "ly"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
        w = self.max_wheel_speed
        if w is not None and not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0):
            raise ValueError(f"max_wheel_speed: must be a finite number > 0 or None, got {w!r}")
        h = self.planning_headroom
        if isinstance(h, bool) or not (isinstance(h, (int, float)) and 0.0 < h <= 1.0):
            raise ValueError(f"planning_headroom: must be a number in (0, 1], got {h!r}")

    @property
    def l(self) -> float:  # noqa: E743 - the paper's name
        """l = l_x + l_y (m)."""
        return self.lx + self.ly

    @property
    def footprint_radius(self) -> float:
        """Radius (m) of the disc about the centre that holds the four wheel contact points,
        √(l_x² + l_y²): the robot's footprint for contact with obstacles."""
        return math.hypot(self.lx, self.ly)


@dataclass(frozen=True, slots=True)
class ActuationModel:
    """How the simulated wheels differ from the commands (off by default: the paper's ideal wheels).

    Each sample the wheels turn at ``(1 − slip) u + wheel_speed_noise · n`` with n standard normal
    per wheel, so the controller and the filter face a plant they do not know exactly.

    Parameters
    ----------
    wheel_speed_noise : float
        Standard deviation of the wheel-speed error (rad/s per wheel per sample), ≥ 0.
    slip : float
        Fraction of the commanded wheel speed lost (1), in [0, 1).
    """

    wheel_speed_noise: float = 0.0
    slip: float = 0.0

    def __post_init__(self) -> None:
        w, sl = self.wheel_speed_noise, self.slip
        if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0):
            raise ValueError(f"wheel_speed_noise: must be a finite number >= 0, got {w!r}")
        if not (isinstance(sl, (int, float)) and math.isfinite(sl) and 0 <= sl < 1):
            raise ValueError(f"slip: must be a number in [0, 1), got {sl!r}")

    @property
    def ideal(self) -> bool:
        """True when the wheels do exactly what they are told."""
        return self.wheel_speed_noise == 0.0 and self.slip == 0.0


def wrap_angle(angle: ArrayLike) -> Array | float:
    """Wrap angles (rad) to the interval (−π, π]."""
    a = np.asarray(angle, dtype=float)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def rotation(theta: ArrayLike) -> Array:
    """R(θ) of eq. (2): the (..., 3, 3) rotation from body to world twist; θ in rad."""
    th = np.asarray(theta, dtype=float)
    c, s = np.cos(th), np.sin(th)
    out = np.zeros(th.shape + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def body_jacobian(geometry: MecanumGeometry) -> Array:
    """J, the (3, 4) map from wheel speeds (rad/s) to the body twist (m/s, m/s, rad/s).

    ``J = R_w/4 [[1, 1, 1, 1], [-1, 1, 1, -1], [-1/l, 1/l, -1/l, 1/l]]``, the body-frame model
    consistent with the paper's eq. (4) (its eq. (1) is garbled).
    """
    r, l = geometry.wheel_radius, geometry.l
    return (r / 4.0) * np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [-1.0, 1.0, 1.0, -1.0],
            [-1.0 / l, 1.0 / l, -1.0 / l, 1.0 / l],
        ]
    )


def body_jacobian_pinv(geometry: MecanumGeometry) -> Array:
    """J⁺, the (4, 3) closed-form pseudo-inverse of :func:`body_jacobian` (rad per m).

    The rows of J are orthogonal, so ``J⁺ = (1/R_w) [[1, -1, -l], [1, 1, l], [1, 1, -l], [1, -1, l]]``
    and ``J J⁺ = I`` exactly.
    """
    r, l = geometry.wheel_radius, geometry.l
    return (1.0 / r) * np.array(
        [
            [1.0, -1.0, -l],
            [1.0, 1.0, l],
            [1.0, 1.0, -l],
            [1.0, -1.0, l],
        ]
    )


def body_twist(geometry: MecanumGeometry, wheel_speeds: ArrayLike) -> Array:
    """Forward kinematics in the body frame: wheel speeds (..., 4) in rad/s → twist (..., 3)."""
    u = np.asarray(wheel_speeds, dtype=float)
    return u @ body_jacobian(geometry).T


def body_to_world(theta: ArrayLike, twist_body: ArrayLike) -> Array:
    """Rotate body twists (..., 3) to the world frame at heading θ (rad): ``R(θ) ξ``."""
    th = np.asarray(theta, dtype=float)
    xi = np.asarray(twist_body, dtype=float)
    c, s = np.cos(th), np.sin(th)
    out = np.empty(np.broadcast_shapes(th.shape + (3,), xi.shape))
    out[..., 0] = c * xi[..., 0] - s * xi[..., 1]
    out[..., 1] = s * xi[..., 0] + c * xi[..., 1]
    out[..., 2] = xi[..., 2]
    return out


def world_to_body(theta: ArrayLike, twist_world: ArrayLike) -> Array:
    """Rotate world twists (..., 3) into the body frame at heading θ (rad): ``R(θ)ᵀ Ẋ``."""
    return body_to_world(-np.asarray(theta, dtype=float), twist_world)


def world_twist(geometry: MecanumGeometry, theta: ArrayLike, wheel_speeds: ArrayLike) -> Array:
    """Forward kinematics in the world frame, ``Ẋ = B(θ) u``: (m/s, m/s, rad/s), shape (..., 3)."""
    return body_to_world(theta, body_twist(geometry, wheel_speeds))


def B(geometry: MecanumGeometry, theta: ArrayLike) -> Array:
    """B(θ) = R(θ) J of eq. (4), shape (..., 3, 4); θ in rad."""
    return rotation(theta) @ body_jacobian(geometry)


def B_pinv(geometry: MecanumGeometry, theta: ArrayLike) -> Array:
    """Closed-form pseudo-inverse B⁺(θ) = J⁺ R(θ)ᵀ, shape (..., 4, 3); ``B B⁺ = I``."""
    return body_jacobian_pinv(geometry) @ np.swapaxes(rotation(theta), -1, -2)


def inverse_kinematics(geometry: MecanumGeometry, theta: ArrayLike, twist_world: ArrayLike) -> Array:
    """Wheel speeds (rad/s, shape (..., 4)) that realise a world twist ``Ẋ`` at heading θ: ``B⁺(θ) Ẋ``."""
    return world_to_body(theta, twist_world) @ body_jacobian_pinv(geometry).T


def max_abs_wheel_speed(geometry: MecanumGeometry, twist_body: ArrayLike) -> Array:
    """Largest |ω_i| (rad/s) needed for a body twist: ``(|ẋ_R| + |ẏ_R| + l|θ̇|) / R_w``, shape (...)."""
    xi = np.asarray(twist_body, dtype=float)
    return (np.abs(xi[..., 0]) + np.abs(xi[..., 1]) + geometry.l * np.abs(xi[..., 2])) / geometry.wheel_radius


def wheel_limit_scale(geometry: MecanumGeometry, twist_body: ArrayLike) -> Array:
    """Factor in (0, 1] that brings a body twist within the wheel-speed limit, direction kept.

    Returns ones when the geometry has no ``max_wheel_speed``. Shape (...).
    """
    peak = max_abs_wheel_speed(geometry, twist_body)
    if geometry.max_wheel_speed is None:
        return np.ones_like(peak)
    wmax = geometry.max_wheel_speed
    return np.where(peak > wmax, wmax / np.where(peak > wmax, peak, 1.0), 1.0)


def max_path_speed(
    geometry: MecanumGeometry, direction: float, heading_start: float, heading_end: float, distance: float
) -> float:
    """Largest path speed (m/s) a straight move can hold within the wheel-speed limit.

    The move goes ``distance`` (m, > 0) in world ``direction`` φ (rad) while the heading turns
    linearly with progress from ``heading_start`` to ``heading_end`` (rad, unwrapped). In the body
    frame the travel direction is β = φ − θ and the rotation rate is θ̇ = k ṡ with k = Δθ/D, so the
    limit |ẋ_R| + |ẏ_R| + l|θ̇| ≤ R_w ω_max gives ``ṡ ≤ R_w ω_max / (max_β(|cos β| + |sin β|) + l|k|)``:
    along an axis 1, on a 45° diagonal 1/√2 of it. ``inf`` without a wheel-speed limit.
    """
    if geometry.max_wheel_speed is None:
        return math.inf
    b0, b1 = sorted((direction - heading_start, direction - heading_end))
    g = max(abs(math.cos(b)) + abs(math.sin(b)) for b in (b0, b1))
    first = math.ceil((b0 - math.pi / 4) / (math.pi / 2))  # a diagonal π/4 + nπ/2 inside [b0, b1]?
    if math.pi / 4 + first * math.pi / 2 <= b1:
        g = math.sqrt(2.0)
    k = abs(heading_end - heading_start) / distance
    return geometry.wheel_radius * geometry.max_wheel_speed / (g + geometry.l * k)


def se2_exp_step(pose: ArrayLike, twist_body: ArrayLike, dt: float) -> Array:
    """Exact pose after holding a constant body twist for ``dt`` seconds (closed-form SE(2) exponential).

    The compiled step of the simulator (:func:`mecanum.kernel.loop.se2_step`), for arrays.

    Parameters
    ----------
    pose : array_like, shape (..., 3)
        Start pose (m, m, rad).
    twist_body : array_like, shape (..., 3)
        Body twist (m/s, m/s, rad/s), constant over the step.
    dt : float
        Step length (s).

    Returns
    -------
    ndarray, shape (..., 3)
        End pose, θ wrapped to (−π, π].
    """
    from mecanum.kernel.loop import se2_steps  # numba is loaded on first use, not on import

    p, xi = np.broadcast_arrays(np.asarray(pose, dtype=float), np.asarray(twist_body, dtype=float))
    out = np.empty(p.shape)
    se2_steps(np.ascontiguousarray(p.reshape(-1, 3)), np.ascontiguousarray(xi.reshape(-1, 3)), float(dt), out.reshape(-1, 3))
    return out
