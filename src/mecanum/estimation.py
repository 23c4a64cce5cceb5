"""State estimation: an extended Kalman filter between the sensors and the controller.

The paper feeds the raw measurement ``Y = X + e`` to the controller. With ``estimator = "kalman"``
the controller uses instead the estimate of an EKF on the state ``(x, y, θ, κ)``:

* **predict** with the commanded wheel speeds u held over the sample: the pose moves by the exact
  SE(2) step of the body twist ``κ J u`` (κ, the wheels' efficiency, is 1 without slip), the
  covariance by ``P ← F P Fᵀ + Q`` with the first-order Jacobian F (the θ column carries the
  rotation of the displacement, the κ column the displacement per unit efficiency);
* **update** with the measured pose (H = [I₃ 0], R = W), the angle innovation wrapped.

The controller then tracks the estimated pose and divides its wheel speeds by the estimated
efficiency κ̂, so that the wheels deliver the twist it asks for.

Q models wheel-speed noise of standard deviation ``wheel_speed_std`` (rad/s) per wheel — the body
twist noise is then ``(σ R_w / 2)²`` on x and y and ``(σ R_w / (2 l))²`` on θ — and a random walk of
κ of ``slip_walk`` per sample. Estimating κ lets the filter follow a plant that loses a fraction of
its wheel speed (the actuation model's slip), which a pose-only filter would turn into a lag.

This module is the readable reference (numpy, one run); the simulation runs the same filter compiled
in :mod:`mecanum.kernel`, and the tests hold the two equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kinematics import MecanumGeometry, body_jacobian, se2_exp_step, wrap_angle

__all__ = ["EstimatorParams", "EstimatorError", "ekf_initial", "ekf_predict", "ekf_update"]

Array = NDArray[np.float64]


class EstimatorError(ValueError):
    """Invalid estimator parameters."""


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """Which estimate the controller uses.

    Parameters
    ----------
    kind : {"none", "kalman"}
        ``none``: the raw measurement (the paper); ``kalman``: the EKF estimate.
    wheel_speed_std : float
        The filter's model of wheel-speed noise (rad/s per wheel per sample), > 0: set it to the
        wheels' own noise; it sets how much the filter trusts its prediction.
    slip_std : float
        Initial standard deviation of the wheel efficiency κ (1), ≥ 0; 0 (default) fixes κ = 1.
        Set it (e.g. 0.05) when the wheels may slip: estimating κ costs some accuracy while it is
        being learned, and without it a slipping plant makes the filter lag.
    slip_walk : float
        Random walk of κ per sample (1), ≥ 0.
    initial_position_std, initial_heading_std : float
        Standard deviation of the initial estimate — the robot starts docked at its first station,
        at the known start pose (m, rad), ≥ 0.
    """

    kind: Literal["none", "kalman"] = "none"
    wheel_speed_std: float = 0.05
    slip_std: float = 0.0
    slip_walk: float = 1e-6
    initial_position_std: float = 0.001
    initial_heading_std: float = 0.001

    def __post_init__(self) -> None:
        if self.kind not in ("none", "kalman"):
            raise EstimatorError(f"kind: must be 'none' or 'kalman', got {self.kind!r}")
        for name, positive in (
            ("wheel_speed_std", True),
            ("slip_std", False),
            ("slip_walk", False),
            ("initial_position_std", False),
            ("initial_heading_std", False),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 if positive else v >= 0)):
                raise EstimatorError(f"{name}: must be a finite number {'> 0' if positive else '>= 0'}, got {v!r}")

    @property
    def enabled(self) -> bool:
        """Whether the controller uses the filter."""
        return self.kind == "kalman"


def ekf_initial(pose: ArrayLike, params: EstimatorParams) -> tuple[Array, Array]:
    """Initial estimate (x, y, θ, κ = 1) at the start pose (m, m, rad) and its diagonal covariance."""
    xh = np.append(np.asarray(pose, dtype=float), 1.0)
    p, h = params.initial_position_std, params.initial_heading_std
    return xh, np.diag([p * p, p * p, h * h, params.slip_std**2])


def ekf_predict(
    xh: Array, P: Array, wheel_speeds: ArrayLike, geometry: MecanumGeometry, ts: float, params: EstimatorParams
) -> tuple[Array, Array]:
    """Propagate (estimate, covariance) over one sample of ``ts`` (s) holding ``wheel_speeds`` (rad/s)."""
    xi = body_jacobian(geometry) @ np.asarray(wheel_speeds, dtype=float)
    kappa = xh[3]
    pose = se2_exp_step(xh[:3], kappa * xi, ts)
    d = pose[:2] - xh[:2]
    c, s = math.cos(xh[2]), math.sin(xh[2])
    F = np.eye(4)
    F[0, 2], F[1, 2] = -d[1], d[0]
    F[0, 3] = (c * xi[0] - s * xi[1]) * ts
    F[1, 3] = (s * xi[0] + c * xi[1]) * ts
    F[2, 3] = xi[2] * ts
    q_xy = (params.wheel_speed_std * geometry.wheel_radius / 2 * ts) ** 2
    q_t = (params.wheel_speed_std * geometry.wheel_radius / (2 * geometry.l) * ts) ** 2
    Q = np.diag([q_xy, q_xy, q_t, params.slip_walk**2])
    return np.append(pose, kappa), F @ P @ F.T + Q


def ekf_update(xh: Array, P: Array, measured: ArrayLike, covariance: ArrayLike) -> tuple[Array, Array]:
    """Correct (estimate, covariance) with one measured pose (m, m, rad) of covariance W."""
    y = np.asarray(measured, dtype=float)
    nu = y - xh[:3]
    nu[2] = wrap_angle(nu[2])
    S = P[:3, :3] + np.asarray(covariance, dtype=float) + 1e-15 * np.eye(3)
    K = P[:, :3] @ np.linalg.inv(S)
    out = xh + K @ nu
    out[2] = wrap_angle(out[2])
    Pn = P - K @ P[:3, :]
    return out, 0.5 * (Pn + Pn.T)
