"""The trapezoid's closed forms on plain floats, and the tolerances every planner shares.

One source for two runtimes: :mod:`mecanum.model.profiles` calls these functions as Python (behind
its validated, typed API: ``min_time``, ``max_time``, ``time_optimal``, ``fit_between``) and
:mod:`mecanum.kernel.replan` compiles them as they are with numba. They take trusted floats (speeds
in ``[0, v_max]``, limits positive) and never raise: a failure is a code or ``inf``.

Units: s, m, m/s, m/s² throughout.
"""

from __future__ import annotations

import math

__all__ = [
    "FEAS_TOL", "ROUND_TOL", "AT_GOAL", "RENDEZVOUS_TOL", "JOIN_TOL",
    "dist_scale", "forward", "min_time_raw", "max_time_raw", "time_slack", "assemble_raw", "phases", "total", "fit_raw",
]

_INF = math.inf
_sqrt = math.sqrt

#: Relative tolerance of every feasibility check. A request that misses its limit by less than this
#: fraction of the scale of the quantities compared counts as feasible — it is feasible up to rounding
#: — and the profile built for it is clamped to be valid (no negative phase, no speed above v_max,
#: ending exactly at the target). The scales: for a distance, the positions and stopping distances
#: involved (p1 − p0 is rounded relative to |p0| and |p1|, not to itself); for a duration, the
#: durations and, where known, the clock time it starts at (a duration t* − t is rounded relative to
#: |t|). Rounding is ~1e-16 of these scales; a request off by more than ~1e-10 of them is refused.
FEAS_TOL = 1e-10
#: Relative slack (to the clock time and the durations compared) of the comparisons that choose
#: between two valid plans — is the rendezvous at t possible, is the deadline still reachable: a
#: few dozen ulps, rounding only, so that the rendezvous found is the earliest one to rounding, not
#: up to a tolerance. The planners refuse a request only beyond ``FEAS_TOL`` ≫ this, so whatever is
#: chosen there can be planned (reconfig, kernel_replan).
ROUND_TOL = 1e-14
#: Progress within which a position counts as a mission's goal, relative to the goal's (m).
AT_GOAL = 1e-9
#: Time (s) to which the earliest rendezvous is narrowed.
RENDEZVOUS_TOL = 1e-10
#: Relative gap (time, position, speed) allowed where two pieces of a profile meet (:meth:`PiecewiseProfile.join`).
JOIN_TOL = 1e-9


def dist_scale(p0: float, v0: float, p1: float, v1: float, a: float, d: float) -> float:
    """Scale (m) of a distance comparison: the positions (p1 − p0 is rounded relative to them) and
    the distances to stop from v0 and to start to v1."""
    return max(abs(p0), abs(p1), v0 * v0 / (2.0 * d) + v1 * v1 / (2.0 * a))


def forward(
    p0: float, v0: float, p1: float, v1: float, a: float, d: float, vmax: float
) -> tuple[float, float, float, float]:
    """``(v_c, t1, tc, t3)`` of the time-optimal forward profile (p0, v0) → (p1, v1) on trusted floats
    (0 ≤ v0, v1 ≤ vmax): peak speed, then the durations of the change to v_c, the cruise and the
    change to v1; v_c < 0 when no forward profile exists. (Plain floats: compiled as they are for
    the compiled re-planning, :mod:`mecanum.kernel.replan`.)

    The peak is ``v_p = sqrt((2adΔp + d v0² + a v1²)/(a + d))`` capped at vmax. Feasible means
    ``v_p ≥ max(v0, v1)``, i.e. Δp at least the distance of the speed change v0 → v1; a Δp short of
    it by rounding only (``(max² − v_p²)(a + d)/(2ad) ≤ FEAS_TOL × scale``) counts, with v_c = max(v0,
    v1): the speed changes at once, there is no cruise, and the builder ends the profile at p1.
    """
    dp = p1 - p0
    vp2 = (2.0 * a * d * dp + d * v0 * v0 + a * v1 * v1) / (a + d)
    vhi = v0 if v0 > v1 else v1
    if vp2 >= vhi * vhi:
        vc = _sqrt(vp2)
        if vc < vhi:  # rounding of the square root
            vc = vhi
        elif vc > vmax:
            vc = vmax
    elif (vhi * vhi - vp2) * (a + d) / (2.0 * a * d) <= FEAS_TOL * dist_scale(p0, v0, p1, v1, a, d):
        vc = vhi
    else:
        return -1.0, 0.0, 0.0, 0.0
    if vc == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    t1 = (vc - v0) / a if vc >= v0 else (v0 - vc) / d
    t3 = (v1 - vc) / a if v1 >= vc else (vc - v1) / d
    cruise = dp - 0.5 * (vc + v0) * t1 - 0.5 * (vc + v1) * t3
    return vc, t1, (cruise / vc if cruise > 0.0 else 0.0), t3


def min_time_raw(p0: float, v0: float, p1: float, v1: float, a: float, d: float, vmax: float) -> float:
    """:func:`~mecanum.model.profiles.min_time` on trusted floats (0 ≤ v0, v1 ≤ vmax); ``inf`` when no forward profile exists."""
    vc, t1, tc, t3 = forward(p0, v0, p1, v1, a, d, vmax)
    if vc < 0.0:
        return _INF
    return t1 + tc + t3


def max_time_raw(p0: float, v0: float, p1: float, v1: float, a: float, d: float) -> float:
    """:func:`~mecanum.model.profiles.max_time` on trusted floats of a request that has a forward profile."""
    stop0, start1 = v0 * v0 / (2.0 * d), v1 * v1 / (2.0 * a)
    spare = (p1 - p0) - stop0 - start1
    if spare >= 0.0 or -spare <= FEAS_TOL * max(abs(p0), abs(p1), stop0 + start1):
        return _INF  # it can stop on the way (to rounding) and wait
    c = 0.5 / a + 0.5 / d
    vm = min(_sqrt(-spare / c), v0, v1)
    return (v0 - vm) / d + (v1 - vm) / a


def time_slack(t0: float, T: float, tmin: float) -> float:
    """Slack (s) of a duration comparison: T is typically a difference of clock times near |t0|."""
    return FEAS_TOL * max(abs(t0), T, tmin)


def assemble_raw(
    t0: float, p0: float, v0: float, vc: float, v1: float, t1: float, tc: float, t3: float,
    t_end: float, p_end: float, a: float, d: float,
) -> tuple[float, float, float, float, float, float, float]:
    """The inner knots of the profile v0 → vc (at a or d), cruise at vc, vc → v1 with phase durations
    (t1, tc, t3), ending at (t_end, p_end): ``(ta, tb, pa, pb, tc, acc1, acc3)`` — the two inner
    knot times and positions, the cruise clamped to ≥ 0, the two speed changes' accelerations.

    The phases are clamped to fit: a cruise that would be negative is empty, and the knot times never
    pass ``t_end``; what the target and the phases disagree by is rounding, left at the last knot.
    (Plain floats: compiled as they are for :mod:`mecanum.kernel.replan`.)"""
    if tc < 0.0:
        tc = 0.0
    ta = t0 + t1
    if ta > t_end:
        ta = t_end
    tb = ta + tc
    if tb > t_end:
        tb = t_end
    pa = p0 + 0.5 * (v0 + vc) * t1
    pb = pa + vc * tc
    if pb > p_end:  # moving forward, no knot passes the end (rounding)
        pb = p_end
        if pa > p_end:
            pa = p_end
    return ta, tb, pa, pb, tc, (a if vc >= v0 else -d), (a if v1 >= vc else -d)


def phases(vc: float, v0: float, v1: float, a: float, d: float) -> tuple[float, float]:
    """Durations (s) of the two speed changes v0 → vc → v1 at a or d."""
    return (vc - v0) / a if vc >= v0 else (v0 - vc) / d, (v1 - vc) / a if v1 >= vc else (vc - v1) / d


def total(vc: float, dp: float, v0: float, v1: float, a: float, d: float) -> float:
    """Duration (s) of the profile v0 → vc → v1 over dp (m) with cruise speed vc (inf for vc ≤ 0)."""
    if vc <= 0:
        return _INF
    ta, tb = phases(vc, v0, v1, a, d)
    cruise = dp - 0.5 * (vc + v0) * ta - 0.5 * (vc + v1) * tb
    return ta + tb + (cruise / vc if cruise > 0.0 else 0.0)


def fit_raw(
    t0: float, p0: float, v0: float, p1: float, v1: float, T: float, a: float, d: float, vmax: float
) -> tuple[int, float, float, float, float, float, float]:
    """:func:`~mecanum.model.profiles.fit_between` on trusted floats: ``(code, vc, t1, tc, t3, tmin, tmax)``.

    code 0: the phases (t1, tc, t3) at cruise speed vc (for :func:`assemble_raw`); 1: at rest and
    already there, wait T; −1: no forward profile; −2: T below the minimum tmin; −3: T above the
    maximum tmax. (Plain floats: compiled as they are for :mod:`mecanum.kernel.replan`.)
    """
    vpk, t1, tc, t3 = forward(p0, v0, p1, v1, a, d, vmax)
    if vpk < 0.0:
        return -1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    tmin = t1 + tc + t3  # as min_time_raw computes it, so that re-planning agrees with this check
    slack = time_slack(t0, T, tmin)
    if T < tmin - slack:
        return -2, 0.0, 0.0, 0.0, 0.0, tmin, 0.0
    if vpk == 0.0:
        return 1, 0.0, 0.0, T, 0.0, tmin, 0.0
    if T <= tmin:  # time-optimal, squeezed into T if T is short of tmin by rounding
        return 0, vpk, t1, T - t1 - t3, t3, tmin, 0.0
    tmax = max_time_raw(p0, v0, p1, v1, a, d)
    if T > tmax + slack:
        return -3, 0.0, 0.0, 0.0, 0.0, tmin, tmax
    c = 1 / (2 * a) + 1 / (2 * d)
    dp = p1 - p0
    vhi, vlo = max(v0, v1), min(v0, v1)
    if T <= total(vhi, dp, v0, v1, a, d):
        # above both end speeds: c v² − (T + v0/a + v1/d) v + (Δp + v0²/(2a) + v1²/(2d)) = 0, smaller root
        B = T + v0 / a + v1 / d
        C = dp + v0 * v0 / (2 * a) + v1 * v1 / (2 * d)
        vc = 2 * C / (B + _sqrt(max(B * B - 4 * c * C, 0.0)))
        vc = min(max(vc, vhi), vpk)
    elif T <= total(vlo, dp, v0, v1, a, d):  # total(0) is inf: with an end at rest this shape covers every longer time
        # between the end speeds: the time is linear in 1/v_c
        if v0 >= v1:
            vc = (dp - (v0 * v0 - v1 * v1) / (2 * d)) / (T - (v0 - v1) / d)
        else:
            vc = (dp - (v1 * v1 - v0 * v0) / (2 * a)) / (T - (v1 - v0) / a)
        vc = min(max(vc, vlo), vhi)
    else:
        # below both end speeds: c v² + (T − v0/d − v1/a) v − (Δp − v0²/(2d) − v1²/(2a)) = 0
        b = T - v0 / d - v1 / a
        C = dp - v0 * v0 / (2 * d) - v1 * v1 / (2 * a)
        disc = _sqrt(max(b * b + 4 * c * C, 0.0))
        vc = 2 * C / (b + disc) if b > 0 else (disc - b) / (2 * c)
        vc = min(max(vc, 0.0), vlo)
    if vc < 0.0:
        vc = 0.0
    ta, tb = phases(vc, v0, v1, a, d)  # vc = 0: stop, wait, start again — the wait takes up the spare time
    return 0, vc, ta, T - ta - tb, tb, tmin, tmax
