"""Delay and trajectory reconfiguration (the *reconfiguration* block of Fig. 3).

* :func:`delay` — δ(t) = t − s_nom⁻¹(s(t)): how long ago the nominal plan was where the robot is.
* :func:`stop` — the reference decelerates at d_max to rest and holds there (an obstacle blocks).
* :func:`replan` — when the way is clear again, a new reference from the current reference state
  (s, ṡ), by one of the :data:`POLICIES`:

  ``catch-up`` (the paper's)
      reach the nominal reference (position *and* speed) as early as possible at up to v_max, then
      follow it; when no rendezvous exists before the current mission's nominal end, reach the
      mission's goal in minimum time and catch up in the next mission against its own nominal.
  ``deadline``
      re-fit the rest of the mission to end at rest at its nominal end time, or in minimum time when
      that is impossible (then the next mission re-fits to its own nominal end).
  ``none``
      finish the mission with its planned profile shape (accelerate to its planned cruise speed,
      decelerate at d_max) and shift the rest of the plan by the delay: the baseline.

Every re-planned piece keeps 0 ≤ ṡ ≤ v_max, −d_max ≤ s̈ ≤ a_max, and ends each mission at rest.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.kernel.trapezoid import AT_GOAL as _AT_GOAL
from mecanum.kernel.trapezoid import RENDEZVOUS_TOL as _RENDEZVOUS_TOL
from mecanum.kernel.trapezoid import ROUND_TOL as _ROUND_TOL
from mecanum.model.missions import NominalPlan
from mecanum.model.profiles import (
    InfeasibleProfileError,
    MotionLimits,
    PiecewiseProfile,
    ProfileError,
    exact_feasible,
    plan_between,
    plan_min_time,
    plan_stop,
)

__all__ = [
    "Policy",
    "POLICIES",
    "delay",
    "stop",
    "replan",
    "earliest_rendezvous",
    "replan_arrays",
    "compiled",
    "chain",
]

Array = NDArray[np.float64]
Policy = Literal["catch-up", "deadline", "none"]
#: The reconfiguration policies, the paper's first.
POLICIES: tuple[Policy, ...] = ("catch-up", "deadline", "none")


def policy_problem(policy: object) -> str | None:
    """None when ``policy`` is one of :data:`POLICIES`, else what it must be (``"must be one of
    catch-up, deadline, none"``), for the caller to name the field and repeat the value: the one
    check of a single robot's policy."""
    return None if isinstance(policy, str) and policy in POLICIES else f"must be one of {', '.join(POLICIES)}"
#: The policies' codes in the compiled re-planning.
POLICY_CODE = {"catch-up": 0, "deadline": 1, "none": 2}



def delay(nominal: PiecewiseProfile, t: ArrayLike, progress: ArrayLike) -> Array:
    """δ = t − s_nom⁻¹(s) (s) for times ``t`` (s) and progress values ``progress`` (m).

    Where the nominal waits at ``s`` (at a station) s_nom⁻¹(s) is an interval and δ is the distance
    from t to it: 0 inside, positive when late, negative when early. At the end of the path the
    nominal's time is its arrival there, so a late arrival keeps its delay.
    """
    from mecanum.kernel.loop import delays  # numba is loaded on first use, not on import

    tt, q = np.broadcast_arrays(np.asarray(t, dtype=float), np.asarray(progress, dtype=float))
    out = np.empty(tt.size)
    delays(nominal.knots, nominal.rests_at_end, np.ascontiguousarray(tt.reshape(-1)), np.ascontiguousarray(q.reshape(-1)), out)
    return out.reshape(tt.shape)


def chain(pieces: list[PiecewiseProfile]) -> PiecewiseProfile:
    """Join consecutive profiles (each starting where and when the previous one ends) into one."""
    return PiecewiseProfile.join(pieces)


def stop(progress: PiecewiseProfile, t: float, limits: MotionLimits) -> PiecewiseProfile:
    """``progress`` up to ``t`` (s), then a stop — at d_max, or jerk-limited — and rest (m along the path).

    Trapezoids by the compiled :func:`mecanum.kernel.replan.stop_knots`; jerk-limited here (Ruckig)."""
    if progress.jerks is None and not limits.jerk_limited:
        t = float(t)
        if not t >= progress.t0:
            raise ProfileError(f"t: {t} is before the profile's start {progress.t0}")
        from mecanum.kernel.replan import stop_knots  # numba is loaded on first use, not on import

        out = np.empty((6, progress.rows.shape[1] + 2))
        m = stop_knots(progress.rows, np.array(progress.durations, dtype=float), t, limits.d_max, out)
        if m < 0:  # pragma: no cover - a bug, not an input problem
            raise RuntimeError(f"stopping produced a discontinuous reference at t = {t:g} s")
        return profile_from_knots(out, m)
    s, v, a = progress.state3(t)
    return progress.splice(plan_stop(t, s, v, a, limits))


def profile_from_knots(out: np.ndarray, m: int) -> PiecewiseProfile:
    """The trapezoid profile whose m knots are in rows 0–4 of ``out`` (times, positions, speeds,
    accelerations, jerks) and its phase durations in row 5 (s): the compiled planners' results as
    profiles, their knot rows kept for the loop."""
    kt, kp, kv = out[0, :m].tolist(), out[1, :m].tolist(), out[2, :m].tolist()
    new = PiecewiseProfile._from_knots(tuple(out[5, : m - 1].tolist()), tuple(out[3, : m - 1].tolist()), kt, kp, kv)
    if m >= 2:  # a row without phases has two knots: PiecewiseProfile.rows builds that one
        rows = out[:5, :m].copy()
        rows[3, m - 1] = 0.0
        rows[4] = 0.0
        new.__dict__["rows"] = rows
    return new


def earliest_rendezvous(
    t0: float,
    s0: float,
    v0: float,
    nominal: PiecewiseProfile,
    t_lo: float,
    t_hi: float,
    limits: MotionLimits,
    *,
    tol: float = _RENDEZVOUS_TOL,
    a0: float = 0.0,
) -> float | None:
    """Earliest time t in [t_lo, t_hi] (s) at which a forward motion from (s0, v0) at ``t0`` can be
    exactly in the nominal state (s_nom(t), ṡ_nom(t)); ``None`` if there is none. With jerk limits
    the acceleration a0 (m/s²) counts too and the nominal's acceleration must be met as well.

    Feasibility of a rendezvous at t means ``min_time ≤ t − t0 ≤ max_time`` to that state, to
    rounding (``_ROUND_TOL`` relative to the clock time and the durations; fit_between, which plans
    the rendezvous, tolerates more). It is
    monotone in t as long as the nominal moves forward (once met, the nominal can be ridden along),
    so the earliest time is bracketed and narrowed to ``tol`` seconds: by regula falsi (Illinois) on
    g(t) = t − t0 − min_time(t) while g is continuous, else by bisection.
    """
    a, d, vmax = limits.a_max, limits.d_max, limits.v_max
    t_lo = max(t_lo, t0)
    if t_hi < t_lo:
        return None
    if limits.jerk_limited:
        return _rendezvous_by_bisection(t0, s0, v0, a0, nominal, t_lo, t_hi, limits, tol)
    from mecanum.kernel.replan import rendezvous  # numba is loaded on first use, not on import

    found = rendezvous(float(t0), float(s0), float(v0), nominal.rows, float(t_lo), float(t_hi), a, d, vmax, float(tol))
    return None if math.isnan(found) else float(found)


def _rendezvous_by_bisection(
    t0: float, s0: float, v0: float, a0: float, nominal: PiecewiseProfile, t_lo: float, t_hi: float,
    limits: MotionLimits, tol: float,
) -> float | None:
    """Earliest exact rendezvous (position, speed, acceleration) under jerk limits, by bisection."""

    def ok(t: float) -> bool:
        p, w, acc = nominal.state3(t)
        return exact_feasible(s0, v0, a0, p, min(max(w, 0.0), limits.v_max), acc, t - t0, limits)

    if not ok(t_hi):
        return None
    if ok(t_lo):
        return t_lo
    lo, hi = t_lo, t_hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:  # the clock's resolution (at t ~ 1e7 s, ~2e-9 s > tol): done
            break
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def mission_at(nominal: NominalPlan, s: float, v: float = 0.0) -> int | None:
    """Index of the mission still to be completed at progress ``s`` (m) and speed ``v`` (m/s); None
    when all are done. A mission is done once its goal is reached at rest: a reference still braking
    into the goal, however close to it, has to be brought to rest there (missions end at rest)."""
    for pm in nominal.missions:
        tol = _AT_GOAL * max(1.0, abs(pm.s_end))
        if s < pm.s_end - tol or (v > 0.0 and s <= pm.s_end + tol):
            return pm.index
    return None


def _to_goal(t: float, s: float, v: float, a: float, goal: float, limits: MotionLimits) -> PiecewiseProfile:
    """Minimum-time forward profile to rest at ``goal`` (m)."""
    return plan_between(t, s, v, a, max(goal, s), 0.0, 0.0, limits)


def replan(
    policy: Policy,
    progress: PiecewiseProfile,
    t: float,
    nominal: NominalPlan,
    limits: MotionLimits | None = None,
    arrays=None,  # type: ignore[no-untyped-def]
) -> PiecewiseProfile:
    """``progress`` up to ``t`` (s), then the policy's new reference from the state there.

    Parameters
    ----------
    policy : {"catch-up", "deadline", "none"}
    progress : PiecewiseProfile
        The reference's current progress profile s(t) (m).
    t : float
        Re-planning time (s).
    nominal : NominalPlan
        The plan whose schedule is to be met.
    limits : MotionLimits, optional
        Limits of the new reference (default: each mission's planned limits, which include the
        wheel-speed limit for its direction).
    arrays : ReplanArrays, optional
        :func:`replan_arrays` of ``nominal``, built once by a caller that re-plans often.

    Trapezoid references are re-planned by the compiled :func:`mecanum.kernel.replan.replan_knots`
    (the same flow on knot arrays), jerk-limited ones here with Ruckig's pieces.
    """
    if (problem := policy_problem(policy)) is not None:
        raise ValueError(f"policy: {problem}, got {policy!r}")
    if compiled(progress, nominal, limits):
        return _replan_compiled(policy, progress, t, nominal, limits, arrays)
    return _replan_flow(policy, progress, t, nominal, limits)


def compiled(progress: PiecewiseProfile, nominal: NominalPlan, limits: MotionLimits | None = None) -> bool:
    """Whether :func:`replan` of ``progress`` against ``nominal`` (with ``limits``, default the
    missions') runs compiled: reference, nominal and limits all trapezoids."""
    return progress.jerks is None and nominal.progress.jerks is None and not (
        nominal.limits if limits is None else limits).jerk_limited


def replan_arrays(nominal: NominalPlan):  # type: ignore[no-untyped-def]
    """The nominal plan as the compiled re-planning reads it
    (:class:`mecanum.kernel.replan.ReplanArrays`), to build once and pass to :func:`replan`."""
    from mecanum.kernel.replan import ReplanArrays  # numba is loaded on first use, not on import

    return ReplanArrays(
        nominal.progress.rows, np.array(nominal.progress.durations, dtype=float),
        np.array([(pm.planned_start, pm.planned_end, pm.s_end, pm.cruise_speed, pm.limits.a_max, pm.limits.d_max,
                   pm.limits.v_max) for pm in nominal.missions], dtype=float).T.copy(),
    )


def _replan_compiled(
    policy: Policy, progress: PiecewiseProfile, t: float, nominal: NominalPlan, limits: MotionLimits | None, arrays,
) -> PiecewiseProfile:
    """:func:`replan` of a trapezoid reference, by :func:`mecanum.kernel.replan.replan_knots`."""
    from mecanum.kernel.replan import capacity, replan_knots

    t = float(t)
    if not t >= progress.t0:
        raise ProfileError(f"t: {t} is before the profile's start {progress.t0}")
    ms = replan_arrays(nominal) if arrays is None else arrays
    cur = progress.rows
    out = np.empty((6, capacity(cur.shape[1], ms.nominal.shape[1], ms.missions.shape[1])))
    info = np.zeros(8)
    nan = math.nan
    a, d, v = (nan, nan, nan) if limits is None else (limits.a_max, limits.d_max, limits.v_max)
    m = replan_knots(POLICY_CODE[policy], cur, np.array(progress.durations, dtype=float), t, ms, a, d, v, out, info)
    if m < 0:
        raise replan_error(m, info, t)
    return profile_from_knots(out, m)


def replan_error(code: int, info: np.ndarray, t: float) -> Exception:
    """The exception for a failed compiled re-plan at ``t`` (s): its code and request ``info``
    (:func:`mecanum.kernel.replan.replan_knots`)."""
    s0, v0, p1, v1, T, tmin, tmax = info[:7].tolist()
    if code == -1:
        return InfeasibleProfileError(
            f"cannot go from (p={s0:.12g}, v={v0:.12g}) to (p={p1:.12g}, v={v1:.12g}) moving forward: "
            f"the distance {p1 - s0:.12g} m is too short for the speed change")
    if code == -2:
        return InfeasibleProfileError(f"duration: {T:.12g} s is below the minimum {tmin:.12g} s")
    if code == -3:
        return InfeasibleProfileError(f"duration: {T:.12g} s is above the maximum {tmax:.12g} s moving forward")
    # an override v_max below the reference's speed at t, or a bug: not an input the engine makes
    return RuntimeError(f"re-planning produced a discontinuous reference at t = {t:g} s")


def _replan_flow(
    policy: Policy, progress: PiecewiseProfile, t: float, nominal: NominalPlan, limits: MotionLimits | None,
) -> PiecewiseProfile:
    """:func:`replan` on profile objects: jerk-limited references (Ruckig's pieces)."""
    override = limits
    s, v, a = progress.state3(t)
    v = max(v, 0.0)
    pieces = [PiecewiseProfile(t, s, v, (), ())]
    i = mission_at(nominal, s, v)
    ref = nominal.progress
    while i is not None:
        pm = nominal.missions[i]
        limits = pm.limits if override is None else override
        v = min(v, limits.v_max)
        if policy == "catch-up":
            t_star = earliest_rendezvous(t, s, v, ref, pm.planned_start, pm.planned_end, limits, a0=a)
            if t_star is not None:
                p, w, acc = ref.state3(t_star)
                pieces.append(plan_between(t, s, v, a, p, min(max(w, 0.0), limits.v_max), acc, limits, t_star - t))
                pieces.append(ref.tail(t_star))
                break
            leg = _to_goal(t, s, v, a, pm.s_end, limits)
        elif policy == "deadline":
            available = max(pm.planned_end - t, 0.0)  # the clock can be a rounding past the end
            goal = max(pm.s_end, s)
            tmin = plan_min_time(s, v, a, goal, 0.0, 0.0, limits)
            on_time = t <= pm.planned_end + _ROUND_TOL * max(abs(t), 1.0)  # else the deadline is past
            if on_time and available >= tmin - _ROUND_TOL * max(abs(t), available, tmin) and (
                not limits.jerk_limited or exact_feasible(s, v, a, goal, 0.0, 0.0, available, limits)
            ):
                pieces.append(plan_between(t, s, v, a, goal, 0.0, 0.0, limits, available))
                pieces.append(ref.tail(pm.planned_end))
                break
            leg = _to_goal(t, s, v, a, pm.s_end, limits)
        else:  # none: the planned shape, shifted
            shape = replace(limits, v_max=max(pm.cruise_speed, v))
            leg = _to_goal(t, s, v, a, pm.s_end, shape)
            pieces.append(leg)
            pieces.append(ref.tail(pm.planned_end).shifted(leg.t_end - pm.planned_end))
            break
        pieces.append(leg)
        t, s, v, a = leg.t_end, pm.s_end, 0.0, 0.0
        i = i + 1 if i + 1 < len(nominal.missions) else None
    try:
        return chain([progress.head(pieces[0].t0)] + pieces[1:])  # pieces[0]: the empty start at (t, s, ṡ)
    except ProfileError as exc:  # pragma: no cover - a bug, not an input problem
        raise RuntimeError(f"re-planning produced a discontinuous reference: {exc}") from exc

