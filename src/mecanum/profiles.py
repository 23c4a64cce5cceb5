"""One-dimensional motion profiles along a path (progress s in m, time t in s).

The paper plans each elementary mission with a trapezoidal velocity profile that respects the
acceleration limit a_max, the deceleration limit d_max and the speed limit v_max (all > 0), fitted
to the mission's duration. Everything here is closed form and exact:

* :func:`t_min` — the shortest rest-to-rest time over a distance (trapezoid or triangle);
* :func:`cruise_speed` — the cruise speed that makes a rest-to-rest trapezoid last a given time;
* :func:`rest_to_rest` — the profile itself, time-optimal or fitted to a duration;
* :func:`time_optimal` — the time-optimal forward profile between two states (p0, v0) → (p1, v1).

Profiles are :class:`PiecewiseProfile` objects: piecewise-constant acceleration, sampled at arrays of
times with :meth:`PiecewiseProfile.sample`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MotionLimits",
    "PiecewiseProfile",
    "ProfileError",
    "InfeasibleProfileError",
    "t_min",
    "cruise_speed",
    "rest_to_rest",
    "time_optimal",
]

Array = NDArray[np.float64]

#: Relative slack when comparing a requested duration or speed with its limit (rounding only).
_REL_TOL = 1e-12


class ProfileError(ValueError):
    """A profile request with an invalid argument (negative distance, NaN, ...)."""


class InfeasibleProfileError(ProfileError):
    """A profile request the limits cannot satisfy (duration below t_min, overshoot needed, ...)."""


def _check(name: str, value: float, *, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ProfileError(f"{name}: must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ProfileError(f"{name}: must be finite, got {value!r}")
    if positive and not x > 0:
        raise ProfileError(f"{name}: must be > 0, got {value!r}")
    if nonnegative and not x >= 0:
        raise ProfileError(f"{name}: must be >= 0, got {value!r}")
    return x


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """Limits of motion along a path.

    Parameters
    ----------
    a_max : float
        Largest acceleration (m/s²), > 0.
    d_max : float
        Largest deceleration, as a positive number (m/s²), > 0.
    v_max : float
        Largest speed (m/s), > 0.
    """

    a_max: float
    d_max: float
    v_max: float

    def __post_init__(self) -> None:
        for name in ("a_max", "d_max", "v_max"):
            _check(name, getattr(self, name), positive=True)


@dataclass(frozen=True, slots=True)
class PiecewiseProfile:
    """A motion with piecewise-constant acceleration.

    Parameters
    ----------
    t0 : float
        Start time (s).
    p0 : float
        Position at ``t0`` (m).
    v0 : float
        Velocity at ``t0`` (m/s).
    durations : tuple of float
        Length of each phase (s), each ≥ 0.
    accelerations : tuple of float
        Constant acceleration of each phase (m/s²), signed.

    Outside ``[t0, t_end]`` the motion is extended at constant velocity (zero acceleration): a
    rest-to-rest profile holds its end points.
    """

    t0: float
    p0: float
    v0: float
    durations: tuple[float, ...]
    accelerations: tuple[float, ...]
    _t: Array = field(init=False, repr=False, compare=False)
    _p: Array = field(init=False, repr=False, compare=False)
    _v: Array = field(init=False, repr=False, compare=False)
    _a: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.durations) != len(self.accelerations):
            raise ProfileError("durations and accelerations must have the same length")
        d = np.asarray(self.durations, dtype=float)
        a = np.asarray(self.accelerations, dtype=float)
        if np.any(~np.isfinite(d)) or np.any(d < 0) or np.any(~np.isfinite(a)):
            raise ProfileError("phase durations must be finite and >= 0, accelerations finite")
        n = d.size
        t = np.empty(n + 1)
        p = np.empty(n + 1)
        v = np.empty(n + 1)
        t[0], p[0], v[0] = self.t0, self.p0, self.v0
        for i in range(n):
            t[i + 1] = t[i] + d[i]
            v[i + 1] = v[i] + a[i] * d[i]
            p[i + 1] = p[i] + v[i] * d[i] + 0.5 * a[i] * d[i] * d[i]
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_p", p)
        object.__setattr__(self, "_v", v)
        # Knot accelerations; the last entry is the constant-velocity extension after t_end.
        object.__setattr__(self, "_a", np.append(a, 0.0))

    @property
    def duration(self) -> float:
        """Total length of the profile (s)."""
        return float(self._t[-1] - self._t[0])

    @property
    def t_end(self) -> float:
        """End time (s)."""
        return float(self._t[-1])

    @property
    def p_end(self) -> float:
        """Position at the end (m)."""
        return float(self._p[-1])

    @property
    def v_end(self) -> float:
        """Velocity at the end (m/s)."""
        return float(self._v[-1])

    @property
    def peak_speed(self) -> float:
        """Largest |velocity| reached (m/s)."""
        return float(np.max(np.abs(self._v)))

    @property
    def knot_times(self) -> Array:
        """Times of the phase boundaries (s), shape (n_phases + 1,)."""
        return self._t.copy()

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Position (m), velocity (m/s) and acceleration (m/s²) at times ``t`` (s), each shaped like ``t``."""
        tt = np.asarray(t, dtype=float)
        k = np.searchsorted(self._t, tt, side="right") - 1
        before = k < 0
        k = np.clip(k, 0, self._t.size - 1)
        dt = tt - self._t[k]
        acc = np.where(before, 0.0, self._a[k])
        vel = self._v[k] + acc * dt
        pos = self._p[k] + self._v[k] * dt + 0.5 * acc * dt * dt
        return pos, vel, acc


def t_min(distance: float, limits: MotionLimits) -> float:
    """Shortest time (s) to travel ``distance`` (m, ≥ 0) from rest to rest within ``limits``.

    Trapezoid when ``distance ≥ v²/(2a) + v²/(2d)`` (v = v_max): ``D/v + v/(2a) + v/(2d)``;
    otherwise a triangle with peak ``v_p = sqrt(2adD/(a + d))`` and ``t_min = v_p/a + v_p/d``.
    """
    D = _check("distance", distance, nonnegative=True)
    a, d, v = limits.a_max, limits.d_max, limits.v_max
    if D >= v * v / (2 * a) + v * v / (2 * d):
        return D / v + v / (2 * a) + v / (2 * d)
    vp = math.sqrt(2 * a * d * D / (a + d))
    return vp / a + vp / d


def cruise_speed(distance: float, duration: float, limits: MotionLimits) -> float:
    """Cruise speed (m/s) of the rest-to-rest trapezoid that covers ``distance`` (m) in ``duration`` (s).

    The root ≤ v_max of ``D = vT − v²/(2a) − v²/(2d)``, computed as ``2D / (T + sqrt(T² − 4cD))`` with
    ``c = 1/(2a) + 1/(2d)`` (no cancellation). Raises :class:`InfeasibleProfileError` when
    ``duration < t_min(distance)``.
    """
    D = _check("distance", distance, nonnegative=True)
    T = _check("duration", duration, positive=True)
    tm = t_min(D, limits)
    if T < tm * (1 - _REL_TOL):
        raise InfeasibleProfileError(
            f"duration: {T:.6g} s is below t_min = {tm:.6g} s for {D:.6g} m "
            f"(a_max={limits.a_max:g}, d_max={limits.d_max:g}, v_max={limits.v_max:g})"
        )
    if D == 0:
        return 0.0
    c = 1 / (2 * limits.a_max) + 1 / (2 * limits.d_max)
    disc = max(T * T - 4 * c * D, 0.0)
    return min(2 * D / (T + math.sqrt(disc)), limits.v_max)


def _three_phase(
    t0: float, p0: float, v0: float, vc: float, v1: float, dist: float, limits: MotionLimits
) -> PiecewiseProfile:
    """v0 → vc at ±a/d, cruise at vc, vc → v1 at ±a/d, covering ``dist``; all speeds ≥ 0, vc > 0 or trivial."""
    a, d = limits.a_max, limits.d_max
    a1 = a if vc >= v0 else -d
    a3 = a if v1 >= vc else -d
    t1 = (vc - v0) / a1 if vc != v0 else 0.0
    t3 = (v1 - vc) / a3 if v1 != vc else 0.0
    d1 = (vc * vc - v0 * v0) / (2 * a1) if vc != v0 else 0.0
    d3 = (v1 * v1 - vc * vc) / (2 * a3) if v1 != vc else 0.0
    cruise = dist - d1 - d3
    tc = cruise / vc if vc > 0 else 0.0
    return PiecewiseProfile(t0, p0, v0, (t1, max(tc, 0.0), t3), (a1, 0.0, a3))


def rest_to_rest(
    distance: float,
    limits: MotionLimits,
    duration: float | None = None,
    *,
    t0: float = 0.0,
    p0: float = 0.0,
) -> PiecewiseProfile:
    """Rest-to-rest trapezoid over ``distance`` (m) starting at time ``t0`` (s) from position ``p0`` (m).

    With ``duration=None`` the profile is time-optimal (lasts :func:`t_min`); otherwise it accelerates
    at a_max to the :func:`cruise_speed`, cruises, and decelerates at d_max so that it lasts exactly
    ``duration`` (s). Raises :class:`InfeasibleProfileError` if ``duration < t_min``.
    """
    D = _check("distance", distance, nonnegative=True)
    if duration is None:
        return time_optimal(p0, 0.0, p0 + D, 0.0, limits, t0=t0)
    T = _check("duration", duration, positive=True)
    vc = cruise_speed(D, T, limits)
    if vc == 0.0:
        return PiecewiseProfile(t0, p0, 0.0, (T,), (0.0,))
    a, d = limits.a_max, limits.d_max
    t1, t3 = vc / a, vc / d
    tc = max(T - t1 - t3, 0.0)
    return PiecewiseProfile(t0, p0, 0.0, (t1, tc, t3), (a, 0.0, -d))


def time_optimal(
    p0: float, v0: float, p1: float, v1: float, limits: MotionLimits, *, t0: float = 0.0
) -> PiecewiseProfile:
    """Time-optimal forward profile from (p0, v0) to (p1, v1), moving with v ≥ 0 throughout.

    Positions in m, speeds in m/s with ``0 ≤ v0, v1 ≤ v_max``. The peak speed is
    ``v_p = sqrt((2adΔp + d v0² + a v1²)/(a + d))``, capped at v_max with a cruise phase. Raises
    :class:`InfeasibleProfileError` when ``v_p < max(v0, v1)``: the target can only be met by
    overshooting and reversing.
    """
    p0 = _check("p0", p0)
    p1 = _check("p1", p1)
    v0 = _check("v0", v0, nonnegative=True)
    v1 = _check("v1", v1, nonnegative=True)
    a, d, vmax = limits.a_max, limits.d_max, limits.v_max
    slack = vmax * _REL_TOL
    if v0 > vmax + slack or v1 > vmax + slack:
        raise ProfileError(f"v0, v1: must be <= v_max = {vmax:g}, got v0={v0:g}, v1={v1:g}")
    v0, v1 = min(v0, vmax), min(v1, vmax)
    dp = p1 - p0
    vp2 = (2 * a * d * dp + d * v0 * v0 + a * v1 * v1) / (a + d)
    vhi = max(v0, v1)
    if vp2 < vhi * vhi * (1 - 1e-12) - 1e-15:
        raise InfeasibleProfileError(
            f"cannot go from (p={p0:g}, v={v0:g}) to (p={p1:g}, v={v1:g}) moving forward: "
            f"the distance {dp:g} m is too short for the speed change"
        )
    vp = max(math.sqrt(max(vp2, 0.0)), vhi)
    vc = min(vp, vmax)
    if vc == 0.0:
        return PiecewiseProfile(t0, p0, 0.0, (), ())
    return _three_phase(t0, p0, v0, vc, v1, dp, limits)
