"""The compiled closed loop (numba): the System's frozen parameters, its explicit state, one step.

Drake's System/Context split, compiled: :class:`LoopParams` holds everything that stays fixed during a
run (gains, sample time, geometry, wheel limit, noise factor, filter settings — built once per
scenario); :class:`RunState`, :class:`LaneStats` and :class:`Trace` hold what changes (each run's pose,
filter, generator and accumulators; each reference's delay and arrivals; the stored samples). The
reference is not sampled ahead of time: the kernel evaluates it from the knots of its progress
profile s(t) (piecewise-constant acceleration or jerk) and the segments of the path, so a re-plan
changes only knots. Each sample is a chain of small inlined stages::

    reference → measure (Y = X + L z, z drawn here) → estimate (EKF) → control law → accumulate → plant

:func:`advance` moves runs of a block from their own next sample to their lane's stop index; it
is compiled without the GIL, so a batch runs it from several Python threads on disjoint runs, with
no spin-waiting between calls. The same code serves a single run and a batch, so a batch
reproduces single runs exactly. The Gaussian draws are
numpy's own algorithm (PCG64 + ziggurat, :mod:`mecanum.kernel.random`), so each run's noise is the
stream of ``numpy.random.default_rng(seed)``.

Units: SI throughout (m, s, rad, rad/s); poses are (x, y, θ) in (m, m, rad).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mecanum.kernel.random import standard_normal

__all__ = [
    "ACC_DTYPE",
    "LANE_DTYPE",
    "ControlLaw",
    "LoopParams",
    "FilterParams",
    "PlanArrays",
    "Knots",
    "RunState",
    "LaneStats",
    "Trace",
    "control_law",
    "control_many",
    "controller_step",
    "se2_step",
    "se2_steps",
    "profile_at",
    "sample_profile",
    "profile_span",
    "trace_extras",
    "path_pose",
    "delays",
    "advance",
    "pair_clearance",
]

#: Fingerprint of :mod:`mecanum.kernel.random`, whose generator is compiled into this module's loops
#: (:func:`sources_fingerprint`): numba's cache of a function follows only the file it is defined
#: in, so an edit there reaches the cached loops only when this file changes too —
#: tests/test_kernel_random.py fails until this line is set to the new fingerprint.
SOURCES = "267a6716c27e4554"


def sources_fingerprint() -> str:
    """A hash of the source of :mod:`mecanum.kernel.random` (compiled into the loops)."""
    import hashlib
    import inspect

    import mecanum.kernel.random as kernel_random

    return hashlib.sha256(inspect.getsource(kernel_random).encode()).hexdigest()[:16]


_PI = math.pi
_TWO_PI = 2.0 * math.pi

#: Per-run accumulators (e = y_ref − X against the true state): Σ|e_i|, Σe_i², max|e_i| (m, m, rad);
#: Σ‖u‖² Ts and the last sample's ‖u‖² Ts (rad²/s); max |u_i| (rad/s); the smallest wheel-limit
#: factor and how many samples were scaled by it; samples processed.
ACC_DTYPE = np.dtype([
    ("sum_abs", np.float64, (3,)),
    ("sum_sq", np.float64, (3,)),
    ("max_abs", np.float64, (3,)),
    ("effort", np.float64),
    ("last_effort", np.float64),
    ("max_wheel", np.float64),
    ("min_saturation", np.float64),
    ("saturated", np.int64),
    ("samples", np.int64),
    ("robot_goal", np.int64),
    ("ref_goal", np.int64),
])

#: Per-lane (per-reference) figures, computed in the same call as its runs: the lane's next sample
#: and the index its runs stop before; its first run (which carries the lane's δ in a trace); δ at the last sample and its maximum (s); the largest path speed (m/s); the next mission
#: whose arrival is awaited; whether the global mission is done (δ frozen from then on); the phase
#: cursors of the δ search.
LANE_DTYPE = np.dtype([
    ("k", np.int64),
    ("stop", np.int64),
    ("leader", np.int64),
    ("delay", np.float64),
    ("max_delay", np.float64),
    ("peak_speed", np.float64),
    ("next_goal", np.int64),
    ("done", np.bool_),
    ("kl", np.int64),
    ("kr", np.int64),
])


class ControlLaw(NamedTuple):
    """The controller's constants: gains K = −poles (1/s), Ts (s), SE(2)-exact discretisation or the
    paper's ``B(Y_θ)⁺ v``, wheel-speed limit (rad/s; ``inf``: none), l = l_x + l_y and R_w (m), and
    1/Ts (1/s) and 1/R_w (1/m), so that the step multiplies instead of dividing."""

    kx: float
    ky: float
    kt: float
    ts: float
    exact: bool
    wmax: float
    l: float  # noqa: E741 - the paper's name
    rw: float
    inv_ts: float
    inv_rw: float


class FilterParams(NamedTuple):
    """The EKF's constants: W (3×3, m², rad²) for the update, and its process noise per sample:
    ``q_xy`` (m²), ``q_t`` (rad²) and ``walk2`` (the efficiency's random walk², 1)."""

    cov: np.ndarray
    q_xy: float
    q_t: float
    walk2: float


class LoopParams(NamedTuple):
    """Frozen parameters of the closed loop (built once per scenario by the simulation layer).

    ``factor`` is L with L Lᵀ = W (3×3, m/m/rad); ``ekf`` the filter's constants, or None when the
    controller uses the raw measurement — a typed switch: the loop is compiled once per kind, without
    the other's code; ``efficiency`` = 1 − slip of the simulated wheels and ``wheel_std`` their speed
    noise (rad/s; its draws come from ``RunState.wheel_rng``, None when it is 0).
    """

    law: ControlLaw
    factor: np.ndarray
    ekf: FilterParams | None
    efficiency: float
    wheel_std: float


class PlanArrays(NamedTuple):
    """The path and the nominal plan as arrays.

    ``breaks`` (S+1,) progress at the segment ends (m); ``px``, ``py`` (S+1,) their points (m);
    ``ux``, ``uy`` (S,) unit directions; ``h`` (S+1,) headings (rad, unwrapped); ``dh`` (S,) dθ/ds
    (rad/m); ``s_end`` (M,) progress at each mission's goal (m); ``gx``, ``gy`` (M,) the goals (m);
    ``goal_tol2`` the square of the distance (m²) within which the robot has arrived at a goal;
    ``nominal`` the nominal progress profile; ``rests`` whether it ends at rest (then a late arrival
    keeps its delay); ``t0`` the time of sample 0 and ``ts`` the sample time (s).
    """

    breaks: np.ndarray
    px: np.ndarray
    py: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    h: np.ndarray
    dh: np.ndarray
    s_end: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    goal_tol2: float
    nominal: "Knots"
    rests: bool
    t0: float
    ts: float


class Knots(NamedTuple):
    """Progress profiles s(t), one per row (G rows, padded): knot times (s), positions (m),
    velocities (m/s), accelerations (m/s², the last entry 0: constant velocity after the end) and
    jerks (m/s³) at the start of each phase; ``n`` (G,) the number of knots of each row (≥ 2)."""

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    n: np.ndarray


class RunState(NamedTuple):
    """What each of R runs carries from sample to sample.

    ``k`` (R,) next sample index; ``lane`` (R,) the reference each run tracks; ``pose`` (R, 3) true pose; ``xhat`` (R, 4) and
    ``pcov`` (R, 4, 4) the filter's estimate (x, y, θ, κ) and covariance; ``rng`` and ``wheel_rng``
    (R, 4) PCG64 states of the measurement noise and of the wheels' noise (None without wheel
    noise); ``acc`` (R,) of :data:`ACC_DTYPE`; ``arrival`` (R, M) the first sample time (s) at which
    the robot itself was within the goal tolerance of each goal while the reference headed for that
    goal or the next one (the last goal: from then on); NaN if never.
    """

    k: np.ndarray
    lane: np.ndarray
    pose: np.ndarray
    xhat: np.ndarray
    pcov: np.ndarray
    rng: np.ndarray
    wheel_rng: np.ndarray
    acc: np.ndarray
    arrival: np.ndarray


class LaneStats(NamedTuple):
    """Per lane: ``rec`` (G,) of :data:`LANE_DTYPE` and ``arrival`` (G, M) the first sample time (s)
    at which the reference reached each mission's goal (NaN until then)."""

    rec: np.ndarray
    arrival: np.ndarray


class Trace(NamedTuple):
    """Stored samples of R runs (index [r, k]): true pose, measurement, the pose the controller used
    (m, m, rad), wheel speeds (rad/s), wheel-limit factor, reference progress (m) and speed (m/s),
    reference pose and velocity, δ of the reference (s). ``delay`` is written for each lane's
    leader run only (the lane's runs share it). The nominal pose and the robot's own δ are not
    stored: :func:`trace_extras` computes them from a run's progress and pose."""

    state: np.ndarray
    meas: np.ndarray
    est: np.ndarray
    wheels: np.ndarray
    sat: np.ndarray
    progress: np.ndarray
    speed: np.ndarray
    ref: np.ndarray
    ref_vel: np.ndarray
    delay: np.ndarray


# --- small stages ---------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _wrap(a: float) -> float:  # pragma: no cover - compiled
    """a wrapped to (−π, π] (rad); the modulo only when it is out of range."""
    if -_PI < a <= _PI:
        return a
    return _PI - (_PI - a) % _TWO_PI


@njit(cache=True, inline="always")
def _twist(rw: float, l: float, u1: float, u2: float, u3: float, u4: float) -> tuple[float, float, float]:  # pragma: no cover
    """Forward kinematics: body twist J u (m/s, m/s, rad/s) of wheel speeds (rad/s)."""
    return (
        0.25 * rw * (u1 + u2 + u3 + u4),
        0.25 * rw * (-u1 + u2 + u3 - u4),
        0.25 * rw / l * (-u1 + u2 - u3 + u4),
    )


@njit(cache=True, inline="always")
def _wheels(inv_rw: float, l: float, bx: float, by: float, bt: float) -> tuple[float, float, float, float]:  # pragma: no cover
    """Inverse kinematics: wheel speeds J⁺ ξ (rad/s) of a body twist (``inv_rw`` = 1/R_w in 1/m)."""
    return (bx - by - l * bt) * inv_rw, (bx + by + l * bt) * inv_rw, (bx + by - l * bt) * inv_rw, (bx - by + l * bt) * inv_rw


@njit(cache=True, inline="always")
def se2_step(px: float, py: float, pt: float, wx: float, wy: float, wt: float, ts: float) -> tuple[float, float, float]:  # pragma: no cover
    """Exact pose (m, m, rad; θ wrapped) after holding the body twist (wx, wy, wt) (m/s, m/s,
    rad/s) for ts (s): the closed-form SE(2) exponential."""
    phi = wt * ts
    if abs(phi) < 0.02:  # sin φ/φ and (1 − cos φ)/φ by their series: exact to rounding here
        p2 = phi * phi
        sa = 1.0 - p2 * (1.0 / 6.0 - p2 * (1.0 / 120.0 - p2 * (1.0 / 5040.0 - p2 / 362880.0)))
        sb = phi * (0.5 - p2 * (1.0 / 24.0 - p2 * (1.0 / 720.0 - p2 / 40320.0)))
    else:
        sa = math.sin(phi) / phi
        sb = (1.0 - math.cos(phi)) / phi
    mx = (sa * wx - sb * wy) * ts
    my = (sb * wx + sa * wy) * ts
    c, s = math.cos(pt), math.sin(pt)
    return px + (c * mx - s * my), py + (s * mx + c * my), _wrap(pt + phi)


@njit(cache=True)
def se2_steps(pose: np.ndarray, twist: np.ndarray, ts: float, out: np.ndarray) -> None:  # pragma: no cover
    """:func:`se2_step` for rows of (N, 3) poses and body twists, into ``out`` (N, 3)."""
    for i in range(pose.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = se2_step(
            pose[i, 0], pose[i, 1], pose[i, 2], twist[i, 0], twist[i, 1], twist[i, 2], ts
        )


@njit(cache=True, inline="always")
def control_law(
    law: ControlLaw, yx: float, yy: float, yt: float,
    r0x: float, r0y: float, r0t: float, r1x: float, r1y: float, r1t: float, efficiency: float,
) -> tuple[float, float, float, float, float, float, float, float]:  # pragma: no cover - compiled
    """One step of the paper's controller for one measured pose Y (m, m, rad).

    ``v = K (Y_ref(t) − Y) + (Y_ref(t+Ts) − Y_ref(t)) / Ts`` (angles wrapped), then the body twist
    that realises it over the sample (SE(2)-exact when ``law.exact``, else ``R(Y_θ)ᵀ v``), divided by
    the wheels' estimated ``efficiency`` (1 without an estimator), scaled as a whole to the
    wheel-speed limit, and the wheel speeds ``J⁺ ξ``.
    Returns (ω_FL, ω_FR, ω_RL, ω_RR) in rad/s, the scale factor, and v (m/s, m/s, rad/s).
    """
    ts, its = law.ts, law.inv_ts
    vx = law.kx * (r0x - yx) + (r1x - r0x) * its
    vy = law.ky * (r0y - yy) + (r1y - r0y) * its
    vt = law.kt * _wrap(r0t - yt) + _wrap(r1t - r0t) * its
    c, s = math.cos(yt), math.sin(yt)
    if law.exact:  # the SE(2) logarithm of the step to Y + v Ts
        dx, dy = vx * ts, vy * ts
        dxb = c * dx + s * dy
        dyb = -s * dx + c * dy
        phi = _wrap((yt + vt * ts) - yt)
        half = 0.5 * phi
        h2 = half * half
        if abs(half) < 0.01:  # (h/tan h) by its series: exact to rounding here
            a = 1.0 - h2 * (1.0 / 3.0 + h2 * (1.0 / 45.0 + h2 * (2.0 / 945.0)))
        else:
            a = half * math.cos(half) / math.sin(half)
        bx = (a * dxb + half * dyb) * its
        by = (-half * dxb + a * dyb) * its
        bt = phi * its
    else:
        bx = c * vx + s * vy
        by = -s * vx + c * vy
        bt = vt
    if efficiency != 1.0:
        bx /= efficiency
        by /= efficiency
        bt /= efficiency
    scale = 1.0
    peak = (abs(bx) + abs(by) + law.l * abs(bt)) * law.inv_rw
    if peak > law.wmax:
        scale = law.wmax / peak
        bx *= scale
        by *= scale
        bt *= scale
    u1, u2, u3, u4 = _wheels(law.inv_rw, law.l, bx, by, bt)
    return u1, u2, u3, u4, scale, vx, vy, vt


@njit(cache=True)
def control_many(law: ControlLaw, y: np.ndarray, r0: np.ndarray, r1: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """:func:`control_law` (efficiency 1) for rows of (N, 3) poses; ``out`` (N, 8) gets the wheel
    speeds (rad/s), the scale factor and v (m/s, m/s, rad/s)."""
    for i in range(y.shape[0]):
        res = control_law(law, y[i, 0], y[i, 1], y[i, 2], r0[i, 0], r0[i, 1], r0[i, 2], r1[i, 0], r1[i, 1], r1[i, 2], 1.0)
        for c in range(8):
            out[i, c] = res[c]


# --- the reference from knots ---------------------------------------------------------------------


@njit(cache=True, inline="always")
def _seek(times: np.ndarray, g: int, n: int, t: float, i: int) -> int:  # pragma: no cover
    """Index of the last knot ≤ t in row g (0 before the first), moving a cursor ``i`` either way.

    The kernel indexes the 2-D knot arrays directly: taking a row view per call would cost two
    reference-count updates per array, more than the arithmetic.
    """
    if i >= n:
        i = n - 1
    while i > 0 and times[g, i] > t:
        i -= 1
    while i + 1 < n and times[g, i + 1] <= t:
        i += 1
    return i


@njit(cache=True, inline="always")
def _profile(kn: Knots, g: int, t: float, i: int) -> tuple[float, float, float, int]:  # pragma: no cover
    """State of profile row g at t, from the knot cursor i (see :func:`profile_at`)."""
    i = _seek(kn.t, g, kn.n[g], t, i)
    dt = t - kn.t[g, i]
    if t < kn.t[g, 0]:
        a = 0.0
        jk = 0.0
    else:
        a = kn.a[g, i]
        jk = kn.j[g, i]
    v0 = kn.v[g, i]
    return (
        kn.p[g, i] + v0 * dt + 0.5 * a * dt * dt + jk * dt * dt * dt / 6.0,
        v0 + a * dt + 0.5 * jk * dt * dt,
        a + jk * dt,
        i,
    )


@njit(cache=True)
def profile_at(kn: Knots, g: int, t: float, i: int) -> tuple[float, float, float, int]:  # pragma: no cover
    """Position (m), velocity (m/s) and acceleration (m/s²) of profile row ``g`` at time t (s),
    and the knot cursor (pass it back for the next, later time). Before the start: the start
    state; after the end: constant velocity (as ``PiecewiseProfile.sample``)."""
    return _profile(kn, g, t, i)


@njit(cache=True)
def sample_profile(kn: Knots, t: np.ndarray, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:  # pragma: no cover
    """:func:`profile_at` of profile row 0 at times t (s), into pos (m), vel (m/s), acc (m/s²)."""
    i = np.int64(0)
    for m in range(t.size):
        pos[m], vel[m], acc[m], i = _profile(kn, np.int64(0), t[m], i)


@njit(cache=True, inline="always")
def _segment(breaks: np.ndarray, s: float, i: int) -> int:  # pragma: no cover
    """Segment holding progress s (a break point belongs to the next one), from a cursor."""
    last = breaks.size - 2
    if i > last:
        i = last
    while i > 0 and breaks[i] > s:
        i -= 1
    while i < last and breaks[i + 1] <= s:
        i += 1
    return i


@njit(cache=True, inline="always")
def _pose(pa: PlanArrays, s: float, i: int) -> tuple[float, float, float, int]:  # pragma: no cover
    """Pose at progress s and the segment cursor (see :func:`path_pose`).

    Inlined, as everything called per sample with array-bearing structures: a real call passes
    each array by value with two reference-count updates, which costs more than the arithmetic.
    """
    i = _segment(pa.breaks, s, i)
    ds = s - pa.breaks[i]
    return pa.px[i] + ds * pa.ux[i], pa.py[i] + ds * pa.uy[i], pa.h[i] + ds * pa.dh[i], i


@njit(cache=True)
def path_pose(pa: PlanArrays, s: float, i: int) -> tuple[float, float, float, int]:  # pragma: no cover
    """Pose (m, m, rad; θ unwrapped) at progress s (m) and the segment cursor."""
    return _pose(pa, s, i)


@njit(cache=True)
def _cubic_time(v: float, a: float, j: float, dq: float, length: float, left: bool) -> float:  # pragma: no cover
    """Time τ in [0, length] (s) at which v τ + a τ²/2 + j τ³/6 = dq (m), by bisection (p is
    monotone in the phase): the upper end of the bracket for the first time, the lower for the last."""
    lo, hi = 0.0, length
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if v * mid + 0.5 * a * mid * mid + j * mid * mid * mid / 6.0 < dq:
            lo = mid
        else:
            hi = mid
    return hi if left else lo


@njit(cache=True, inline="always")
def _phase_time(t0: float, length: float, v: float, a: float, j: float, dq: float, left: bool) -> float:  # pragma: no cover
    """Time (s) at which a phase starting at t0 (s) with (v, a, j) has advanced dq (m): the first
    time (``left``) or the last (a phase at rest holds q over its whole length)."""
    root = math.sqrt(max(v * v + 2.0 * a * dq, 0.0))
    denom = v + root
    tau = 2.0 * dq / denom if denom > 0 else 0.0
    if j != 0.0:
        tau = _cubic_time(v, a, j, dq, length, left)
    if not left and v == 0.0 and a == 0.0 and j == 0.0:
        tau = length
    return t0 + min(tau, length)


@njit(cache=True, inline="always")
def _arrive(t: np.ndarray, p: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray, n: int, qc: float,
            kl: int) -> tuple[float, int]:  # pragma: no cover
    """First time (s) at which a non-decreasing profile (its knot rows, n ≥ 2) is at qc (m, within
    its range), and the phase kl with p[kl] < qc ≤ p[kl+1] (from the cursor kl).

    With :func:`_depart` and :func:`_delay_at`, called straight from the loops: wrapped in a
    further inlined helper that takes the knot arrays (or the two searches and a branch in one
    body), the loop updates reference counts at every sample — 80 ns a δ instead of 16."""
    top = n - 2
    kl = min(kl, top)
    while kl > 0 and p[kl] >= qc:
        kl -= 1
    while kl < top and p[kl + 1] < qc:
        kl += 1
    return _phase_time(t[kl], t[kl + 1] - t[kl], v[kl], a[kl], j[kl], qc - p[kl], True), kl


@njit(cache=True, inline="always")
def _depart(t: np.ndarray, p: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray, n: int, qc: float,
            kr: int) -> tuple[float, int]:  # pragma: no cover
    """Last time (s) at which a non-decreasing profile (n ≥ 2) is at qc (m, within its range), and
    the phase kr with p[kr] ≤ qc < p[kr+1] (from the cursor kr)."""
    top = n - 2
    kr = min(kr, top)
    while kr > 0 and p[kr] > qc:
        kr -= 1
    while kr < top and p[kr + 1] <= qc:
        kr += 1
    return _phase_time(t[kr], t[kr + 1] - t[kr], v[kr], a[kr], j[kr], qc - p[kr], False), kr


@njit(cache=True, inline="always")
def _delay_at(t: float, s: float, first: float, last: float, p_end: float, rests: bool) -> float:  # pragma: no cover
    """δ = t − s_nom⁻¹(s) (s) at time t (s) and progress s (m), from the first and last times the
    nominal is at s (:func:`_arrive`, :func:`_depart`; s clipped to its range) and its end p_end (m):
    0 while on schedule, > 0 when late; a nominal that ``rests`` at its end keeps a late arrival's
    delay."""
    if rests and s >= p_end - 1e-12 * max(1.0, abs(p_end)):
        last = first
    return t - min(max(t, first), last)


@njit(cache=True)
def profile_span(kn: Knots, q: np.ndarray, first: np.ndarray, last: np.ndarray) -> None:  # pragma: no cover
    """First and last times (s) at which the non-decreasing profile row 0 is at each q (m)."""
    t, p, v, a, j, n = kn.t[0], kn.p[0], kn.v[0], kn.a[0], kn.j[0], kn.n[0]  # row views, once
    p0, p_end = p[0], p[n - 1]
    kl, kr = np.int64(0), np.int64(0)
    for m in range(q.size):
        qc = min(max(q[m], p0), p_end)
        first[m], kl = _arrive(t, p, v, a, j, n, qc, kl)
        last[m], kr = _depart(t, p, v, a, j, n, qc, kr)


@njit(cache=True)
def delays(nom: Knots, rests: bool, t: np.ndarray, s: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """δ = t − s_nom⁻¹(s) (s) for arrays of times (s) and progress (m), into ``out``, against the
    nominal profile row 0 of ``nom`` (``rests``: it ends at rest, so a late arrival keeps its delay)."""
    n_t, n_p, n_v, n_a, n_j, n_n = nom.t[0], nom.p[0], nom.v[0], nom.a[0], nom.j[0], nom.n[0]
    p0, p_end = n_p[0], n_p[n_n - 1]
    kl, kr = np.int64(0), np.int64(0)
    for i in range(t.size):
        qc = min(max(s[i], p0), p_end)
        first, kl = _arrive(n_t, n_p, n_v, n_a, n_j, n_n, qc, kl)
        last, kr = _depart(n_t, n_p, n_v, n_a, n_j, n_n, qc, kr)
        out[i] = _delay_at(t[i], s[i], first, last, p_end, rests)


@njit(cache=True, inline="always")
def _project(pa: PlanArrays, x: float, y: float, lo: int, hi: int) -> tuple[float, int]:  # pragma: no cover
    """Progress (m) of the point of segments lo … hi nearest to (x, y) (m), and its segment."""
    best, best_d2, best_i = 0.0, math.inf, lo
    for i in range(lo, hi + 1):
        rx, ry = x - pa.px[i], y - pa.py[i]
        length = pa.breaks[i + 1] - pa.breaks[i]
        along = min(max(rx * pa.ux[i] + ry * pa.uy[i], 0.0), length)
        fx, fy = rx - along * pa.ux[i], ry - along * pa.uy[i]
        d2 = fx * fx + fy * fy
        if d2 < best_d2:
            best, best_d2, best_i = pa.breaks[i] + along, d2, i
    return best, best_i


# --- filter ---------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _ekf_update(xh: np.ndarray, P: np.ndarray, yx: float, yy: float, yt: float, cov: np.ndarray, K: np.ndarray) -> None:  # pragma: no cover
    """EKF correction with a measured pose (H = [I₃ 0], R = W), in place; ``K`` (4, 3) scratch.
    S = P₃ₓ₃ + W is symmetric and inverted by cofactors."""
    nu0, nu1, nu2 = yx - xh[0], yy - xh[1], _wrap(yt - xh[2])
    sa = P[0, 0] + cov[0, 0] + 1e-15
    sb = 0.5 * (P[0, 1] + P[1, 0]) + 0.5 * (cov[0, 1] + cov[1, 0])
    sc = 0.5 * (P[0, 2] + P[2, 0]) + 0.5 * (cov[0, 2] + cov[2, 0])
    sd = P[1, 1] + cov[1, 1] + 1e-15
    se = 0.5 * (P[1, 2] + P[2, 1]) + 0.5 * (cov[1, 2] + cov[2, 1])
    sf = P[2, 2] + cov[2, 2] + 1e-15
    c00 = sd * sf - se * se
    c01 = sc * se - sb * sf
    c02 = sb * se - sc * sd
    c11 = sa * sf - sc * sc
    c12 = sb * sc - sa * se
    c22 = sa * sd - sb * sb
    det = sa * c00 + sb * c01 + sc * c02
    for i in range(4):
        p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
        K[i, 0] = (p0 * c00 + p1 * c01 + p2 * c02) / det
        K[i, 1] = (p0 * c01 + p1 * c11 + p2 * c12) / det
        K[i, 2] = (p0 * c02 + p1 * c12 + p2 * c22) / det
    for i in range(4):
        xh[i] += K[i, 0] * nu0 + K[i, 1] * nu1 + K[i, 2] * nu2
    xh[2] = _wrap(xh[2])
    # P ← (I − K H) P, then symmetrised; rows 0..2 of the old P are needed for every row
    r00, r01, r02, r03 = P[0, 0], P[0, 1], P[0, 2], P[0, 3]
    r10, r11, r12, r13 = P[1, 0], P[1, 1], P[1, 2], P[1, 3]
    r20, r21, r22, r23 = P[2, 0], P[2, 1], P[2, 2], P[2, 3]
    for i in range(4):
        k0, k1, k2 = K[i, 0], K[i, 1], K[i, 2]
        P[i, 0] -= k0 * r00 + k1 * r10 + k2 * r20
        P[i, 1] -= k0 * r01 + k1 * r11 + k2 * r21
        P[i, 2] -= k0 * r02 + k1 * r12 + k2 * r22
        P[i, 3] -= k0 * r03 + k1 * r13 + k2 * r23
    for i in range(4):
        for j in range(i + 1, 4):
            m = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = m
            P[j, i] = m


@njit(cache=True, inline="always")
def _ekf_predict(xh: np.ndarray, P: np.ndarray, wx: float, wy: float, wt: float, ts: float, ekf: FilterParams, FP: np.ndarray) -> None:  # pragma: no cover
    """EKF propagation with the commanded body twist (wx, wy, wt) held over Ts, in place; ``FP``
    (4, 4) scratch. The pose moves by the exact SE(2) step of κ ξ; F = I except F[0,2], F[1,2]
    (rotation of the displacement) and F[0..2, 3] (efficiency); P ← F P Fᵀ + Q."""
    kap = xh[3]
    c, s = math.cos(xh[2]), math.sin(xh[2])
    nx, ny, nt = se2_step(xh[0], xh[1], xh[2], kap * wx, kap * wy, kap * wt, ts)
    f02, f12 = -(ny - xh[1]), nx - xh[0]
    f03, f13, f23 = (c * wx - s * wy) * ts, (s * wx + c * wy) * ts, wt * ts
    xh[0], xh[1], xh[2] = nx, ny, nt
    for j in range(4):  # FP = F P
        FP[0, j] = P[0, j] + f02 * P[2, j] + f03 * P[3, j]
        FP[1, j] = P[1, j] + f12 * P[2, j] + f13 * P[3, j]
        FP[2, j] = P[2, j] + f23 * P[3, j]
        FP[3, j] = P[3, j]
    for i in range(4):  # P = FP Fᵀ
        P[i, 0] = FP[i, 0] + FP[i, 2] * f02 + FP[i, 3] * f03
        P[i, 1] = FP[i, 1] + FP[i, 2] * f12 + FP[i, 3] * f13
        P[i, 2] = FP[i, 2] + FP[i, 3] * f23
        P[i, 3] = FP[i, 3]
    P[0, 0] += ekf.q_xy
    P[1, 1] += ekf.q_xy
    P[2, 2] += ekf.q_t
    P[3, 3] += ekf.walk2


# --- one run between two stops --------------------------------------------------------------------


@njit(cache=True, inline="always")
def _command(
    law: ControlLaw, ekf, xh: np.ndarray, P: np.ndarray, yx: float, yy: float, yt: float,
    r0x: float, r0y: float, r0t: float, r1x: float, r1y: float, r1t: float, K: np.ndarray, FP: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float]:  # pragma: no cover - compiled
    """The controller side of one sample (Fig. 3 without the robot): with a filter (``ekf`` not
    None), correct the estimate ``xh``/``P`` with the measurement Y, command from the estimate and
    its efficiency κ, and propagate the estimate with the commanded twist; without, command from Y.
    ``K`` (4, 3) and ``FP`` (4, 4) are scratch. Returns the wheel speeds (rad/s), the wheel-limit
    scale factor and the pose the law used (m, m, rad)."""
    if ekf is not None:
        _ekf_update(xh, P, yx, yy, yt, ekf.cov, K)
        cx, cy, ct = xh[0], xh[1], xh[2]
        kap = min(max(xh[3], 0.5), 1.5)
    else:
        cx, cy, ct, kap = yx, yy, yt, 1.0
    u1, u2, u3, u4, scale, _, _, _ = control_law(law, cx, cy, ct, r0x, r0y, r0t, r1x, r1y, r1t, kap)
    if ekf is not None:
        cwx, cwy, cwt = _twist(law.rw, law.l, u1, u2, u3, u4)
        _ekf_predict(xh, P, cwx, cwy, cwt, law.ts, ekf, FP)
    return u1, u2, u3, u4, scale, cx, cy, ct


@njit(cache=True)
def controller_step(
    law: ControlLaw, ekf, xh: np.ndarray, P: np.ndarray, y: np.ndarray, r0: np.ndarray, r1: np.ndarray
) -> tuple[float, float, float, float, float, float, float, float]:  # pragma: no cover - compiled
    """:func:`_command` for one measured pose ``y`` (3,) and the reference at t and t + Ts (3,) each
    (m, m, rad), for a live loop: the closed loop of :func:`advance` runs the same function."""
    return _command(law, ekf, xh, P, y[0], y[1], y[2], r0[0], r0[1], r0[2], r1[0], r1[1], r1[2],
                    np.empty((4, 3)), np.empty((4, 4)))


@njit(cache=True)
def _run(prm: LoopParams, ekf, wheel_rng, pa: PlanArrays, ref: Knots, st: RunState, lanes: LaneStats, trace, r: int) -> None:  # pragma: no cover
    """Advance run r from its next sample to its lane's stop index.

    ``ekf`` (``prm.ekf``), ``wheel_rng`` (``st.wheel_rng``) and ``trace`` are arguments so that, when
    None, their code is pruned from the compiled loop.

    Written for the register allocator: each step makes four libm calls (sin/cos of the measured and
    of the true heading), around which every value live in a register is spilled, so the
    accumulators stay in memory (their record), the knot arrays are indexed in place rather than
    viewed, and the reference's own figures are a separate pass (:func:`_lane_pass`).
    """
    g = st.lane[r]
    lrec = lanes.rec[g]
    k0 = st.k[r]
    stop = lrec.stop
    if k0 >= stop:
        return
    law = prm.law
    ts, t0 = law.ts, pa.t0
    f = prm.factor
    acc = st.acc[r]
    eff, wstd = prm.efficiency, prm.wheel_std
    nm = pa.s_end.size
    scratch_k = np.empty((4, 3))
    scratch_fp = np.empty((4, 4))
    xh, P = st.xhat[r], st.pcov[r]
    px, py, pt = st.pose[r, 0], st.pose[r, 1], st.pose[r, 2]
    ci = np.int64(0)
    s0, v0, _, ci = _profile(ref, g, t0 + ts * k0, ci)
    si = np.int64(0)
    r0x, r0y, r0t, si = _pose(pa, s0, si)
    for k in range(k0, stop):
        # the reference at t_{k+1}, from the knots and the path's segments
        s1, v1, _, ci = _profile(ref, g, t0 + ts * (k + 1), ci)
        r1x, r1y, r1t, si = _pose(pa, s1, si)
        # measure: Y = X + L z
        z0 = standard_normal(st.rng, r)
        z1 = standard_normal(st.rng, r)
        z2 = standard_normal(st.rng, r)
        yx = px + ((z0 * f[0, 0] + z1 * f[0, 1]) + z2 * f[0, 2])
        yy = py + ((z0 * f[1, 0] + z1 * f[1, 1]) + z2 * f[1, 2])
        yt = pt + ((z0 * f[2, 0] + z1 * f[2, 1]) + z2 * f[2, 2])
        # estimate, control law, filter prediction
        u1, u2, u3, u4, scale, cx, cy, ct = _command(
            law, ekf, xh, P, yx, yy, yt, r0x, r0y, r0t, r1x, r1y, r1t, scratch_k, scratch_fp
        )
        # accumulate (errors against the true state)
        ex, ey, et = r0x - px, r0y - py, _wrap(r0t - pt)
        aex, aey, aet = abs(ex), abs(ey), abs(et)
        acc.sum_abs[0] += aex
        acc.sum_abs[1] += aey
        acc.sum_abs[2] += aet
        acc.sum_sq[0] += ex * ex
        acc.sum_sq[1] += ey * ey
        acc.sum_sq[2] += et * et
        acc.max_abs[0] = max(acc.max_abs[0], aex)
        acc.max_abs[1] = max(acc.max_abs[1], aey)
        acc.max_abs[2] = max(acc.max_abs[2], aet)
        u2sum = (u1 * u1 + u2 * u2 + u3 * u3 + u4 * u4) * ts
        acc.effort += u2sum
        acc.last_effort = u2sum
        acc.max_wheel = max(acc.max_wheel, max(max(abs(u1), abs(u2)), max(abs(u3), abs(u4))))
        acc.min_saturation = min(acc.min_saturation, scale)
        if scale < 1.0:
            acc.saturated += 1
        # the robot's own arrival: goal j is open while the reference heads for it or for the
        # next one (a robot that lags may reach a station after its reference has left it); the
        # last goal stays open
        mi = acc.ref_goal
        while mi < nm and s0 >= pa.s_end[mi] - 1e-9:
            mi += 1
        acc.ref_goal = mi
        lo = max(acc.robot_goal, mi - 1)
        for j in range(lo, min(mi, nm - 1) + 1):
            if math.isnan(st.arrival[r, j]):
                dx, dy = px - pa.gx[j], py - pa.gy[j]
                if dx * dx + dy * dy <= pa.goal_tol2:
                    st.arrival[r, j] = t0 + ts * k
        acc.robot_goal = lo
        if trace is not None:
            trace.state[r, k, 0], trace.state[r, k, 1], trace.state[r, k, 2] = px, py, pt
            trace.meas[r, k, 0], trace.meas[r, k, 1], trace.meas[r, k, 2] = yx, yy, yt
            if ekf is not None:
                trace.est[r, k, 0], trace.est[r, k, 1], trace.est[r, k, 2] = cx, cy, ct
            trace.wheels[r, k, 0], trace.wheels[r, k, 1] = u1, u2
            trace.wheels[r, k, 2], trace.wheels[r, k, 3] = u3, u4
            trace.sat[r, k] = scale
        # the plant: the wheels turn at (1 − slip) u plus noise; body twist J u held over the
        # sample, integrated exactly on SE(2)
        a1, a2, a3, a4 = eff * u1, eff * u2, eff * u3, eff * u4
        if wheel_rng is not None:
            a1 += wstd * standard_normal(wheel_rng, r)
            a2 += wstd * standard_normal(wheel_rng, r)
            a3 += wstd * standard_normal(wheel_rng, r)
            a4 += wstd * standard_normal(wheel_rng, r)
        wx, wy, wt = _twist(law.rw, law.l, a1, a2, a3, a4)
        px, py, pt = se2_step(px, py, pt, wx, wy, wt, ts)
        s0, v0 = s1, v1
        r0x, r0y, r0t = r1x, r1y, r1t
    st.pose[r, 0], st.pose[r, 1], st.pose[r, 2] = px, py, pt
    acc.samples += stop - k0
    st.k[r] = stop


@njit(cache=True)
def _lane_every(pa: PlanArrays, ref: Knots, lanes: LaneStats, trace, g: int, figures: bool) -> None:  # pragma: no cover
    """The reference's own figures of lane g at every sample ``rec.k … rec.stop − 1``: δ(t) (frozen
    once the global mission is done), its maximum, the peak path speed and each mission's arrival;
    with a trace, δ goes into the row of the lane's leader run (its other runs share it). With
    ``figures`` False, only the trace is written (the figures come from :func:`_lane_candidates`)."""
    lrec = lanes.rec[g]
    t0, ts = pa.t0, pa.ts
    L = pa.breaks[pa.breaks.size - 1]
    nm = pa.s_end.size
    nom = pa.nominal
    n_t, n_p, n_v, n_a, n_j, n_n = nom.t[0], nom.p[0], nom.v[0], nom.a[0], nom.j[0], nom.n[0]  # once
    kl, kr = lrec.kl, lrec.kr
    d, done, dmax, peak, goal = lrec.delay, lrec.done, lrec.max_delay, lrec.peak_speed, lrec.next_goal
    # three straight loops: an inlined search inside a data-dependent branch compiles several
    # times slower than the same search in a loop of its own
    k0, k1 = lrec.k, lrec.stop
    sbuf, dbuf = np.empty(k1 - k0), np.empty(k1 - k0)
    ci = np.int64(0)
    for k in range(k0, k1):
        s, v, _, ci = _profile(ref, g, t0 + ts * k, ci)
        sbuf[k - k0] = s
        peak = max(peak, abs(v))
    rests, p0, p_end = pa.rests, n_p[0], n_p[n_n - 1]
    for k in range(k0, k1):
        s = sbuf[k - k0]
        qc = min(max(s, p0), p_end)
        first, kl = _arrive(n_t, n_p, n_v, n_a, n_j, n_n, qc, kl)
        last, kr = _depart(n_t, n_p, n_v, n_a, n_j, n_n, qc, kr)
        dbuf[k - k0] = _delay_at(t0 + ts * k, s, first, last, p_end, rests)
    for k in range(k0, k1):
        t = t0 + ts * k
        s = sbuf[k - k0]
        if not done:  # frozen once the global mission is done
            d = dbuf[k - k0]
            done = s >= L - 1e-9
        dmax = max(dmax, d)
        while goal < nm and s >= pa.s_end[goal] - 1e-9:
            if figures:
                lanes.arrival[g, goal] = t
            goal += 1
        if trace is not None:
            trace.delay[lrec.leader, k] = d
    if figures:
        lrec.delay, lrec.done, lrec.max_delay, lrec.peak_speed, lrec.next_goal = d, done, dmax, peak, goal
        lrec.kl, lrec.kr = kl, kr


@njit(cache=True)
def _lane_at(pa: PlanArrays, ref: Knots, g: int, k: int, ci: int, kl: int, kr: int, goal: int):  # pragma: no cover
    """Lane g's reference at sample k: progress s (m), speed (m/s), δ (s), the knot cursors (ref,
    nominal first, nominal last), the number of goals reached (counted on from ``goal``, reached
    at an earlier sample) and whether the global mission is done. Two samples with the same cursors, goals and done lie in one piece of the reference."""
    t = pa.t0 + pa.ts * k
    s, v, _, ci = _profile(ref, g, t, ci)
    nom = pa.nominal
    n_n = nom.n[0]
    p_end = nom.p[0, n_n - 1]
    qc = min(max(s, nom.p[0, 0]), p_end)
    first, kl = _arrive(nom.t[0], nom.p[0], nom.v[0], nom.a[0], nom.j[0], n_n, qc, kl)
    last, kr = _depart(nom.t[0], nom.p[0], nom.v[0], nom.a[0], nom.j[0], n_n, qc, kr)
    d = _delay_at(t, s, first, last, p_end, pa.rests)
    while goal < pa.s_end.size and s >= pa.s_end[goal] - 1e-9:
        goal += 1
    done = s >= pa.breaks[pa.breaks.size - 1] - 1e-9
    return s, v, d, ci, kl, kr, goal, done


@njit(cache=True)
def _piece_end(pa: PlanArrays, ref: Knots, g: int, k: int, ci: int, kl: int, kr: int, goal: int, k1: int) -> int:  # pragma: no cover
    """A prediction of the first sample after k (≤ k1) at which lane g's piece key changes: the
    first sample at or after the reference's next knot, or at which the reference (in its current
    phase, of constant acceleration) passes the nominal's next knot, the next goal or the path's
    end. Only a prediction: :func:`_lane_candidates` checks it."""
    t0, ts = pa.t0, pa.ts
    n = ref.n[g]
    t_i, p_i, v_i, a_i = ref.t[g, ci], ref.p[g, ci], ref.v[g, ci], ref.a[g, ci]
    t_next = ref.t[g, ci + 1] if ci + 1 < n else math.inf
    best = float(k1)
    if t_next < math.inf:
        best = min(best, math.ceil((t_next - t0) / ts - 1e-9))
    nom = pa.nominal
    n_n = nom.n[0]
    marks = (nom.p[0, min(kl + 1, n_n - 1)], nom.p[0, min(kr + 1, n_n - 1)],
             pa.s_end[goal] - 1e-9 if goal < pa.s_end.size else math.inf, pa.breaks[pa.breaks.size - 1] - 1e-9)
    for x in marks:
        dq = x - p_i
        if dq <= 0.0 or not dq < math.inf or (v_i <= 0.0 and a_i <= 0.0):
            continue
        if a_i < 0.0 and v_i * v_i + 2.0 * a_i * dq < 0.0:
            continue  # the phase stops short of it
        root = math.sqrt(max(v_i * v_i + 2.0 * a_i * dq, 0.0))
        tau = 2.0 * dq / (v_i + root)
        if t_i + tau < t_next:
            best = min(best, math.ceil((t_i + tau - t0) / ts - 1e-9))
    return int(min(max(best, float(k + 1)), float(k1)))


@njit(cache=True)
def _lane_candidates(pa: PlanArrays, ref: Knots, lanes: LaneStats, g: int) -> None:  # pragma: no cover
    """The figures of :func:`_lane_every` for trapezoidal profiles (no jerk), from a few samples.

    The window splits into pieces of samples with the same reference phase, nominal phase, goals
    reached and done (each piece's end found by doubling and bisection). In a piece both
    accelerations are constant, so ṡ² of the reference and of the nominal at the same s are both
    affine in s, and dδ/dt = 1 − ṡ_ref/ṡ_nom changes sign at most once: δ is monotone, or rises
    then falls (its largest sample found by bisection on the sign of δ[k+1] − δ[k]), or falls then
    rises. The speed is linear in t within a phase: its largest sample is at a piece's end. Every
    value is the same evaluation as at every sample; the maximum δ is the largest sample's to
    rounding (where δ is flat to 1e-14, any of its samples)."""
    lrec = lanes.rec[g]
    t0, ts = pa.t0, pa.ts
    d, done, dmax, peak, goal = lrec.delay, lrec.done, lrec.max_delay, lrec.peak_speed, lrec.next_goal
    k, k1 = lrec.k, lrec.stop
    if done:  # δ frozen, the goals reached
        lrec.max_delay = max(dmax, d)
        return
    ci, kl, kr = np.int64(0), lrec.kl, lrec.kr
    while k < k1:
        s, v, da, ci, kl, kr, ga, done_a = _lane_at(pa, ref, g, k, ci, kl, kr, goal)
        while goal < ga:  # the goals reached at this piece's first sample
            lanes.arrival[g, goal] = t0 + ts * k
            goal += 1
        peak = max(peak, abs(v))
        dmax = max(dmax, da)
        d = da
        if done_a:
            done = True
            break
        # the piece's last sample b. The key (cursors, goals, done) only moves forward with k, so
        # the piece is [k, b]: from the first sample its next change is predicted at (the next
        # knot of the reference, or where the reference reaches the next nominal knot, goal or the
        # end), checked at that sample and the one before, then at the last sample; when the
        # prediction misses, bisection between what is known
        lo, hi = k, k1  # lo in the piece, hi past it (or k1: not known)
        guess = _piece_end(pa, ref, g, k, ci, kl, kr, ga, k1)
        for c in (guess, guess - 1):
            if lo < c < hi:
                _, _, _, c2, l2, r2, g2, e2 = _lane_at(pa, ref, g, c, ci, kl, kr, ga)
                if c2 != ci or l2 != kl or r2 != kr or g2 != ga or e2:
                    hi = c
                else:
                    lo = c
        if hi == k1 and lo < k1 - 1:  # no change found yet: is the last sample in the piece?
            _, _, _, c2, l2, r2, g2, e2 = _lane_at(pa, ref, g, k1 - 1, ci, kl, kr, ga)
            if c2 != ci or l2 != kl or r2 != kr or g2 != ga or e2:
                hi = k1 - 1
            else:
                lo = k1 - 1
        while hi - lo > 1:  # lo in the piece, hi past it (or k1)
            mid = (lo + hi) // 2
            _, _, _, c2, l2, r2, g2, e2 = _lane_at(pa, ref, g, mid, ci, kl, kr, ga)
            if c2 != ci or l2 != kl or r2 != kr or g2 != ga or e2:
                hi = mid
            else:
                lo = mid
        b = lo
        if b > k:
            _, vb, db, _, _, _, _, _ = _lane_at(pa, ref, g, b, ci, kl, kr, ga)
            peak = max(peak, abs(vb))
            dmax = max(dmax, db)
            d = db
            if b - k >= 2:
                d1 = _lane_at(pa, ref, g, k + 1, ci, kl, kr, ga)[2]
                d2 = _lane_at(pa, ref, g, b - 1, ci, kl, kr, ga)[2]
                if d1 > da and d2 > db:  # rises then falls: the last rising step
                    lo, hi = k, b - 1  # δ[lo+1] > δ[lo], δ[hi+1] < δ[hi]
                    while hi - lo > 1:
                        mid = (lo + hi) // 2
                        dm = _lane_at(pa, ref, g, mid, ci, kl, kr, ga)[2]
                        dn = _lane_at(pa, ref, g, mid + 1, ci, kl, kr, ga)[2]
                        if dn > dm:
                            lo = mid
                        else:
                            hi = mid
                    dmax = max(dmax, _lane_at(pa, ref, g, hi, ci, kl, kr, ga)[2])
                dmax = max(dmax, d1, d2)
        k = b + 1
    lrec.delay, lrec.done, lrec.max_delay, lrec.peak_speed, lrec.next_goal = d, done, dmax, peak, goal
    lrec.kl, lrec.kr = kl, kr


@njit(cache=True)
def _trapezoids(kn: Knots, g: int) -> bool:  # pragma: no cover
    """Whether profile row g has no jerk."""
    for i in range(kn.n[g]):
        if kn.j[g, i] != 0.0:
            return False
    return True


@njit(cache=True)
def _lane_pass(pa: PlanArrays, ref: Knots, lanes: LaneStats, trace, g: int) -> None:  # pragma: no cover
    """The reference's own figures of lane g over its samples ``rec.k … rec.stop − 1``: from a few
    samples for trapezoids (:func:`_lane_candidates`), at every sample with jerk
    (:func:`_lane_every`); with a trace, δ at every sample into the lane leader's row."""
    few = _trapezoids(ref, g) and _trapezoids(pa.nominal, np.int64(0))
    if trace is not None or not few:
        _lane_every(pa, ref, lanes, trace, g, not few)
    if few:
        _lane_candidates(pa, ref, lanes, g)
    lanes.rec[g].k = lanes.rec[g].stop


@njit(cache=True)
def _trace_pass(pa: PlanArrays, ref: Knots, g: int, trace: Trace, r: int, k0: int, k1: int) -> None:  # pragma: no cover
    """For the stored samples k0 … k1 − 1 of run r (lane g): the reference (progress, speed, pose,
    velocity: the same evaluation as the step's). Kept out of the step, which stores only its own
    values; the nominal pose and the robot's own δ are computed from the stored run when asked
    for (:func:`trace_extras`)."""
    t0, ts = pa.t0, pa.ts
    ci, si = np.int64(0), np.int64(0)
    for k in range(k0, k1):
        s, v, _, ci = _profile(ref, g, t0 + ts * k, ci)
        x, y, th, si = _pose(pa, s, si)
        trace.progress[r, k], trace.speed[r, k] = s, v
        trace.ref[r, k, 0], trace.ref[r, k, 1], trace.ref[r, k, 2] = x, y, th
        trace.ref_vel[r, k, 0] = pa.ux[si] * v
        trace.ref_vel[r, k, 1] = pa.uy[si] * v
        trace.ref_vel[r, k, 2] = pa.dh[si] * v


@njit(cache=True)
def trace_extras(pa: PlanArrays, progress: np.ndarray, state: np.ndarray, nominal: np.ndarray,
                 robot_delay: np.ndarray) -> None:  # pragma: no cover
    """A stored run's nominal pose (m, m, rad) and the robot's own delay (s) at each sample, into
    ``nominal`` (N, 3) and ``robot_delay`` (N,), from its reference ``progress`` (N,) (m) and true
    ``state`` (N, 3): the nominal at t_k on the path, and δ of the robot's position projected on
    the path (searched from its previous segment up to the reference's next one; frozen once the
    robot is at the end)."""
    t0, ts = pa.t0, pa.ts
    L = pa.breaks[pa.breaks.size - 1]
    nom = pa.nominal
    n_t, n_p, n_v, n_a, n_j, n_n = nom.t[0], nom.p[0], nom.v[0], nom.a[0], nom.j[0], nom.n[0]  # once
    n = progress.size
    # straight loops (see _lane_every): the nominal pose, the robot's progress, its delay, the freeze
    ni, nsi = np.int64(0), np.int64(0)
    for k in range(n):
        sn, _, _, ni = _profile(nom, np.int64(0), t0 + ts * k, ni)
        nx, ny, nt, nsi = _pose(pa, sn, nsi)
        nominal[k, 0], nominal[k, 1], nominal[k, 2] = nx, ny, nt
    sr = np.empty(n)
    rseg, sseg, top = np.int64(0), np.int64(0), pa.ux.size - 1
    for k in range(n):
        sseg = _segment(pa.breaks, progress[k], sseg)
        sr[k], rseg = _project(pa, state[k, 0], state[k, 1], max(rseg - 1, 0), min(max(sseg, rseg) + 1, top))
    rests, p0, p_end = pa.rests, n_p[0], n_p[n_n - 1]
    kl, kr = np.int64(0), np.int64(0)
    for k in range(n):
        s = sr[k]
        qc = min(max(s, p0), p_end)
        first, kl = _arrive(n_t, n_p, n_v, n_a, n_j, n_n, qc, kl)
        last, kr = _depart(n_t, n_p, n_v, n_a, n_j, n_n, qc, kr)
        robot_delay[k] = _delay_at(t0 + ts * k, s, first, last, p_end, rests)
    frozen = math.nan
    for k in range(n):
        if frozen == frozen:  # not NaN: the robot was at the end
            robot_delay[k] = frozen
        elif sr[k] >= L - 1e-9:
            frozen = robot_delay[k]


@njit(cache=True, nogil=True)
def advance(prm: LoopParams, pa: PlanArrays, ref: Knots, st: RunState, lanes: LaneStats, trace) -> None:  # pragma: no cover
    """Advance every run of ``st`` from its next sample ``st.k[r]`` to its lane's stop index
    ``lanes.rec[st.lane[r]].stop``, in place, then the lanes' own figures (:func:`_lane_pass`).
    ``trace`` is a :class:`Trace` or None (accumulate only). Compiled without the GIL: calls on
    different states (the engine's blocks) run in parallel threads.
    """
    for r in range(st.k.size):
        k0 = st.k[r]
        _run(prm, prm.ekf, st.wheel_rng, pa, ref, st, lanes, trace, r)
        if trace is not None and st.k[r] > k0:
            _trace_pass(pa, ref, st.lane[r], trace, r, k0, st.k[r])
    for g in range(lanes.rec.size):
        if lanes.rec[g].k < lanes.rec[g].stop:
            _lane_pass(pa, ref, lanes, trace, g)


@njit(cache=True, nogil=True)
def pair_clearance(pos: np.ndarray, radii: np.ndarray, block: int) -> tuple:  # pragma: no cover
    """Smallest d − r_a − r_b (m) over every pair of robots and every sample of ``pos`` (n, N, 2)
    (m; radii (n,), m), and where: ``(value, sample, a, b)``; ``(inf, -1, -1, -1)`` for fewer than
    two robots. Exact: the samples are cut into blocks of ``block``; a pair's block is searched only
    when the two robots' bounding boxes over it are closer than the best value found so far."""
    n, N = pos.shape[0], pos.shape[1]
    nb = (N + block - 1) // block
    lo = np.empty((n, nb, 2))
    hi = np.empty((n, nb, 2))
    for i in range(n):
        for b in range(nb):
            k0, k1 = b * block, min(N, (b + 1) * block)
            x0 = x1 = pos[i, k0, 0]
            y0 = y1 = pos[i, k0, 1]
            for k in range(k0 + 1, k1):
                x, y = pos[i, k, 0], pos[i, k, 1]
                x0 = min(x0, x)
                x1 = max(x1, x)
                y0 = min(y0, y)
                y1 = max(y1, y)
            lo[i, b, 0], lo[i, b, 1], hi[i, b, 0], hi[i, b, 1] = x0, y0, x1, y1
    best, bk, ba, bb = np.inf, -1, -1, -1
    for a in range(n):
        for c in range(a + 1, n):
            rr = radii[a] + radii[c]
            for b in range(nb):
                gx = max(0.0, lo[a, b, 0] - hi[c, b, 0], lo[c, b, 0] - hi[a, b, 0])
                gy = max(0.0, lo[a, b, 1] - hi[c, b, 1], lo[c, b, 1] - hi[a, b, 1])
                if math.sqrt(gx * gx + gy * gy) - rr >= best:
                    continue
                for k in range(b * block, min(N, (b + 1) * block)):
                    dx = pos[a, k, 0] - pos[c, k, 0]
                    dy = pos[a, k, 1] - pos[c, k, 1]
                    d = math.sqrt(dx * dx + dy * dy) - rr
                    if d < best:
                        best, bk, ba, bb = d, k, a, c
    return best, bk, ba, bb
