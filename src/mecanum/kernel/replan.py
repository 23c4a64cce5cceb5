"""Compiled re-planning of trapezoid references (numba): the reconfiguration block's policies on knots.

:func:`mecanum.reconfig.policies.replan` and :func:`mecanum.reconfig.policies.earliest_rendezvous` run here for
trapezoid limits (jerk-limited profiles are planned by Ruckig, in Python). The flow is the one
:mod:`mecanum.reconfig.policies` documents — the reference up to t, then per mission: the earliest
rendezvous with the nominal (catch-up), a fit to the mission's nominal end (deadline) or the
planned shape shifted (none), else a minimum-time leg to the mission's goal — written on knot
arrays (:class:`~mecanum.kernel.loop.Knots`, one row) instead of profile objects.

The equations are not written again: the trapezoid's closed forms of :mod:`mecanum.kernel.trapezoid`
(``forward``, ``fit_raw``, ``assemble_raw``, ``min_time_raw``, ``max_time_raw``, which
:mod:`mecanum.model.profiles` runs as Python) are plain-float functions compiled here as they are, and the reference is
evaluated by the compiled loop's own :func:`mecanum.kernel.loop._profile`.

A call that fails returns a negative code (−1 no forward profile, −2 a duration below the minimum,
−3 above the maximum, −4 a discontinuous reference) and the failing request in ``info``;
:func:`mecanum.reconfig.policies.replan_error` turns them into the exception.

Units: s, m, m/s, m/s² throughout.
"""

from __future__ import annotations

import math
import types
from typing import NamedTuple

import numpy as np
from numba import njit

import mecanum.kernel.trapezoid as trapezoid
from mecanum.kernel.loop import Knots, _arrive, _profile

__all__ = ["ReplanArrays", "capacity", "replan_knots", "stop_knots", "rendezvous", "last_index", "decide_lane"]

_ROUND_TOL, _AT_GOAL, _JOIN_TOL, _RENDEZVOUS_TOL = (
    trapezoid.ROUND_TOL, trapezoid.AT_GOAL, trapezoid.JOIN_TOL, trapezoid.RENDEZVOUS_TOL)


#: Fingerprint of the code compiled into this module from other files (:func:`sources_fingerprint`).
#: numba's cache of a function follows only the file it is defined in: an edit of the trapezoid's closed
#: forms or of the kernel's evaluation reaches this module's cached functions only when this file
#: changes too — tests/test_replan_kernel.py fails until this line is set to the new fingerprint.
SOURCES = "1448bc3b41f7ff0d"


def sources_fingerprint() -> str:
    """A hash of the sources of the functions of other modules compiled into this one, and of the
    constants they read."""
    import hashlib
    import inspect

    import mecanum.kernel.loop as kernel

    fns = [trapezoid.dist_scale, trapezoid.forward, trapezoid.min_time_raw, trapezoid.max_time_raw,
           trapezoid.time_slack, trapezoid.phases, trapezoid.total, trapezoid.fit_raw, trapezoid.assemble_raw,
           kernel._seek, kernel._profile, kernel._arrive, kernel._phase_time, kernel._cubic_time]
    text = "\n".join(inspect.getsource(getattr(f, "py_func", f)) for f in fns)
    text += repr((trapezoid.FEAS_TOL, trapezoid.ROUND_TOL, trapezoid.AT_GOAL, trapezoid.JOIN_TOL,
                  trapezoid.RENDEZVOUS_TOL, math.inf))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _compiled(fn: types.FunctionType, **callees: object):  # type: ignore[no-untyped-def]
    """``fn`` (a plain-float function of :mod:`mecanum.kernel.trapezoid`) compiled by numba, the plain
    functions it calls bound to their compiled versions: one source, run as Python there and
    compiled here."""
    scope = dict(fn.__globals__)
    scope.update(callees)
    clone = types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__qualname__, clone.__module__, clone.__doc__ = fn.__qualname__, fn.__module__, fn.__doc__
    return njit(cache=True)(clone)


_dist_scale = _compiled(trapezoid.dist_scale)
_forward = _compiled(trapezoid.forward, dist_scale=_dist_scale)
_min_time_raw = _compiled(trapezoid.min_time_raw, forward=_forward)
_max_time_raw = _compiled(trapezoid.max_time_raw)
_time_slack = _compiled(trapezoid.time_slack)
_phases = _compiled(trapezoid.phases)
_total = _compiled(trapezoid.total, phases=_phases)
_fit_raw = _compiled(trapezoid.fit_raw, forward=_forward, time_slack=_time_slack, max_time_raw=_max_time_raw,
                     total=_total, phases=_phases)
_assemble_raw = _compiled(trapezoid.assemble_raw)


class ReplanArrays(NamedTuple):
    """A nominal plan as the compiled re-planning reads it (built once per plan, few arrays: a
    compiled call unpacks each argument array on entry).

    ``nominal``: the plan's progress profile as knot rows (5, n) (``PiecewiseProfile.rows``) and
    ``nominal_dur`` its phase durations (s); ``missions`` (7, M): per mission its planned start and
    end (s), goal progress ``s_end`` (m), planned cruise speed (m/s) and its limits a_max, d_max
    (m/s²), v_max (m/s)."""

    nominal: np.ndarray
    nominal_dur: np.ndarray
    missions: np.ndarray


@njit(cache=True)
def _knots(rows: np.ndarray, n: int) -> Knots:  # pragma: no cover
    """Knots of one row on the first n columns of knot rows (at least 5, n) (times, positions,
    speeds, accelerations, jerks)."""
    return Knots(rows[0:1], rows[1:2], rows[2:3], rows[3:4], rows[4:5], np.full(1, n, dtype=np.int64))


def capacity(current: int, nominal: int, missions: int) -> int:
    """Knots a re-planned reference can need: the current one's up to t, a piece of at most three
    phases per mission and one more, and the nominal's tail."""
    return current + 2 + 3 * (missions + 1) + nominal + 1


@njit(cache=True)
def _state(kn: Knots, t: float) -> tuple[float, float, float]:  # pragma: no cover
    """``PiecewiseProfile.state3``: position (m), speed (m/s), acceleration (m/s²) of profile row 0
    at t (s) — the loop's own evaluation, with the start state held before the start (the loop
    extrapolates there at the start speed)."""
    if t < kn.t[0, 0]:
        return kn.p[0, 0], kn.v[0, 0], 0.0
    p, v, a, _ = _profile(kn, np.int64(0), t, np.int64(0))
    return p, v, a


@njit(cache=True)
def _joins(kt: float, kp: float, kv: float, t: float, p: float, v: float) -> bool:  # pragma: no cover
    """Whether a piece starting at (t, p, v) continues a reference ending at (kt, kp, kv)
    (``PiecewiseProfile.join``'s rule)."""
    return not (abs(t - kt) > _JOIN_TOL * max(1.0, abs(kt)) or abs(p - kp) > _JOIN_TOL * max(1.0, abs(kp))
                or abs(v - kv) > _JOIN_TOL * max(1.0, abs(kv)))


@njit(cache=True)
def _phase(out: Knots, dur: np.ndarray, m: int, d: float, acc: float, t: float, p: float, v: float) -> int:  # pragma: no cover
    """Append to the m knots of ``out`` a phase of length d (s) and acceleration ``acc`` ending at
    the knot (t, p, v); returns the number of knots."""
    out.a[0, m - 1] = acc
    dur[m - 1] = d
    out.t[0, m], out.p[0, m], out.v[0, m], out.a[0, m], out.j[0, m] = t, p, v, 0.0, 0.0
    return m + 1


@njit(cache=True)
def _head(cur: Knots, cur_dur: np.ndarray, t: float, p: float, v: float, out: Knots, dur: np.ndarray) -> int:  # pragma: no cover
    """``PiecewiseProfile.head``: the profile (knots ``cur``, phase durations ``cur_dur``) up to t,
    where its state is (p, v), into ``out``/``dur``; returns the number of knots."""
    phases = cur_dur.size
    lo, hi = 0, phases + 1  # bisect_left over the profile's knots
    while lo < hi:
        mid = (lo + hi) // 2
        if cur.t[0, mid] < t:
            lo = mid + 1
        else:
            hi = mid
    n = max(lo - 1, 0)
    if n < phases:
        m = n + 1
    else:
        m = phases + (1 if t > cur.t[0, phases] else 0)
    for i in range(m):
        out.t[0, i], out.p[0, i], out.v[0, i], out.a[0, i], out.j[0, i] = cur.t[0, i], cur.p[0, i], cur.v[0, i], cur.a[0, i], 0.0
        dur[i] = cur_dur[i] if i < m - 1 else t - cur.t[0, i]
    out.t[0, m], out.p[0, m], out.v[0, m], out.a[0, m], out.j[0, m] = t, p, v, 0.0, 0.0
    return m + 1


@njit(cache=True)
def _tail(ref: Knots, ref_dur: np.ndarray, t: float, shift: float, out: Knots, dur: np.ndarray, m: int) -> int:  # pragma: no cover
    """Append ``PiecewiseProfile.tail(t).shifted(shift)`` of the profile (``ref``, ``ref_dur``) to
    the m knots of ``out``; returns the number of knots, or −4 when it does not continue them."""
    p, v, a = _state(ref, t)
    phases = ref_dur.size
    lo, hi = 0, phases + 1  # bisect_right
    while lo < hi:
        mid = (lo + hi) // 2
        if t < ref.t[0, mid]:
            hi = mid
        else:
            lo = mid + 1
    i = max(lo, 1)
    if not _joins(out.t[0, m - 1], out.p[0, m - 1], out.v[0, m - 1], t + shift, p, v):
        return -4
    if i >= phases + 1:
        return m
    m = _phase(out, dur, m, ref.t[0, i] - t, a, ref.t[0, i] + shift, ref.p[0, i], ref.v[0, i])
    for q in range(i, phases):
        m = _phase(out, dur, m, ref_dur[q], ref.a[0, q], ref.t[0, q + 1] + shift, ref.p[0, q + 1], ref.v[0, q + 1])
    return m


@njit(cache=True)
def _piece(out: Knots, dur: np.ndarray, m: int, code: int, t0: float, p0: float, v0: float, vc: float,
           v1: float, t1: float, tc: float, t3: float, t_end: float, p1: float, a: float, d: float) -> int:  # pragma: no cover
    """Append the forward piece from (t0, p0, v0) to (t_end, p1, v1): a fitted or time-optimal
    trapezoid (code 0: phases t1, tc, t3 at cruise speed vc) or a wait at rest (code 1); returns
    the number of knots, or −4 when it does not continue them."""
    if not _joins(out.t[0, m - 1], out.p[0, m - 1], out.v[0, m - 1], t0, p0, v0):
        return -4
    if code == 1:
        return _phase(out, dur, m, t_end - t0, 0.0, t_end, p1, 0.0)
    ta, tb, pa, pb, tc, acc1, acc3 = _assemble_raw(t0, p0, v0, vc, v1, t1, tc, t3, t_end, p1, a, d)
    m = _phase(out, dur, m, t1, acc1, ta, pa, vc)
    m = _phase(out, dur, m, tc, 0.0, tb, pb, vc)
    return _phase(out, dur, m, t3, acc3, t_end, p1, v1)


@njit(cache=True)
def _to_goal(out: Knots, dur: np.ndarray, m: int, t: float, s: float, v: float, goal: float,
             a: float, d: float, vmax: float, info: np.ndarray) -> int:  # pragma: no cover
    """Append the minimum-time forward piece from (t, s, v) to rest at max(goal, s)
    (``time_optimal``); returns the number of knots or an error code (see the module notes)."""
    p1 = max(goal, s)
    v = min(v, vmax)
    vc, t1, tc, t3 = _forward(s, v, p1, 0.0, a, d, vmax)
    if vc < 0.0:
        info[0], info[1], info[2], info[3] = s, v, p1, 0.0
        return -1
    if vc == 0.0:  # at rest, there to rounding
        return _piece(out, dur, m, np.int64(1), t, s, v, 0.0, 0.0, 0.0, 0.0, 0.0, t, p1, a, d)
    return _piece(out, dur, m, np.int64(0), t, s, v, vc, 0.0, t1, tc, t3, t + (t1 + tc + t3), p1, a, d)


@njit(cache=True)
def _fit(out: Knots, dur: np.ndarray, m: int, t: float, s: float, v: float, p1: float, v1: float, T: float,
         a: float, d: float, vmax: float, info: np.ndarray) -> int:  # pragma: no cover
    """Append the forward piece from (t, s, v) to (p1, v1) lasting T (``fit_between``); returns
    the number of knots or an error code (see the module notes)."""
    v, v1 = min(v, vmax), min(v1, vmax)
    T = max(T, 0.0)
    code, vc, t1, tc, t3, tmin, tmax = _fit_raw(t, s, v, p1, v1, T, a, d, vmax)
    if code < 0:
        info[0], info[1], info[2], info[3], info[4], info[5], info[6] = s, v, p1, v1, T, tmin, tmax
        return code
    return _piece(out, dur, m, code, t, s, v, vc, v1, t1, tc, t3, t + T, p1, a, d)


@njit(cache=True)
def rendezvous(t0: float, s0: float, v0: float, ref: np.ndarray, t_lo: float, t_hi: float, a: float, d: float,
               vmax: float, tol: float) -> float:  # pragma: no cover
    """:func:`mecanum.reconfig.policies.earliest_rendezvous` for trapezoids: the earliest time in
    [t_lo, t_hi] (s) at which a forward motion from (s0, v0) at t0 can be exactly in the state of
    the profile with knot rows ``ref`` (5, n); NaN when there is none."""
    return rendezvous_on(t0, s0, v0, _knots(ref, ref.shape[1]), t_lo, t_hi, a, d, vmax, tol)


@njit(cache=True)
def rendezvous_on(t0: float, s0: float, v0: float, ref: Knots, t_lo: float, t_hi: float, a: float, d: float,
                  vmax: float, tol: float) -> float:  # pragma: no cover
    """:func:`rendezvous` on knots."""
    t_lo = max(t_lo, t0)
    if t_hi < t_lo:
        return math.nan
    ok, g_hi, has_hi = _probe(t0, s0, v0, ref, t_hi, a, d, vmax)
    if not ok:
        return math.nan
    ok, g_lo, has_lo = _probe(t0, s0, v0, ref, t_lo, a, d, vmax)
    if ok:
        return t_lo
    lo, hi, side = t_lo, t_hi, 0
    for _ in range(200):
        if hi - lo <= tol:
            break
        if has_lo and has_hi and g_hi > g_lo:
            t = hi - g_hi * (hi - lo) / (g_hi - g_lo)
            if not lo < t < hi:
                t = 0.5 * (lo + hi)
        else:
            t = 0.5 * (lo + hi)
        ok, g, has = _probe(t0, s0, v0, ref, t, a, d, vmax)
        if ok:
            hi, g_hi, has_hi = t, g, has
            if has and g <= _ROUND_TOL * max(abs(t0), t - t0):
                break  # an exact, time-optimal rendezvous: τ = min_time to rounding
            if side == 1 and has_lo:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo, has_lo = t, g, has
            if side == -1 and has_hi:
                g_hi *= 0.5
            side = -1
    return hi


@njit(cache=True)
def _probe(t0: float, s0: float, v0: float, ref: Knots, t: float, a: float, d: float, vmax: float) -> tuple:  # pragma: no cover
    """Whether the rendezvous at t is possible, and g = τ − min_time when it says where the boundary is."""
    p, w, _ = _state(ref, t)
    w = vmax if w > vmax else (w if w > 0.0 else 0.0)
    tau = t - t0
    tmin = _min_time_raw(s0, v0, p, w, a, d, vmax)
    if tmin == math.inf:
        return False, 0.0, False
    g = tau - tmin
    slack = _ROUND_TOL * max(abs(t0), tau, tmin)
    if g < -slack:
        return False, g, True
    if tau <= _max_time_raw(s0, v0, p, w, a, d) + slack:
        return True, g, True
    return False, 0.0, False  # would arrive early and overtake: g says nothing about the boundary


@njit(cache=True)
def _mission_at(ms: ReplanArrays, s: float, v: float) -> int:  # pragma: no cover
    """The mission still to be completed at progress s (m) and speed v (m/s); −1 when all are done
    (``reconfig._mission_at``)."""
    for i in range(ms.missions.shape[1]):
        e = ms.missions[2, i]
        tol = _AT_GOAL * max(1.0, abs(e))
        if s < e - tol or (v > 0.0 and s <= e + tol):
            return i
    return -1


@njit(cache=True)
def _replan(policy: int, cur: Knots, cur_dur: np.ndarray, t: float, ms: ReplanArrays, oa: float, od: float,
            ov: float, out: Knots, dur: np.ndarray, info: np.ndarray) -> int:  # pragma: no cover
    """:func:`replan_knots` on knots."""
    ref, ref_dur, mis = _knots(ms.nominal, ms.nominal.shape[1]), ms.nominal_dur, ms.missions
    s, v, _ = _state(cur, t)
    m = _head(cur, cur_dur, t, s, v, out, dur)
    v = max(v, 0.0)
    i = _mission_at(ms, s, v)
    mine = oa != oa  # NaN: each mission's own limits
    while i >= 0:
        a = mis[4, i] if mine else oa
        d = mis[5, i] if mine else od
        vmax = mis[6, i] if mine else ov
        v = min(v, vmax)
        start, end, goal = mis[0, i], mis[1, i], mis[2, i]
        if policy == 0:
            t_star = rendezvous_on(t, s, v, ref, start, end, a, d, vmax, _RENDEZVOUS_TOL)
            if t_star == t_star:
                p, w, _ = _state(ref, t_star)
                m = _fit(out, dur, m, t, s, v, p, min(max(w, 0.0), vmax), t_star - t, a, d, vmax, info)
                return m if m < 0 else _tail(ref, ref_dur, t_star, 0.0, out, dur, m)
        elif policy == 1:
            available = max(end - t, 0.0)  # the clock can be a rounding past the end
            target = max(goal, s)
            tmin = _min_time_raw(s, v, target, 0.0, a, d, vmax)
            on_time = t <= end + _ROUND_TOL * max(abs(t), 1.0)
            if on_time and available >= tmin - _ROUND_TOL * max(abs(t), available, tmin):
                m = _fit(out, dur, m, t, s, v, target, 0.0, available, a, d, vmax, info)
                return m if m < 0 else _tail(ref, ref_dur, end, 0.0, out, dur, m)
        else:  # none: the planned shape, shifted
            m = _to_goal(out, dur, m, t, s, v, goal, a, d, max(mis[3, i], v), info)
            if m < 0:
                return m
            return _tail(ref, ref_dur, end, out.t[0, m - 1] - end, out, dur, m)
        m = _to_goal(out, dur, m, t, s, v, goal, a, d, vmax, info)
        if m < 0:
            return m
        t, s, v = out.t[0, m - 1], goal, 0.0
        i = i + 1 if i + 1 < mis.shape[1] else -1
    return m


@njit(cache=True)
def replan_knots(policy: int, cur: np.ndarray, cur_dur: np.ndarray, t: float, ms: ReplanArrays, a_max: float,
                 d_max: float, v_max: float, out: np.ndarray, info: np.ndarray) -> int:  # pragma: no cover
    """:func:`mecanum.reconfig.policies.replan` for trapezoids: the reference (knot rows ``cur`` (5, n),
    phase durations ``cur_dur``) up to t (s), then the policy's new reference (0 catch-up, 1
    deadline, 2 none) into ``out`` (6, at least :func:`capacity`): knot rows 0–4, phase durations in
    row 5. ``a_max``, ``d_max``, ``v_max`` replace each mission's limits unless NaN. Returns the
    number of knots, or an error code (see the module notes) (``info`` holds the failing request)."""
    return _replan(policy, _knots(cur, cur.shape[1]), cur_dur, t, ms, a_max, d_max, v_max,
                   _knots(out, np.int64(0)), out[5], info)


@njit(cache=True)
def _stop(cur: Knots, cur_dur: np.ndarray, t: float, d_max: float, out: Knots, dur: np.ndarray) -> int:  # pragma: no cover
    """:func:`stop_knots` on knots."""
    s, v, _ = _state(cur, t)
    m = _head(cur, cur_dur, t, s, v, out, dur)
    w = max(v, 0.0)
    if not _joins(out.t[0, m - 1], out.p[0, m - 1], out.v[0, m - 1], t, s, w):
        return -4
    d = w / d_max  # plan_stop: one phase at −d_max, its end integrated as PiecewiseProfile does
    acc = -d_max
    return _phase(out, dur, m, d, acc, t + d, s + w * d + 0.5 * acc * d * d + 0.0 * d * d * d / 6.0,
                  w + acc * d + 0.5 * 0.0 * d * d)


@njit(cache=True)
def stop_knots(cur: np.ndarray, cur_dur: np.ndarray, t: float, d_max: float, out: np.ndarray) -> int:  # pragma: no cover
    """:func:`mecanum.reconfig.policies.stop` for trapezoids: the reference (knot rows ``cur``, durations
    ``cur_dur``) up to t (s), then braking at d_max (m/s²) to rest, into ``out`` (6, capacity: knot
    rows and durations, as :func:`replan_knots`); returns the number of knots (−4: not continuous)."""
    return _stop(_knots(cur, cur.shape[1]), cur_dur, t, d_max, _knots(out, np.int64(0)), out[5])


@njit(cache=True)
def _rows(kn: Knots, m: int) -> None:  # pragma: no cover
    """Make the m knots of ``kn`` a row the loop reads: n = m, and a profile without phases gets
    its knot twice (every row has a phase)."""
    if m == 1:
        kn.t[0, 1], kn.p[0, 1], kn.v[0, 1], kn.a[0, 1], kn.j[0, 1] = kn.t[0, 0], kn.p[0, 0], kn.v[0, 0], 0.0, 0.0
    kn.n[0] = max(m, 2)


@njit(cache=True)
def _last(kn: Knots, length: float, end_time: float, t0: float, ts: float, n_cap: int, open_ended: bool) -> int:  # pragma: no cover
    """:func:`last_index` on knots."""
    n = kn.n[0]
    if not open_ended or kn.p[0, n - 1] < length - 1e-9:
        return n_cap
    t, p, v, a, j = kn.t[0], kn.p[0], kn.v[0], kn.a[0], kn.j[0]
    first, _ = _arrive(t, p, v, a, j, n, min(max(length, p[0]), p[n - 1]), np.int64(0))
    done = max(first, end_time)
    return min(max(int(math.ceil((done - t0) / ts - 1e-9)), 0), n_cap)


@njit(cache=True)
def last_index(rows: np.ndarray, length: float, end_time: float, t0: float, ts: float, n_cap: int, open_ended: bool) -> int:  # pragma: no cover
    """The last sample of a run whose reference has the knot rows ``rows`` (5, n)
    (:func:`mecanum.sim.lanes.last_index`): ``n_cap`` with a horizon or a reference that has not
    completed the path (``length``, m); else the first sample at or after both its arrival at the
    end and ``end_time`` (s), samples every ``ts`` from ``t0`` (s)."""
    return _last(_knots(rows, rows.shape[1]), length, end_time, t0, ts, n_cap, open_ended)


@njit(cache=True)
def decide_lane(looks: np.ndarray, actions: np.ndarray, policy: int, cur: np.ndarray, cur_dur: np.ndarray,
                ms: ReplanArrays, d_stop: float, t0: float, ts: float, length: float, end_time: float,
                n_cap: int, open_ended: bool, a_buf: np.ndarray, b_buf: np.ndarray, info: np.ndarray) -> tuple:  # pragma: no cover
    """Every event of a lane whose way ahead depends on time only, at once: at each look sample
    ``looks[i]`` (in order, while it is at most the lane's last sample) the supervisor's decided
    ``actions[i]`` (0 keep, 1 stop braking at ``d_stop``, 2 re-plan with ``policy``) on the reference,
    starting from the knot rows ``cur`` (5, n) and durations ``cur_dur``. Two buffers (``a_buf``,
    ``b_buf``, (6, W) as :func:`replan_knots`' ``out``) take turns.

    Returns ``(which, m, looked, n_end, code)``: the final reference is in buffer ``which`` (0: a,
    1: b) with m knots; ``looked`` looks were made; its last sample ``n_end``; code < 0 when the
    action of look ``looked − 1`` failed (see the module notes, ``info``) — the reference is then the
    one before that look."""
    a_kn, a_dur, b_kn, b_dur = _knots(a_buf, np.int64(0)), a_buf[5], _knots(b_buf, np.int64(0)), b_buf[5]
    phases = cur_dur.size
    for c in range(phases + 1):
        a_kn.t[0, c], a_kn.p[0, c], a_kn.v[0, c], a_kn.a[0, c], a_kn.j[0, c] = cur[0, c], cur[1, c], cur[2, c], cur[3, c], 0.0
    for c in range(phases):
        a_dur[c] = cur_dur[c]
    m = phases + 1
    _rows(a_kn, m)
    good = m
    which = 0
    n_end = _last(a_kn, length, end_time, t0, ts, n_cap, open_ended)
    looked = 0
    nan = math.nan
    for i in range(looks.size):
        k = looks[i]
        if k > n_end:
            break
        looked = i + 1
        act = actions[i]
        if act == 0:
            continue
        t = t0 + ts * k
        src, src_dur, dst, dst_dur = (a_kn, a_dur, b_kn, b_dur) if which == 0 else (b_kn, b_dur, a_kn, a_dur)
        if act == 1:
            m = _stop(src, src_dur[: m - 1], t, d_stop, dst, dst_dur)
        else:
            m = _replan(policy, src, src_dur[: m - 1], t, ms, nan, nan, nan, dst, dst_dur, info)
        if m < 0:  # the reference stays the last good one, in buffer ``which``
            return which, good, looked, n_end, m
        _rows(dst, m)
        good = m
        which = 1 - which
        n_end = _last(dst, length, end_time, t0, ts, n_cap, open_ended)
    return which, m, looked, n_end, 0
