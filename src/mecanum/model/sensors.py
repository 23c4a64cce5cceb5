"""Sensors and obstacles (the *sensors* and *sonar / obstacle* blocks of Fig. 3).

* :class:`PoseSensor` — the paper's measurement ``Y = X + e``, ``e ~ N(0, W)``: its covariance and
  the factor L (``e = L z``, z drawn per run by the compiled loop from ``default_rng(seed)``).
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

from mecanum.model.kinematics import wrap_angle
from mecanum.model.missions import GlobalPath

__all__ = [
    "SensorError",
    "PoseSensor",
    "Blockage",
    "CircleObstacle",
    "Sonar",
    "Obstacle",
    "ObstacleMonitor",
    "RandomBlockages",
    "path_entry",
]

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


#: Longest blockage (s): the scenario's range for a blockage's duration; random draws are cut to it.
MAX_BLOCKAGE_DURATION = 1e7
#: Times (s) this close below a blockage's start or end count as at it: sample times t0 + k Ts round
#: (by ~1e-12 s at t ≈ 1e4 s), and the sample a blockage starts or ends on is ceil((t − t0)/Ts − 1e-9).
TIME_TOL = 1e-9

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
    def factor(self) -> Array:
        """L with L Lᵀ = W (m, m, rad): the noise is ``e = L z`` for standard-normal z."""
        return self._factor.copy()

    @property
    def noiseless(self) -> bool:
        """True when W = 0."""
        return not np.any(self.covariance)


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
class RandomBlockages:
    """Obstacles for studies: blockages arriving as a Poisson process during each mission.

    Parameters
    ----------
    rates : tuple of float
        Arrival rate (1/s, ≥ 0) during each mission's nominal time window, one per mission.
    distribution : {"exponential", "uniform", "lognormal", "fixed"}
        Law of the blocking durations (s).
    mean : float
        Mean duration (s, > 0) for exponential, lognormal and fixed.
    low, high : float
        Bounds (s, 0 < low ≤ high) for uniform.
    sigma : float
        Standard deviation of the log-duration for lognormal (≥ 0).
    """

    rates: tuple[float, ...]
    distribution: str = "exponential"
    mean: float = 5.0
    low: float = 1.0
    high: float = 10.0
    sigma: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "rates", tuple(float(r) for r in self.rates))
        for i, r in enumerate(self.rates):
            _finite(f"rates[{i}]", r, nonnegative=True)
        if self.distribution not in ("exponential", "uniform", "lognormal", "fixed"):
            raise SensorError(
                f"distribution: must be exponential, uniform, lognormal or fixed, got {self.distribution!r}"
            )
        _finite("mean", self.mean, positive=True)
        _finite("low", self.low, positive=True)
        _finite("high", self.high, positive=True)
        _finite("sigma", self.sigma, nonnegative=True)
        if self.high < self.low:
            raise SensorError(f"high: must be >= low ({self.low:g}), got {self.high:g}")

    def draw(self, rng: np.random.Generator, windows: list[tuple[float, float]]) -> tuple[Blockage, ...]:
        """Blockages for one run: for mission i, Poisson(rate_i · length) arrival times uniform in its
        window ``(start, end)`` (s), each with a duration from the law (s), kept within
        [1e-3, :data:`MAX_BLOCKAGE_DURATION`] s (a lognormal's tail is unbounded)."""
        if len(windows) != len(self.rates):
            raise SensorError(f"rates: need one rate per mission ({len(windows)}), got {len(self.rates)}")
        out: list[Blockage] = []
        for rate, (a, b) in zip(self.rates, windows):
            count = int(rng.poisson(rate * (b - a))) if rate > 0 else 0
            starts = np.sort(rng.uniform(a, b, size=count))
            for t in starts:
                out.append(Blockage(float(t), self._duration(rng), f"random {len(out) + 1}"))
        return tuple(out)

    def _duration(self, rng: np.random.Generator) -> float:
        if self.distribution == "exponential":
            d = rng.exponential(self.mean)
        elif self.distribution == "uniform":
            d = rng.uniform(self.low, self.high)
        elif self.distribution == "lognormal":
            d = rng.lognormal(math.log(self.mean) - 0.5 * self.sigma**2, self.sigma)
        else:
            d = self.mean
        return min(max(float(d), 1e-3), MAX_BLOCKAGE_DURATION)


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

    range: float = 5.0
    field_of_view: float = math.radians(60.0)
    safety_distance: float = 0.5

    def __post_init__(self) -> None:
        _finite("range", self.range, positive=True)
        _finite("field_of_view", self.field_of_view, positive=True)
        if self.field_of_view > 2 * math.pi:
            raise SensorError(f"field_of_view: must be <= 2π rad, got {self.field_of_view}")
        _finite("safety_distance", self.safety_distance, nonnegative=True)


def path_entry(path: GlobalPath, s_from: float, center: tuple[float, float], radius: float) -> float | None:
    """First progress s ≥ ``s_from`` (m) at which ``path`` comes within ``radius`` (m) of ``center``.

    Returns ``s_from`` itself when the path is already inside the disc there, ``None`` when the path
    ahead never enters it.
    """
    cx, cy = center
    breaks = path.breaks
    for k in range(breaks.size - 1):
        if breaks[k + 1] <= s_from and k < breaks.size - 2:
            continue
        ax, ay = path.points[k]
        bx, by = path.points[k + 1]
        length = breaks[k + 1] - breaks[k]
        ux, uy = (bx - ax) / length, (by - ay) / length
        b = ux * (ax - cx) + uy * (ay - cy)
        q = (ax - cx) ** 2 + (ay - cy) ** 2 - radius * radius
        disc = b * b - q
        if disc < 0:
            continue
        root = math.sqrt(disc)
        lo, hi = -b - root, -b + root
        start = max(s_from - breaks[k], 0.0)
        if hi < start or lo > length:
            continue
        return float(breaks[k] + max(lo, start))
    return None


@dataclass(frozen=True, slots=True)
class ObstacleMonitor:
    """Decides, sample by sample, whether the way ahead is blocked.

    A :class:`Blockage` blocks during ``[start, end)``. A :class:`CircleObstacle` blocks while it is
    present, seen by the sonar from the robot's position (its disc overlaps the sonar cone: within
    ``range`` of its edge, bearing within half the field of view plus its angular radius, about the
    direction of travel), and its disc inflated by the safety distance crosses the path within
    ``range`` of the reference's progress.

    Parameters
    ----------
    obstacles : tuple of Blockage or CircleObstacle
    sonar : Sonar
    path : GlobalPath
    """

    obstacles: tuple[Obstacle, ...]
    sonar: Sonar
    path: GlobalPath

    @property
    def blockages(self) -> tuple[Blockage, ...]:
        """The scripted obstacles."""
        return tuple(o for o in self.obstacles if isinstance(o, Blockage))

    @property
    def circles(self) -> tuple[CircleObstacle, ...]:
        """The geometric obstacles."""
        return tuple(o for o in self.obstacles if isinstance(o, CircleObstacle))

    def sees(self, obstacle: CircleObstacle, robot_xy: ArrayLike, travel_direction: float) -> bool:
        """Whether the sonar at ``robot_xy`` (m), facing ``travel_direction`` (rad), sees ``obstacle``."""
        x, y = float(robot_xy[0]), float(robot_xy[1])
        dx, dy = obstacle.center[0] - x, obstacle.center[1] - y
        rho = math.hypot(dx, dy)
        if rho <= obstacle.radius:
            return True
        if rho - obstacle.radius > self.sonar.range:
            return False
        bearing = abs(float(wrap_angle(math.atan2(dy, dx) - travel_direction)))
        return bearing <= self.sonar.field_of_view / 2 + math.asin(obstacle.radius / rho)

    def scheduled(self, t: float) -> tuple[str, ...]:
        """Names of the scripted blockages blocking the way at time ``t`` (s): the part of
        :meth:`blocking` that depends on time only. A blockage holds over [start, end) to
        :data:`TIME_TOL`: a sample time t0 + k Ts that rounds just below its end (a late start time,
        1e4 s) is already clear — the sample its end falls on is where the way is looked at again."""
        return tuple(b.name for b in self.obstacles
                     if isinstance(b, Blockage) and b.start - TIME_TOL <= t < b.end - TIME_TOL)

    def blocking(self, t: float, robot_xy: ArrayLike, s_ref: float) -> tuple[str, ...]:
        """Names of the obstacles that block the way at time ``t`` (s); empty when the way is clear.

        ``robot_xy`` is the robot's true position (m), ``s_ref`` the reference's progress (m).
        """
        names = list(self.scheduled(t))
        if s_ref >= self.path.length:
            return tuple(names)
        for c in self.circles:
            if not (c.appear <= t < c.disappear):
                continue
            entry = path_entry(self.path, s_ref, c.center, c.radius + self.sonar.safety_distance)
            if entry is None or entry - s_ref > self.sonar.range:
                continue
            tangent = self.path.tangent(s_ref)
            if self.sees(c, robot_xy, math.atan2(tangent[1], tangent[0])):
                names.append(c.name)
        return tuple(names)

    def clearance(self, t: ArrayLike, robot_xy: ArrayLike) -> Array:
        """Distance (m) from the robot centre to the nearest present geometric obstacle's edge, per sample.

        ``t`` has shape (N,), ``robot_xy`` (N, 2); ``inf`` where no geometric obstacle is present.
        """
        tt = np.asarray(t, dtype=float)
        xy = np.asarray(robot_xy, dtype=float)
        out = np.full(tt.shape, np.inf)
        for c in self.circles:
            d = np.hypot(xy[:, 0] - c.center[0], xy[:, 1] - c.center[1]) - c.radius
            out = np.where(c.present(tt), np.minimum(out, d), out)
        return out
