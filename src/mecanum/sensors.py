"""Sensors and obstacles (the *sensors* and *sonar / obstacle* blocks of Fig. 3).

* :class:`PoseSensor` — the paper's measurement ``Y = X + e``, ``e ~ N(0, W)``, drawn from a
  ``numpy.random.Generator``.
* :class:`Blockage` — a scripted obstacle: from a start time the way is blocked for a duration.
* :class:`CircleObstacle` — a geometric obstacle present during a time window.
* :class:`Sonar` — range and field of view of the obstacle sensor, and the safety distance kept.

Obstacles are data here; the reconfiguration layer decides what the robot does about them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["SensorError", "PoseSensor", "Blockage", "CircleObstacle", "Sonar", "Obstacle"]

Array = NDArray[np.float64]


class SensorError(ValueError):
    """Invalid sensor or obstacle parameters."""


def _finite(name: str, value: float, *, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SensorError(f"{name}: must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise SensorError(f"{name}: must be > 0, got {value!r}")
    if nonnegative and not value >= 0:
        raise SensorError(f"{name}: must be >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True, slots=True)
class PoseSensor:
    """Noisy pose measurement ``Y = X + e`` with ``e ~ N(0, W)``.

    Parameters
    ----------
    covariance : array_like, shape (3, 3)
        W in (m², m², rad²), symmetric positive semi-definite. The paper's is diag(0.01, 0.01, 0.001).
        Stored as a tuple of rows (hashable, comparable); :attr:`matrix` gives the array.
    """

    covariance: tuple[tuple[float, float, float], ...]
    _factor: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w = np.array(self.covariance, dtype=float)
        if w.shape != (3, 3) or not np.all(np.isfinite(w)):
            raise SensorError(f"covariance: must be a 3x3 matrix of finite numbers, got shape {w.shape}")
        if not np.allclose(w, w.T, rtol=0, atol=1e-12 * max(1.0, float(np.max(np.abs(w))))):
            raise SensorError("covariance: must be symmetric")
        w = 0.5 * (w + w.T)
        try:
            factor = np.linalg.cholesky(w)
        except np.linalg.LinAlgError:
            lam, q = np.linalg.eigh(w)
            if lam.min() < -1e-12 * max(1.0, float(lam.max())):
                raise SensorError(
                    f"covariance: must be positive semi-definite, smallest eigenvalue {lam.min():.3g}"
                ) from None
            factor = q * np.sqrt(np.clip(lam, 0.0, None))
        object.__setattr__(self, "covariance", tuple(tuple(float(v) for v in row) for row in w))
        object.__setattr__(self, "_factor", factor)

    @property
    def matrix(self) -> Array:
        """W as a (3, 3) array (m², m², rad²)."""
        return np.array(self.covariance)

    @property
    def noiseless(self) -> bool:
        """True when W = 0."""
        return not np.any(self.covariance)

    def draw(self, rng: np.random.Generator, n: int) -> Array:
        """``n`` noise samples e (m, m, rad), shape (n, 3), from ``rng``."""
        return rng.standard_normal((n, 3)) @ self._factor.T

    def measure(self, state: ArrayLike, rng: np.random.Generator) -> Array:
        """A measurement of one or more poses ``state`` (..., 3); θ left unwrapped as X + e."""
        x = np.asarray(state, dtype=float)
        e = self.draw(rng, int(np.prod(x.shape[:-1], dtype=int))).reshape(x.shape)
        return x + e


@dataclass(frozen=True, slots=True)
class Blockage:
    """A scripted obstacle: the way is blocked from ``start`` for ``duration``.

    Parameters
    ----------
    start : float
        Time the obstacle is detected (s), ≥ 0.
    duration : float
        How long the way stays blocked (s), > 0.
    name : str
        Label.
    """

    start: float
    duration: float
    name: str = ""

    def __post_init__(self) -> None:
        _finite("start", self.start, nonnegative=True)
        _finite("duration", self.duration, positive=True)

    @property
    def end(self) -> float:
        """Time the way is clear again (s)."""
        return self.start + self.duration


@dataclass(frozen=True, slots=True)
class CircleObstacle:
    """A disc-shaped obstacle present in ``[appear, disappear)``.

    Parameters
    ----------
    center : tuple of float
        Centre (x, y) in m.
    radius : float
        Radius (m), > 0.
    appear, disappear : float
        Times it is present from and until (s), ``0 ≤ appear < disappear``.
    name : str
        Label.
    """

    center: tuple[float, float]
    radius: float
    appear: float
    disappear: float
    name: str = ""

    def __post_init__(self) -> None:
        c = tuple(float(v) for v in self.center)
        if len(c) != 2 or not all(math.isfinite(v) for v in c):
            raise SensorError(f"center: must be two finite numbers (x, y) in m, got {self.center!r}")
        object.__setattr__(self, "center", c)
        _finite("radius", self.radius, positive=True)
        _finite("appear", self.appear, nonnegative=True)
        _finite("disappear", self.disappear)
        if not self.disappear > self.appear:
            raise SensorError(f"disappear: must be > appear ({self.appear}), got {self.disappear}")

    def present(self, t: ArrayLike) -> NDArray[np.bool_]:
        """Whether the obstacle is there at times ``t`` (s)."""
        tt = np.asarray(t, dtype=float)
        return (tt >= self.appear) & (tt < self.disappear)


Obstacle = Blockage | CircleObstacle


@dataclass(frozen=True, slots=True)
class Sonar:
    """Obstacle sensor.

    Parameters
    ----------
    range : float
        Detection range (m), > 0.
    field_of_view : float
        Full opening angle around the direction of travel (rad), in (0, 2π].
    safety_distance : float
        Smallest clearance kept between the robot centre and an obstacle's edge (m), ≥ 0.
    """

    range: float = 3.0
    field_of_view: float = math.radians(60.0)
    safety_distance: float = 0.5

    def __post_init__(self) -> None:
        _finite("range", self.range, positive=True)
        _finite("field_of_view", self.field_of_view, positive=True)
        if self.field_of_view > 2 * math.pi:
            raise SensorError(f"field_of_view: must be <= 2π rad, got {self.field_of_view}")
        _finite("safety_distance", self.safety_distance, nonnegative=True)
