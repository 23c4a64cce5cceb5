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

Feasibility is decided to rounding, relative to the scale of what is compared (``_FEAS_TOL``): a
request that misses a limit by rounding only — a distance left equal to the stopping distance, a
duration equal to the minimum — is planned, the profile clamped to be valid and ending exactly at the
target; one that misses it by more (~1e-10 of the positions or durations involved) is refused.
"""

from __future__ import annotations

import math
import re
from bisect import bisect_left, bisect_right
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import ControlInterface, InputParameter, Ruckig, RuckigError, Trajectory

from mecanum.kernel.trapezoid import FEAS_TOL as _FEAS_TOL
from mecanum.kernel.trapezoid import JOIN_TOL as _JOIN_TOL
from mecanum.kernel.trapezoid import assemble_raw as _assemble_raw
from mecanum.kernel.trapezoid import fit_raw as _fit_raw
from mecanum.kernel.trapezoid import forward as _forward
from mecanum.kernel.trapezoid import max_time_raw as _max_time_raw
from mecanum.kernel.trapezoid import min_time_raw as _min_time_raw

__all__ = [
    "MotionLimits",
    "PiecewiseProfile",
    "ProfileError",
    "InfeasibleProfileError",
    "TrapezoidPlanner",
    "t_min",
    "cruise_speed",
    "rest_to_rest",
    "time_optimal",
    "min_time",
    "max_time",
    "fit_between",
    "plan_rest_to_rest",
    "plan_t_min",
    "plan_between",
    "plan_min_time",
    "plan_stop",
    "exact_feasible",
]

Array = NDArray[np.float64]

if TYPE_CHECKING:  # numba is loaded on first use, not on import
    from mecanum.kernel.loop import Knots

_INF = math.inf
_sqrt = math.sqrt
_new = object.__new__
_setattr = object.__setattr__


class ProfileError(ValueError):
    """A profile request with an invalid argument (negative distance, NaN, ...)."""


class InfeasibleProfileError(ProfileError):
    """A profile request the limits cannot satisfy (duration below t_min, overshoot needed, ...)."""


def _check(name: str, value: float, *, positive: bool = False, nonnegative: bool = False) -> float:
    if type(value) is float and -_INF < value < _INF:  # fast path: a finite float (NaN fails too)
        if (positive and not value > 0.0) or (nonnegative and not value >= 0.0):
            raise ProfileError(f"{name}: must be {'> 0' if positive else '>= 0'}, got {value!r}")
        return value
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
    j_max : float or None
        Largest jerk (m/s³), > 0, for jerk-limited profiles (planned with Ruckig); ``None`` (the
        paper's trapezoids) for accelerations that jump.
    """

    a_max: float
    d_max: float
    v_max: float
    j_max: float | None = None

    def __post_init__(self) -> None:
        for name in ("a_max", "d_max", "v_max"):
            _check(name, getattr(self, name), positive=True)
        if self.j_max is not None:
            _check("j_max", self.j_max, positive=True)

    @property
    def jerk_limited(self) -> bool:
        """Whether profiles are jerk-limited."""
        return self.j_max is not None


@dataclass(frozen=True)
class PiecewiseProfile:
    """A motion with piecewise-constant acceleration, or piecewise-constant jerk.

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
        Acceleration at the start of each phase (m/s²), signed; it may jump between phases.
    jerks : tuple of float or None
        Constant jerk of each phase (m/s³); ``None`` for zero jerk everywhere (trapezoids).

    Outside ``[t0, t_end]`` the motion is extended at constant velocity (zero acceleration): a
    rest-to-rest profile holds its end points. The knots are kept as Python floats for scalar
    queries (:meth:`state`) and as numpy arrays, built on first use, for :meth:`sample`.
    """

    t0: float
    p0: float
    v0: float
    durations: tuple[float, ...]
    accelerations: tuple[float, ...]
    jerks: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        d, a = self.durations, self.accelerations
        j = self.jerks if self.jerks is not None else (0.0,) * len(d)
        if len(d) != len(a) or len(j) != len(d):
            raise ProfileError("durations, accelerations and jerks must have the same length")
        t, p, v = [float(self.t0)], [float(self.p0)], [float(self.v0)]
        for di, ai, ji in zip(d, a, j):
            if not (di >= 0.0 and math.isfinite(di) and math.isfinite(ai) and math.isfinite(ji)):
                raise ProfileError("phase durations must be finite and >= 0, accelerations and jerks finite")
            vi = v[-1]
            t.append(t[-1] + di)
            v.append(vi + ai * di + 0.5 * ji * di * di)
            p.append(p[-1] + vi * di + 0.5 * ai * di * di + ji * di * di * di / 6.0)
        object.__setattr__(self, "_kt", t)
        object.__setattr__(self, "_kp", p)
        object.__setattr__(self, "_kv", v)

    @property
    def _kj(self) -> tuple[float, ...]:
        return self.jerks if self.jerks is not None else (0.0,) * len(self.durations)

    @cached_property
    def knots(self) -> Knots:
        """The profile as the compiled loop's knots (one row): times (s), positions (m), speeds
        (m/s), accelerations (m/s², the last one 0: constant speed after the end) and jerks (m/s³)."""
        from mecanum.kernel.loop import Knots

        rows = self.rows  # (5, n): one allocation, five row views
        return Knots(rows[0:1], rows[1:2], rows[2:3], rows[3:4], rows[4:5], np.array([rows.shape[1]], dtype=np.int64))

    @cached_property
    def rows(self) -> Array:
        """:attr:`knots` as one (5, n) array: times (s), positions (m), speeds (m/s), accelerations
        (m/s²) and jerks (m/s³) at the knots — what the compiled planners take."""
        return np.array(self._knot_rows(), dtype=float)

    @property
    def n_knots(self) -> int:
        """Knots of its row in :attr:`knots`: one more than its phases, at least 2."""
        return max(len(self.durations) + 1, 2)

    def write_knots(self, kn: Knots, g: int) -> None:
        """Write the profile into row g of knots ``kn`` (at least :attr:`n_knots` columns wide),
        and its number of knots into ``kn.n[g]``."""
        rows = self._knot_rows()
        n = len(rows[0])
        for dst, src in zip(kn[:5], rows):
            dst[g, :n] = src
        kn.n[g] = n

    def _knot_rows(self) -> tuple[list[float], ...]:
        """Times, positions, speeds, accelerations and jerks at the knots (the last acceleration
        and jerk 0). A profile without phases gets one of zero length, so that every row has a
        phase (the loop's searches need n ≥ 2)."""
        m = len(self.durations)
        acc = [*self.accelerations, 0.0]
        jerk = [*self.jerks, 0.0] if self.jerks is not None else [0.0] * (m + 1)
        if m == 0:
            return self._kt * 2, self._kp * 2, self._kv * 2, [0.0, 0.0], [0.0, 0.0]
        return self._kt, self._kp, self._kv, acc, jerk

    def first_time_at(self, position: float) -> float:
        """The first time (s) at which the profile is at ``position`` (m): ``time_at(position)[0]``
        for one position, without the arrays around it."""
        from mecanum.kernel.loop import profile_span

        first, last = np.empty(1), np.empty(1)
        profile_span(self.knots, np.array([float(position)]), first, last)
        return float(first[0])

    @property
    def duration(self) -> float:
        """Total length of the profile (s)."""
        return self._kt[-1] - self._kt[0]

    @property
    def t_end(self) -> float:
        """End time (s)."""
        return self._kt[-1]

    @property
    def p_end(self) -> float:
        """Position at the end (m)."""
        return self._kp[-1]

    @property
    def v_end(self) -> float:
        """Velocity at the end (m/s)."""
        return self._kv[-1]

    @cached_property
    def peak_speed(self) -> float:
        """Largest |velocity| reached (m/s), including inside jerk phases."""
        peak = max(max(self._kv), -min(self._kv))
        if self.jerks is not None:
            for i, (d, a, j) in enumerate(zip(self.durations, self.accelerations, self.jerks)):
                if j != 0.0 and 0.0 < -a / j < d:  # velocity extremum inside the phase
                    tau = -a / j
                    peak = max(peak, abs(self._kv[i] + a * tau + 0.5 * j * tau * tau))
        return peak

    @cached_property
    def rests_at_end(self) -> bool:
        """Whether the profile ends at rest (its end speed is 0 to rounding)."""
        return abs(self._kv[-1]) <= 1e-12 * max(1.0, self.peak_speed)

    @property
    def knot_times(self) -> Array:
        """Times of the phase boundaries (s), shape (n_phases + 1,)."""
        return np.array(self._kt)

    def sample(self, t: ArrayLike) -> tuple[Array, Array, Array]:
        """Position (m), velocity (m/s) and acceleration (m/s²) at times ``t`` (s), each shaped like ``t``.

        Evaluated by the compiled loop's own function (:func:`mecanum.kernel.loop.profile_at`), so a
        result's reference samples equal this exactly. Before ``t0`` the start state is held at
        its speed (zero acceleration); after ``t_end`` the end speed is held.
        """
        from mecanum.kernel.loop import sample_profile

        tt = np.asarray(t, dtype=float)
        flat = np.ascontiguousarray(tt.reshape(-1))
        pos, vel, acc = np.empty(flat.size), np.empty(flat.size), np.empty(flat.size)
        sample_profile(self.knots, flat, pos, vel, acc)
        return pos.reshape(tt.shape), vel.reshape(tt.shape), acc.reshape(tt.shape)

    def state(self, t: float) -> tuple[float, float]:
        """Position (m) and velocity (m/s) at one time ``t`` (s), as floats."""
        p, v, _ = self.state3(t)
        return p, v

    def state3(self, t: float) -> tuple[float, float, float]:
        """Position (m), velocity (m/s) and acceleration (m/s²) at one time ``t`` (s)."""
        kt = self._kt
        k = bisect_right(kt, t) - 1
        if k < 0:
            return self._kp[0], self._kv[0], 0.0
        dt = t - kt[k]
        v = self._kv[k]
        if k >= len(self.durations):
            return self._kp[k] + v * dt, v, 0.0
        a = self.accelerations[k]
        j = self.jerks[k] if self.jerks is not None else 0.0
        return (
            self._kp[k] + v * dt + 0.5 * a * dt * dt + j * dt * dt * dt / 6.0,
            v + a * dt + 0.5 * j * dt * dt,
            a + j * dt,
        )

    @classmethod
    def _from_knots(
        cls,
        durations: tuple[float, ...],
        accelerations: tuple[float, ...],
        kt: list[float],
        kp: list[float],
        kv: list[float],
        jerks: tuple[float, ...] | None = None,
    ) -> PiecewiseProfile:
        """A profile from already-consistent knots (no validation): for slicing, joining and the
        closed-form trapezoids. ``kt`` non-decreasing, one more knot than phases."""
        obj = _new(cls)
        # One store of the whole instance dict instead of nine frozen-dataclass setattrs.
        _setattr(obj, "__dict__", {
            "t0": kt[0], "p0": kp[0], "v0": kv[0], "durations": durations, "accelerations": accelerations,
            "jerks": jerks, "_kt": kt, "_kp": kp, "_kv": kv,
        })
        return obj

    def head(self, t: float) -> PiecewiseProfile:
        """The profile up to time ``t`` (s); past ``t_end`` it is extended at constant velocity."""
        t = float(t)
        if t < self.t0:
            raise ProfileError(f"t: {t} is before the profile's start {self.t0}")
        kt = self._kt
        n = max(bisect_left(kt, t) - 1, 0)  # phases 0 … n-1 end at or before t; phase n holds t
        p, v = self.state(t)
        jerks = self.jerks
        if n < len(self.durations):
            durations = self.durations[:n] + (t - kt[n],)
            accels = self.accelerations[: n + 1]
            jerks = None if jerks is None else jerks[: n + 1]
        else:
            extra = t > kt[-1]
            durations = self.durations + ((t - kt[-1],) if extra else ())
            accels = self.accelerations + ((0.0,) if extra else ())
            jerks = None if jerks is None else jerks + ((0.0,) if extra else ())
        m = len(durations)
        return PiecewiseProfile._from_knots(
            durations, accels, kt[:m] + [t], self._kp[:m] + [p], self._kv[:m] + [v], jerks
        )

    def tail(self, t: float) -> PiecewiseProfile:
        """The profile from time ``t`` (s) on, starting from its state at ``t``."""
        t = float(t)
        p, v, a = self.state3(t)
        kt = self._kt
        i = max(bisect_right(kt, t), 1)  # first knot strictly after t
        if i >= len(kt):
            return PiecewiseProfile._from_knots((), (), [t], [p], [v], None if self.jerks is None else ())
        durations = (kt[i] - t,) + self.durations[i:]
        accels = (a,) + self.accelerations[i:]
        jerks = None if self.jerks is None else self.jerks[i - 1 : i] + self.jerks[i:]
        return PiecewiseProfile._from_knots(durations, accels, [t] + kt[i:], [p] + self._kp[i:], [v] + self._kv[i:], jerks)

    def splice(self, other: PiecewiseProfile, *, tol: float = _JOIN_TOL) -> PiecewiseProfile:
        """This profile up to ``other.t0``, then ``other``; ``other`` must start from this profile's state.

        Raises :class:`ProfileError` when the position (m) or velocity (m/s) at the junction differ
        by more than ``tol``.
        """
        return PiecewiseProfile.join([self.head(other.t0), other], tol=tol)

    @classmethod
    def join(cls, pieces: list[PiecewiseProfile], *, tol: float = _JOIN_TOL) -> PiecewiseProfile:
        """One profile from consecutive pieces, each starting when and where (m, m/s) the previous ends.

        Raises :class:`ProfileError` on a gap in time (s), position or velocity larger than ``tol``.
        """
        first = pieces[0]
        kt, kp, kv = list(first._kt), list(first._kp), list(first._kv)
        durations, accels = list(first.durations), list(first.accelerations)
        any_jerk = any(piece.jerks is not None for piece in pieces)
        jerks = list(first._kj) if any_jerk else []
        for piece in pieces[1:]:
            t, p, v = kt[-1], kp[-1], kv[-1]
            if (
                abs(piece.t0 - t) > tol * max(1.0, abs(t))
                or abs(piece.p0 - p) > tol * max(1.0, abs(p))
                or abs(piece.v0 - v) > tol * max(1.0, abs(v))
            ):
                raise ProfileError(
                    f"splice: discontinuity at t={t:g}: (t, p, v) = ({t:.12g}, {p:.12g}, {v:.12g}) then "
                    f"({piece.t0:.12g}, {piece.p0:.12g}, {piece.v0:.12g})"
                )
            kt += piece._kt[1:]
            kp += piece._kp[1:]
            kv += piece._kv[1:]
            durations += piece.durations
            accels += piece.accelerations
            if any_jerk:
                jerks += piece._kj
        return cls._from_knots(tuple(durations), tuple(accels), kt, kp, kv, tuple(jerks) if any_jerk else None)

    def shifted(self, dt: float) -> PiecewiseProfile:
        """The same motion ``dt`` seconds later."""
        return PiecewiseProfile._from_knots(
            self.durations, self.accelerations, [t + dt for t in self._kt], list(self._kp), list(self._kv), self.jerks
        )

    def time_at(self, position: ArrayLike) -> tuple[Array, Array]:
        """First and last times (s) at which a non-decreasing profile is at ``position`` (m).

        For positions before ``p0`` both are ``t0``; for positions past the end both are the time
        the end is reached, and the last time is ``inf`` where the profile rests at its end.
        Intervals appear where the profile rests. Shapes follow ``position``.
        """
        from mecanum.kernel.loop import profile_span

        q = np.asarray(position, dtype=float)
        flat = np.ascontiguousarray(q.reshape(-1))
        first, last = np.empty(flat.size), np.empty(flat.size)
        profile_span(self.knots, flat, first, last)
        first, last = first.reshape(q.shape), last.reshape(q.shape)
        if self.rests_at_end:
            last = np.where(q >= self._kp[-1] - 1e-12 * max(1.0, abs(self._kp[-1])), np.inf, last)
        return first, last


class TrapezoidPlanner:
    """Rest-to-rest trapezoids for one set of limits, in closed form on plain floats: the reference
    implementation of :func:`t_min`, :func:`cruise_speed` and :func:`rest_to_rest` (which inline the
    same arithmetic, bit for bit, to save the calls).

    The constants that depend only on the limits are computed once, so that :meth:`plan` is a few
    float operations (a fraction of a microsecond).

    Parameters
    ----------
    limits : MotionLimits
    """

    __slots__ = ("limits", "_c", "_crit", "_cv", "_c4", "_vmax", "_a", "_d")

    def __init__(self, limits: MotionLimits) -> None:
        a, d, v = limits.a_max, limits.d_max, limits.v_max
        self.limits = limits
        self._c = c = 0.5 / a + 0.5 / d
        self._crit = c * v * v  # the shortest distance that reaches v_max
        self._cv = c * v
        self._c4 = 4.0 * c
        self._vmax, self._a, self._d = v, a, d

    def plan(self, distance: float, duration: float | None = None) -> tuple[float, float, float, float, float]:
        """The trapezoid over ``distance`` (m, ≥ 0) lasting ``duration`` (s; ``None``: t_min).

        Returns ``(t_min, cruise, t_acc, t_cruise, t_dec)``: the shortest time (s), the cruise speed
        (m/s) and the phase durations (s) — accelerate at a_max, cruise, decelerate at d_max. The
        cruise speed is the root ≤ v_max of ``D = vT − v²/(2a) − v²/(2d)``, computed as
        ``2D / (T + sqrt(T² − 4cD))`` with ``c = 1/(2a) + 1/(2d)`` (no cancellation). A duration
        short of t_min by rounding only (see ``_FEAS_TOL``) gives the time-optimal trapezoid. Raises
        :class:`InfeasibleProfileError` when T < t_min and :class:`ProfileError` on invalid numbers.
        """
        D = distance
        if not 0.0 <= D < _INF:
            raise ProfileError(f"distance: must be a finite number >= 0, got {distance!r}")
        c = self._c
        tmin = D / self._vmax + self._cv if D >= self._crit else 2.0 * _sqrt(D * c)
        if duration is None:
            T = tmin
        else:
            T = duration
            if not 0.0 < T < _INF:
                raise ProfileError(f"duration: must be a finite number > 0, got {duration!r}")
            if T < tmin:
                if T < tmin - _FEAS_TOL * tmin:
                    raise _below_t_min(T, tmin, D, self.limits)
                T = tmin
        if D == 0.0 or T == 0.0:  # T = 0: D so small that t_min underflows
            return tmin, 0.0, 0.0, T, 0.0
        disc = T * T - self._c4 * D
        vc = 2.0 * D / (T + _sqrt(disc if disc > 0.0 else 0.0))
        if vc > self._vmax:
            vc = self._vmax
        t_acc, t_dec = vc / self._a, vc / self._d
        t_cruise = T - t_acc - t_dec
        return tmin, vc, t_acc, t_cruise if t_cruise > 0.0 else 0.0, t_dec


def _below_t_min(T: float, tmin: float, D: float, lim: MotionLimits) -> InfeasibleProfileError:
    return InfeasibleProfileError(
        f"duration: {T:.6g} s is below t_min = {tmin:.6g} s for {D:.6g} m "
        f"(a_max={lim.a_max:g}, d_max={lim.d_max:g}, v_max={lim.v_max:g})"
    )


# The three public rest-to-rest functions below are on the hot path of callers that plan many
# missions (sweeps, re-planning), so they inline TrapezoidPlanner.plan's arithmetic (same expressions,
# same results bit for bit; tests/test_profiles.py checks it) instead of building a planner per call.
# The per-limits constants are a handful of float operations, cheaper than any cache lookup keyed by
# the MotionLimits (whose dataclass __hash__ runs in Python), so there is no cache and no module state.
# Plain finite floats are validated by one chained comparison; anything else goes through _check,
# which converts and names the offending field.


def t_min(distance: float, limits: MotionLimits) -> float:
    """Shortest time (s) to travel ``distance`` (m, ≥ 0) from rest to rest within ``limits``.

    Trapezoid when ``distance ≥ v²/(2a) + v²/(2d)`` (v = v_max): ``D/v + v/(2a) + v/(2d)``;
    otherwise a triangle with peak ``v_p = sqrt(2adD/(a + d))`` and ``t_min = v_p/a + v_p/d``.
    """
    D = distance
    if type(D) is not float or not 0.0 <= D < _INF:
        D = _check("distance", distance, nonnegative=True)
    v = limits.v_max
    c = 0.5 / limits.a_max + 0.5 / limits.d_max
    return D / v + c * v if D >= c * v * v else 2.0 * _sqrt(D * c)


def cruise_speed(distance: float, duration: float, limits: MotionLimits) -> float:
    """Cruise speed (m/s) of the rest-to-rest trapezoid that covers ``distance`` (m) in ``duration`` (s).

    The root ≤ v_max of ``D = vT − v²/(2a) − v²/(2d)`` (see :meth:`TrapezoidPlanner.plan`). Raises
    :class:`InfeasibleProfileError` when ``duration < t_min(distance)``.
    """
    D, T = distance, duration
    if type(D) is not float or not 0.0 <= D < _INF:
        D = _check("distance", distance, nonnegative=True)
    if type(T) is not float or not 0.0 < T < _INF:
        T = _check("duration", duration, positive=True)
    v = limits.v_max
    c = 0.5 / limits.a_max + 0.5 / limits.d_max
    tmin = D / v + c * v if D >= c * v * v else 2.0 * _sqrt(D * c)
    if T < tmin:
        if T < tmin - _FEAS_TOL * tmin:
            raise _below_t_min(T, tmin, D, limits)
        T = tmin
    disc = T * T - 4.0 * c * D
    vc = 2.0 * D / (T + _sqrt(disc if disc > 0.0 else 0.0))
    return vc if vc < v else v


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
    ``duration`` (s). It ends exactly at ``(t0 + duration, p0 + distance)``, at rest. Raises
    :class:`InfeasibleProfileError` if ``duration < t_min``.
    """
    D = distance
    if type(D) is not float or not 0.0 <= D < _INF:
        D = _check("distance", distance, nonnegative=True)
    if type(t0) is not float or not -_INF < t0 < _INF:
        t0 = _check("t0", t0)
    if type(p0) is not float or not -_INF < p0 < _INF:
        p0 = _check("p0", p0)
    a, d, v = limits.a_max, limits.d_max, limits.v_max
    c = 0.5 / a + 0.5 / d
    tmin = D / v + c * v if D >= c * v * v else 2.0 * _sqrt(D * c)
    if duration is None:
        T = tmin
    else:
        T = duration
        if type(T) is not float or not 0.0 < T < _INF:
            T = _check("duration", duration, positive=True)
        if T < tmin:
            if T < tmin - _FEAS_TOL * tmin:
                raise _below_t_min(T, tmin, D, limits)
            T = tmin
    t_end = t0 + T
    if D == 0.0 or T == 0.0:  # T = 0: D so small that t_min underflows
        return PiecewiseProfile._from_knots((T,), (0.0,), [t0, t_end], [p0, p0 + D], [0.0, 0.0])
    disc = T * T - 4.0 * c * D
    vc = 2.0 * D / (T + _sqrt(disc if disc > 0.0 else 0.0))
    if vc > v:
        vc = v
    t1, t3 = vc / a, vc / d
    tc = T - t1 - t3
    if tc < 0.0:
        tc = 0.0
    ta = t0 + t1
    tb = ta + tc
    pa = p0 + 0.5 * vc * t1
    obj = _new(PiecewiseProfile)  # PiecewiseProfile._from_knots, inlined: the knots are known in closed form
    _setattr(obj, "__dict__", {
        "t0": t0, "p0": p0, "v0": 0.0, "durations": (t1, tc, t3), "accelerations": (a, 0.0, -d), "jerks": None,
        "_kt": [t0, ta, tb if tb < t_end else t_end, t_end], "_kp": [p0, pa, pa + vc * tc, p0 + D],
        "_kv": [0.0, vc, vc, 0.0],
    })
    return obj


# --- forward profiles between two states ------------------------------------------------------------


def _validated(p0: float, v0: float, p1: float, v1: float, limits: MotionLimits) -> tuple[float, float, float, float]:
    """The end states as floats, speeds capped at v_max; raises :class:`ProfileError` on bad numbers."""
    p0 = _check("p0", p0)
    p1 = _check("p1", p1)
    v0 = _check("v0", v0, nonnegative=True)
    v1 = _check("v1", v1, nonnegative=True)
    vmax = limits.v_max
    slack = vmax * 1e-9
    if v0 > vmax + slack or v1 > vmax + slack:
        raise ProfileError(f"v0, v1: must be <= v_max = {vmax:g}, got v0={v0:g}, v1={v1:g}")
    return p0, min(v0, vmax), p1, min(v1, vmax)


def _forward_or_raise(
    p0: float, v0: float, p1: float, v1: float, limits: MotionLimits
) -> tuple[float, float, float, float]:
    f = _forward(p0, v0, p1, v1, limits.a_max, limits.d_max, limits.v_max)
    if f[0] < 0.0:
        raise _no_forward(p0, v0, p1, v1)
    return f


def _no_forward(p0: float, v0: float, p1: float, v1: float) -> InfeasibleProfileError:
    return InfeasibleProfileError(
        f"cannot go from (p={p0:.12g}, v={v0:.12g}) to (p={p1:.12g}, v={v1:.12g}) moving forward: "
        f"the distance {p1 - p0:.12g} m is too short for the speed change"
    )


def _assemble(
    t0: float, p0: float, v0: float, vc: float, v1: float, times: tuple[float, float, float],
    t_end: float, p_end: float, limits: MotionLimits,
) -> PiecewiseProfile:
    """The profile v0 → vc (at a_max or d_max), cruise at vc, vc → v1, with the phase durations
    ``times``, built from its knots in closed form and ending exactly at (t_end, p_end, v1)
    (:func:`_assemble_raw`)."""
    t1, tc, t3 = times
    ta, tb, pa, pb, tc, acc1, acc3 = _assemble_raw(t0, p0, v0, vc, v1, t1, tc, t3, t_end, p_end,
                                                   limits.a_max, limits.d_max)
    return PiecewiseProfile._from_knots(
        (t1, tc, t3), (acc1, 0.0, acc3), [t0, ta, tb, t_end], [p0, pa, pb, p_end], [v0, vc, vc, v1],
    )


def min_time(p0: float, v0: float, p1: float, v1: float, limits: MotionLimits) -> float:
    """Duration (s) of :func:`time_optimal` from (p0, v0) to (p1, v1) (m, m/s), without building it."""
    p0, v0, p1, v1 = _validated(p0, v0, p1, v1, limits)
    _, t1, tc, t3 = _forward_or_raise(p0, v0, p1, v1, limits)
    return t1 + tc + t3


def max_time(p0: float, v0: float, p1: float, v1: float, limits: MotionLimits) -> float:
    """Longest duration (s) of a forward profile from (p0, v0) to (p1, v1) (m, m/s); may be ``inf``.

    Unbounded when the robot can stop on the way (``Δp ≥ v0²/(2d) + v1²/(2a)``, to rounding) and
    wait; otherwise the slowest profile decelerates at d_max to ``v_m`` and accelerates at a_max to
    v1 at once. Raises :class:`InfeasibleProfileError` when no forward profile exists.
    """
    p0, v0, p1, v1 = _validated(p0, v0, p1, v1, limits)
    _forward_or_raise(p0, v0, p1, v1, limits)
    return _max_time_raw(p0, v0, p1, v1, limits.a_max, limits.d_max)


def time_optimal(
    p0: float, v0: float, p1: float, v1: float, limits: MotionLimits, *, t0: float = 0.0
) -> PiecewiseProfile:
    """Time-optimal forward profile from (p0, v0) to (p1, v1), moving with v ≥ 0 throughout.

    Positions in m, speeds in m/s with ``0 ≤ v0, v1 ≤ v_max``. The peak speed is
    ``v_p = sqrt((2adΔp + d v0² + a v1²)/(a + d))``, capped at v_max with a cruise phase. Raises
    :class:`InfeasibleProfileError` when ``v_p < max(v0, v1)``: the target can only be met by
    overshooting and reversing. A request feasible up to rounding (Δp short of the distance of the
    speed change by less than ~1e-10 of the positions) gets that speed change, ending exactly at p1.
    """
    t0 = _check("t0", t0)
    p0, v0, p1, v1 = _validated(p0, v0, p1, v1, limits)
    vc, t1, tc, t3 = _forward_or_raise(p0, v0, p1, v1, limits)
    if vc == 0.0:  # at rest, there to rounding (p1 − p0 subnormal): the end is p1 all the same
        return PiecewiseProfile._from_knots((0.0,), (0.0,), [t0, t0], [p0, p1], [0.0, 0.0])
    return _assemble(t0, p0, v0, vc, v1, (t1, tc, t3), t0 + (t1 + tc + t3), p1, limits)


def fit_between(
    p0: float,
    v0: float,
    p1: float,
    v1: float,
    duration: float,
    limits: MotionLimits,
    *,
    t0: float = 0.0,
) -> PiecewiseProfile:
    """Forward profile from (p0, v0) to (p1, v1) (m, m/s) lasting exactly ``duration`` (s).

    The profile changes speed at a_max or d_max to a cruise speed v_c, cruises, and changes speed to
    v1: the total time decreases with v_c, so v_c follows in closed form from the duration in each of
    the four shapes (v_c above both end speeds, between them, or below both). Raises
    :class:`InfeasibleProfileError` when ``duration`` is outside [:func:`min_time`, :func:`max_time`]
    by more than rounding (relative to the durations and to the clock time ``t0``).
    """
    T = _check("duration", duration, nonnegative=True)
    t0 = _check("t0", t0)
    p0, v0, p1, v1 = _validated(p0, v0, p1, v1, limits)
    code, vc, t1, tc, t3, tmin, tmax = _fit_raw(t0, p0, v0, p1, v1, T, limits.a_max, limits.d_max, limits.v_max)
    if code == -1:
        raise _no_forward(p0, v0, p1, v1)
    if code == -2:
        raise InfeasibleProfileError(f"duration: {T:.12g} s is below the minimum {tmin:.12g} s")
    if code == -3:
        raise InfeasibleProfileError(f"duration: {T:.12g} s is above the maximum {tmax:.12g} s moving forward")
    t_end = t0 + T
    if code == 1:  # at rest, already there (to rounding): wait
        return PiecewiseProfile._from_knots((T,), (0.0,), [t0, t_end], [p0, p1], [0.0, 0.0])
    return _assemble(t0, p0, v0, vc, v1, (t1, tc, t3), t_end, p1, limits)


# --- jerk-limited profiles through Ruckig, and the planning functions that serve both kinds -------


#: Ruckig's result codes (0.19), by value: the Python binding's enum lacks some of them, and an
#: unknown code comes back as a ValueError from the binding's enum conversion.
_RUCKIG_CODES = {
    -1: "Error (no solution)",
    -100: "ErrorInvalidInput",
    -101: "ErrorTrajectoryDuration (the duration exceeds Ruckig's numerical limits)",
    -102: "ErrorPositionalLimits",
    -104: "ErrorZeroLimits",
    -110: "ErrorExecutionTimeCalculation",
    -111: "ErrorSynchronizationCalculation",
}
#: Codes that mean "no such motion" (the request is infeasible); any other failure is a ProfileError.
_RUCKIG_INFEASIBLE = (-1, -100, -102, -110, -111)
#: Ruckig refuses trajectories longer than ~7.6e3 of its time units; problems are solved in a time
#: unit in which they last about 1 (see :func:`_solve_jerk`), and re-solved in a longer unit on -101.
_RUCKIG_RETRIES = 4


def _ruckig_call(inp: InputParameter, traj: Trajectory) -> int:
    """Ruckig's result code (0: a trajectory was computed)."""
    try:
        res = Ruckig(1).calculate(inp, traj)
    except RuckigError:
        return -1
    except ValueError as exc:  # "-101 is not a valid Result": a code the binding's enum does not know
        m = re.match(r"\s*(-?\d+)", str(exc))
        return int(m.group(1)) if m else -1
    code = int(res.value)
    return 0 if code in (0, 1) else code


def _time_estimate(v0: float, a0: float, dp: float, v1: float, a1: float, limits: MotionLimits) -> float:
    """A rough duration (s) of a jerk-limited forward motion, to choose the unit of time Ruckig works
    in: the larger of the trapezoid's minimum time and the time of a motion at the jerk limit alone
    (over ``dp`` m: ``4 (dp / 2j)^(1/3)``; for the speed change: ``2 sqrt(Δv / j)``), plus the time
    to bring the accelerations to zero. Only its order of magnitude matters."""
    a, d, vmax, j = limits.a_max, limits.d_max, limits.v_max, limits.j_max
    t = _min_time_raw(0.0, min(v0, vmax), dp, min(v1, vmax), a, d, vmax) if dp >= 0.0 else _INF
    if not t < _INF:
        t = v0 / d + v1 / a
    tj = 4.0 * (abs(dp) / (2.0 * j)) ** (1.0 / 3.0) + 2.0 * _sqrt(abs(v1 - v0) / j)
    return (t if t > tj else tj) + (abs(a0) + abs(a1)) / j


def _rounding_to_rest(v: float, acc: float, limits: MotionLimits) -> tuple[float, float]:
    """(v, a) with a speed or acceleration that is rounding (≤ 1e-12 of its limit) made exactly 0:
    a reference braked to rest carries ~1e-23 m/s, which Ruckig would treat as motion to undo."""
    if abs(v) <= 1e-12 * limits.v_max:
        v = 0.0
    if abs(acc) <= 1e-12 * min(limits.a_max, limits.d_max):
        acc = 0.0
    return v, acc


def _solve_jerk(
    v0: float, a0: float, dp: float, v1: float, a1: float, limits: MotionLimits,
    duration: float | None = None, *, velocity_only: bool = False,
) -> tuple[int, list[float], list[float], list[float], float]:
    """Solve a jerk-limited forward motion with Ruckig in scaled units.

    The problem "go ``dp`` (m) from (v0, a0) to (v1, a1) within (v_max, a_max, d_max, j_max), lasting
    at least ``duration`` (s)" is, in the time unit λ (s) and the length unit μ (m), the problem
    "go dp/μ from (v0 λ/μ, a0 λ²/μ) to (v1 λ/μ, a1 λ²/μ) within (v_max λ/μ, a_max λ²/μ, d_max λ²/μ,
    j_max λ³/μ), lasting at least duration/λ": λ is the motion's (estimated) duration and μ its
    length, so Ruckig, whose tolerances are absolute and whose durations are bounded (~7.6e3), sees
    a motion of about unit length and duration. ``velocity_only``: reach (v1, a1) anywhere (the
    velocity interface), ``dp`` ignored.

    Returns ``(code, durations (s), accelerations (m/s²), jerks (m/s³), total duration (s))``; code 0
    on success, else Ruckig's result code (:data:`_RUCKIG_CODES`).
    """
    v0, a0 = _rounding_to_rest(v0, a0, limits)
    v1, a1 = _rounding_to_rest(v1, a1, limits)
    if v0 == 0.0 and a0 == 0.0 and v1 == 0.0 and a1 == 0.0 and (velocity_only or dp == 0.0):
        return 0, [], [], [], 0.0  # at rest, already there
    est = _time_estimate(v0, a0, 0.0 if velocity_only else dp, v1, a1, limits)
    lam = est if duration is None or duration < est else duration
    if not lam > 0.0:
        lam = 1.0
    code, rescaled = -101, False
    for _ in range(_RUCKIG_RETRIES):
        mu = (v0 + v1) * lam + (abs(a0) + abs(a1)) * lam * lam
        if not velocity_only:
            mu = max(mu, abs(dp))
        if not mu > 0.0:
            mu = 1.0
        sv, sa = lam / mu, lam * lam / mu
        sj = sa * lam
        inp = InputParameter(1)
        if velocity_only:
            inp.control_interface = ControlInterface.Velocity
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v0 * sv], [a0 * sa]
        inp.target_position = [0.0 if velocity_only else dp / mu]
        inp.target_velocity, inp.target_acceleration = [v1 * sv], [a1 * sa]
        inp.max_velocity = [max(limits.v_max, v0) * sv if velocity_only else limits.v_max * sv]
        inp.min_velocity = [0.0] if not velocity_only else [-max(limits.v_max, v0) * sv]
        inp.max_acceleration, inp.min_acceleration = [limits.a_max * sa], [-limits.d_max * sa]
        inp.max_jerk = [limits.j_max * sj]
        if duration is not None:
            inp.minimum_duration = duration / lam
        traj = Trajectory(1)
        code = _ruckig_call(inp, traj)
        if code == -101:  # too long in this unit: a longer one
            lam *= 1e3
            continue
        if code != 0:
            return code, [], [], [], _INF
        scaled = traj.duration
        if rescaled or (duration is not None and scaled < 1e2) or 1e-2 <= scaled <= 1e2 or scaled <= 0.0:
            break
        lam *= scaled  # the estimate was far off: once more in the motion's own time unit
        rescaled = True
    else:
        return code, [], [], [], _INF
    prof = traj.profiles[0][0]
    durations: list[float] = []
    accels: list[float] = []
    jerks: list[float] = []
    ia, ij = mu / (lam * lam), mu / (lam * lam * lam)
    parts = [(prof.brake.t, prof.brake.a, prof.brake.j)] if prof.brake.duration > 0 else []
    parts.append((prof.t, prof.a, prof.j))
    for ts, accs, js in parts:
        for i, dt in enumerate(ts):
            if dt > 0:
                durations.append(dt * lam)
                accels.append(accs[i] * ia)
                jerks.append(js[i] * ij)
    return 0, durations, accels, jerks, traj.duration * lam


def _ruckig_failure(code: int, what: str) -> ProfileError:
    name = _RUCKIG_CODES.get(code, "unknown result")
    if code in _RUCKIG_INFEASIBLE:
        return InfeasibleProfileError(f"no jerk-limited forward motion {what} (Ruckig {code}: {name})")
    return ProfileError(f"jerk-limited motion {what}: Ruckig failed with code {code} ({name})")


def _ruckig(
    t0: float, p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, limits: MotionLimits,
    duration: float | None = None,
) -> PiecewiseProfile:
    dp = p1 - p0
    what = f"from (p={p0:.6g}, v={v0:.6g}, a={a0:.6g}) to (p={p1:.6g}, v={v1:.6g}, a={a1:.6g})"
    if duration is not None and dp == 0.0 and _rounding_to_rest(v0, a0, limits) == _rounding_to_rest(v1, a1, limits) == (0.0, 0.0):
        # at rest, already there: wait (Ruckig would return an empty motion)
        return PiecewiseProfile._from_knots((duration,), (0.0,), [t0, t0 + duration], [p0, p1], [0.0, 0.0], (0.0,))
    code, durations, accels, jerks, total = _solve_jerk(v0, a0, dp, v1, a1, limits, duration)
    if code != 0:
        raise _ruckig_failure(code, what)
    if duration is not None and abs(total - duration) > 1e-9 * max(duration, total):
        raise InfeasibleProfileError(
            f"duration: no jerk-limited forward motion lasts exactly {duration:.9g} s (shortest {total:.9g} s)"
        )
    prof = PiecewiseProfile(t0, p0, v0, tuple(durations), tuple(accels), tuple(jerks))
    # the end state is the target to Ruckig's precision; the rounding is left at the last knot
    kp, kv = prof._kp, prof._kv
    scale = max(abs(dp), abs(p0), abs(p1))
    if abs(kp[-1] - p1) <= 1e-6 * scale and abs(kv[-1] - v1) <= 1e-6 * max(v0, v1, prof.peak_speed):
        kp[-1], kv[-1] = p1, v1
    return prof


def _ramp(v: float, A: float, j: float) -> tuple[float, float, float]:
    """The jerk-limited speed change 0 → v (m/s) with acceleration limit A (m/s²) and jerk j (m/s³):
    (peak acceleration (m/s²), jerk-phase length (s), constant-acceleration length (s)). Its
    duration is 2 × jerk phase + constant phase, its distance v × duration / 2 (the speed curve is
    symmetric about its middle)."""
    if v * j >= A * A:
        return A, A / j, v / A - A / j
    tj = _sqrt(v / j)
    return v / tj if tj > 0.0 else 0.0, tj, 0.0


def _rest_to_rest_jerk(D: float, limits: MotionLimits, T: float | None) -> tuple[float, tuple, tuple, tuple]:
    """The jerk-limited rest-to-rest motion over ``D`` (m) in closed form: a jerk-limited speed
    change to v_c at (a_max, j_max), a cruise, a change to rest at (d_max, j_max). Its length
    ``T(v_c) = t_a + t_c + t_d`` and distance ``v_c (T − (t_a + t_d)/2)`` are monotone in v_c, so
    v_c follows by bisection: the largest v_c ≤ v_max without a negative cruise (``T=None``: minimum
    time), or the one whose cruise makes the motion last ``T`` (s). The robust twin of Ruckig, used
    where its precision or duration range gives out. Returns (duration, durations, accels, jerks)."""
    a, d, vmax, j = limits.a_max, limits.d_max, limits.v_max, limits.j_max

    def ramps(v: float) -> tuple[float, float]:
        _, ja, ca = _ramp(v, a, j)
        _, jd, cd = _ramp(v, d, j)
        return 2.0 * ja + ca, 2.0 * jd + cd

    def too_fast(v: float) -> bool:
        ta, td = ramps(v)
        if T is None:  # minimum time: the ramps alone cover more than D
            return v * (ta + td) * 0.5 > D
        return ta + td > T or v * (T - 0.5 * (ta + td)) > D

    lo, hi = 0.0, vmax
    if too_fast(hi):
        for _ in range(2100):  # bisection to the last bit (subnormal speeds included)
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:
                break
            if too_fast(mid):
                hi = mid
            else:
                lo = mid
        vc = lo
    else:
        vc = hi
    ta, td = ramps(vc)
    if T is None:
        tc = (D - vc * (ta + td) * 0.5) / vc if vc > 0.0 else 0.0
        T = ta + td + (tc if tc > 0.0 else 0.0)
    tc = T - ta - td
    if tc < 0.0:
        tc = 0.0
    pa, ja, ca = _ramp(vc, a, j)
    pd, jd, cd = _ramp(vc, d, j)
    phases = [
        (ja, 0.0, j), (ca, pa, 0.0), (ja, pa, -j), (tc, 0.0, 0.0), (jd, 0.0, -j), (cd, -pd, 0.0), (jd, -pd, j),
    ]
    phases = [p for p in phases if p[0] > 0.0] or [(T, 0.0, 0.0)]
    return T, tuple(p[0] for p in phases), tuple(p[1] for p in phases), tuple(p[2] for p in phases)


def plan_rest_to_rest(
    distance: float, limits: MotionLimits, duration: float | None = None, *, t0: float = 0.0, p0: float = 0.0
) -> PiecewiseProfile:
    """Rest-to-rest profile over ``distance`` (m), time-optimal or lasting ``duration`` (s): the
    trapezoid of :func:`rest_to_rest`, or with ``limits.j_max`` the jerk-limited profile of Ruckig
    (``minimum_duration``), or where Ruckig cannot compute it (a motion whose speed changes are below
    its precision next to its cruise) the same motion in closed form."""
    if not limits.jerk_limited:
        return rest_to_rest(distance, limits, duration, t0=t0, p0=p0)
    D = _check("distance", distance, nonnegative=True)
    t0 = _check("t0", t0)
    p0 = _check("p0", p0)
    if duration is not None:
        T = _check("duration", duration, positive=True)
        tm = plan_t_min(D, limits)
        if T < tm - _FEAS_TOL * tm:
            raise InfeasibleProfileError(f"duration: {T:.6g} s is below t_min = {tm:.6g} s for {D:.6g} m")
        duration = max(T, tm)
    if D == 0.0:
        T = 0.0 if duration is None else duration
        return PiecewiseProfile._from_knots((T,), (0.0,), [t0, t0 + T], [p0, p0], [0.0, 0.0], (0.0,))
    try:
        return _ruckig(t0, p0, 0.0, 0.0, p0 + D, 0.0, 0.0, limits, duration)
    except ProfileError:
        pass
    _, durations, accels, jerks = _rest_to_rest_jerk(D, limits, duration)
    prof = PiecewiseProfile(t0, p0, 0.0, durations, accels, jerks)
    kp, kv = prof._kp, prof._kv
    if abs(kp[-1] - (p0 + D)) > 1e-9 * max(D, abs(p0)) or abs(kv[-1]) > 1e-9 * prof.peak_speed:
        raise ProfileError(  # pragma: no cover - a bug, not an input problem
            f"distance: the jerk-limited motion over {D:.6g} m ends at {kp[-1] - p0:.12g} m, speed {kv[-1]:.3g} m/s"
        )
    kp[-1], kv[-1] = p0 + D, 0.0  # the rounding of the phases is left at the last knot
    return prof


def plan_t_min(distance: float, limits: MotionLimits) -> float:
    """Shortest rest-to-rest time (s) over ``distance`` (m): :func:`t_min`, or with j_max Ruckig's
    (in closed form where Ruckig cannot compute it)."""
    if not limits.jerk_limited:
        return t_min(distance, limits)
    D = _check("distance", distance, nonnegative=True)
    if D == 0.0:
        return 0.0
    code, _, _, _, total = _solve_jerk(0.0, 0.0, D, 0.0, 0.0, limits)
    return total if code == 0 else _rest_to_rest_jerk(D, limits, None)[0]


def plan_between(
    t0: float, p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, limits: MotionLimits,
    duration: float | None = None,
) -> PiecewiseProfile:
    """Forward motion from (p0, v0, a0) at ``t0`` to (p1, v1, a1) (m, m/s, m/s²), in minimum time or
    lasting exactly ``duration`` (s). Trapezoids ignore the accelerations (they may jump)."""
    if not limits.jerk_limited:
        if duration is None:
            return time_optimal(p0, v0, p1, v1, limits, t0=t0)
        return fit_between(p0, v0, p1, v1, duration, limits, t0=t0)
    return _ruckig(t0, p0, v0, a0, p1, v1, a1, limits, duration)


def plan_min_time(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, limits: MotionLimits) -> float:
    """Duration (s) of :func:`plan_between` in minimum time; ``inf`` when there is no forward motion."""
    if not limits.jerk_limited:
        return _min_time_raw(p0, min(v0, limits.v_max), p1, min(v1, limits.v_max), limits.a_max, limits.d_max, limits.v_max)
    code, _, _, _, total = _solve_jerk(v0, a0, p1 - p0, v1, a1, limits)
    return total if code == 0 else _INF


def exact_feasible(
    p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, duration: float, limits: MotionLimits
) -> bool:
    """Whether a forward motion reaches (p1, v1, a1) from (p0, v0, a0) in exactly ``duration`` (s)."""
    if not limits.jerk_limited:
        tmin = _min_time_raw(p0, v0, p1, v1, limits.a_max, limits.d_max, limits.v_max)
        if tmin == _INF:
            return False
        slack = _FEAS_TOL * max(duration, tmin)
        return tmin - slack <= duration <= _max_time_raw(p0, v0, p1, v1, limits.a_max, limits.d_max) + slack
    duration = max(duration, 0.0)
    if p1 == p0 and _rounding_to_rest(v0, a0, limits) == _rounding_to_rest(v1, a1, limits) == (0.0, 0.0):
        return True  # at rest, already there: a wait of any length
    code, _, _, _, total = _solve_jerk(v0, a0, p1 - p0, v1, a1, limits, duration)
    return code == 0 and abs(total - duration) <= 1e-9 * max(duration, total)


def plan_stop(t0: float, p0: float, v0: float, a0: float, limits: MotionLimits) -> PiecewiseProfile:
    """Brake to rest from (p0, v0, a0) (m, m/s, m/s²) at ``t0`` (s): at d_max (trapezoid), or
    jerk-limited (Ruckig's velocity interface) — then hold."""
    v0 = max(v0, 0.0)
    if not limits.jerk_limited:
        return PiecewiseProfile(t0, p0, v0, (v0 / limits.d_max,), (-limits.d_max,))
    if v0 == 0.0 and a0 == 0.0:
        return PiecewiseProfile(t0, p0, 0.0, (), (), ())
    code, durations, accels, jerks, _ = _solve_jerk(v0, a0, 0.0, 0.0, 0.0, limits, velocity_only=True)
    if code != 0:
        raise _ruckig_failure(code, f"to rest from (v={v0:.6g}, a={a0:.6g})")
    return PiecewiseProfile(t0, p0, v0, tuple(durations), tuple(accels), tuple(jerks))
