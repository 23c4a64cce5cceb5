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

The filter runs compiled in :mod:`mecanum.kernel.loop` (``_ekf_predict``, ``_ekf_update``); this module
holds its parameters, its initial state and its process noise (:func:`process_noise`, the one place
of that formula). A readable numpy version lives in the tests as an oracle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.model.kinematics import MecanumGeometry

__all__ = ["EstimatorParams", "EstimatorError", "ekf_initial", "process_noise"]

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
    """Initial estimate (x, y, θ, κ = 1) at the start pose (m, m, rad) and its diagonal covariance
    (m², m², rad², 1). Raises :class:`EstimatorError` when a variance overflows (a standard deviation
    far beyond the agreed range, ≤ 1e3) while the filter is on."""
    xh = np.append(np.asarray(pose, dtype=float), 1.0)
    p, h, k = params.initial_position_std, params.initial_heading_std, params.slip_std
    var = (p * p, p * p, h * h, k * k)  # products, not **: an overflow is inf, never OverflowError
    if params.enabled:
        for name, v in (("initial_position_std", var[0]), ("initial_heading_std", var[2]), ("slip_std", var[3])):
            if not math.isfinite(v):
                raise EstimatorError(f"{name}: {getattr(params, name):.3g} squared overflows (the range is [0, 1e3])")
    return xh, np.diag(var)


def process_noise(params: EstimatorParams, geometry: MecanumGeometry, ts: float) -> tuple[float, float, float]:
    """The filter's process noise per sample of ``ts`` (s): (q_xy in m², q_θ in rad², κ walk² in 1).

    Wheel-speed noise σ (rad/s per wheel) gives body-twist noise ``(σ R_w / 2)²`` on x and y and
    ``(σ R_w / (2 l))²`` on θ, over Ts; κ walks by ``slip_walk`` per sample. Computed as products (an
    overflow gives ``inf``, never OverflowError: the values matter only with the filter on); with the
    filter on, a non-finite value raises :class:`EstimatorError` naming the quantity.
    """
    sigma, r = float(params.wheel_speed_std), float(geometry.wheel_radius)
    sx = sigma * r * 0.5 * ts
    st = sx / geometry.l
    walk = float(params.slip_walk)
    q_xy, q_t, walk2 = sx * sx, st * st, walk * walk
    if params.enabled:
        for name, v in (("wheel_speed_std", q_xy), ("wheel_speed_std", q_t), ("slip_walk", walk2)):
            if not math.isfinite(v):
                raise EstimatorError(
                    f"{name}: the process noise it gives overflows (wheel_speed_std={sigma:.3g} rad/s, "
                    f"wheel_radius={r:.3g} m, slip_walk={walk:.3g}; the ranges are [0, 1e3])"
                )
    return q_xy, q_t, walk2
