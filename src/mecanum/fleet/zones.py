"""Conflict zones of a fleet, from the robots' paths (exact segment geometry, no sampling).

A robot's footprint is a disc of radius r_i (m) about its centre, which follows a polyline path.
Two robots a and b *conflict* wherever their swept footprints come closer than the clearance
margin: wherever the centre of a is within R_ab = r_a + r_b + margin (m) of the path of b. The set
of progress values of a on one of its segments for which this holds is one interval — the segment
is a line piece and the set of points within R of a segment (a capsule) is convex — so it is
computed in closed form: the line against the capsule's rectangle (two slabs) and its two end discs.

An exclusive zone is a connected set of such intervals: on each visiting route the interval
[s_enter, s_exit] (m of progress along that route) over which the robot must hold the zone.
Intervals of one robot that overlap or touch belong to one zone; a zone shared by three or more
robots arises when zones overlap on some route, and they are merged into one. User zones (a disc or
a convex polygon: a tool port, a narrow aisle) give each route's interval over which the robot's
footprint, inflated by the margin, meets the shape, and merge with the others the same way.

The visits of a zone are in their nominal order: by nominal entry time, ties broken by robot order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.fleet.passes import no_collection

__all__ = [
    "ZoneError",
    "Timing",
    "LinearTiming",
    "Route",
    "DiscZone",
    "PolygonZone",
    "Visit",
    "Zone",
    "segment_intervals",
    "conflict_zones",
    "start_conflicts",
]

Array = NDArray[np.float64]
#: Two intervals whose ends are this close (m) touch.
TOUCH = 1e-9
_EPS = 1e-15


class ZoneError(ValueError):
    """A route or a zone that cannot be used (the message names the field or the robots)."""


class Timing(Protocol):
    """Nominal timing of a route: progress s (m) → first and last times (s) at s (non-decreasing).

    :class:`mecanum.model.profiles.PiecewiseProfile` is one (its ``time_at``); :class:`LinearTiming` another.
    """

    def time_at(self, position: ArrayLike) -> tuple[Array, Array]: ...


@dataclass(frozen=True, slots=True)
class LinearTiming:
    """Piecewise-linear nominal timing through knots (s_k, t_k) (m, s), both non-decreasing.

    A repeated progress value is a rest: its first and last times are the first and last knot times
    there. Before the first knot both times are t_0; past the last both are t_end (a robot that
    stops at its end rests there for ever: ``rests_at_end`` makes the last time ``inf``).
    """

    s: Array
    t: Array
    rests_at_end: bool = True

    def __post_init__(self) -> None:
        s = np.array(self.s, dtype=float)
        t = np.array(self.t, dtype=float)
        if s.ndim != 1 or s.shape != t.shape or s.size < 2:
            raise ZoneError("timing: s and t must be 1-D arrays of the same length ≥ 2")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(t))):
            raise ZoneError("timing: s and t must be finite")
        if np.any(np.diff(s) < 0) or np.any(np.diff(t) < 0):
            raise ZoneError("timing: s (m) and t (s) must be non-decreasing")
        s.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "t", t)

    @classmethod
    def at_speed(cls, length: float, speed: float, start: float = 0.0) -> LinearTiming:
        """Constant ``speed`` (m/s) over ``length`` (m), leaving at ``start`` (s)."""
        if not (speed > 0 and np.isfinite(speed)):
            raise ZoneError("timing: speed must be positive (m/s)")
        return cls(np.array([0.0, length]), np.array([start, start + length / speed]))

    def time_at(self, position: ArrayLike) -> tuple[Array, Array]:
        """First and last times (s) at progress ``position`` (m); shapes follow ``position``."""
        q = np.asarray(position, dtype=float)
        s, t, n = self.s, self.t, self.s.size
        i = np.searchsorted(s, q, side="left")  # first knot ≥ q
        j = np.searchsorted(s, q, side="right") - 1  # last knot ≤ q
        ic = np.clip(i, 1, n - 1)
        ds = s[ic] - s[ic - 1]
        w = np.clip((q - s[ic - 1]) / np.where(ds > 0, ds, 1.0), 0.0, 1.0)
        between = t[ic - 1] + w * (t[ic] - t[ic - 1])  # q strictly inside a piece of positive length
        ii, jj = np.clip(i, 0, n - 1), np.clip(j, 0, n - 1)
        first = np.where((i < n) & (s[ii] == q), t[ii], between)
        last = np.where((j >= 0) & (s[jj] == q), t[jj], between)
        first = np.where(q < s[0], t[0], np.where(q > s[-1], t[-1], first))
        last = np.where(q < s[0], t[0], last)
        last = np.where(q >= s[-1], np.inf if self.rests_at_end else t[-1], last)
        return first, last


@dataclass(frozen=True, slots=True)
class Route:
    """A robot's nominal route: a polyline path with its timing and its mission ends.

    Parameters
    ----------
    name : str
        The robot's name.
    points : ndarray, shape (K + 1, 2)
        Path vertices (m); consecutive points differ.
    timing : Timing
        Nominal time (s) as a function of progress s (m) along the path (``time_at``).
    stops : ndarray, shape (M,), optional
        Progress (m) at the end of each of the robot's M missions, increasing, the last one the
        path's length; by default every vertex after the first ends a mission.

    Attributes
    ----------
    breaks : ndarray, shape (K + 1,)
        Cumulative arc length at the vertices (m).
    """

    name: str
    points: Array
    timing: Timing
    stops: Array | None = None
    breaks: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise ZoneError(f"{self.name}: points must have shape (K + 1, 2) with K ≥ 1")
        if not np.all(np.isfinite(pts)):
            raise ZoneError(f"{self.name}: points must be finite (m)")
        lengths = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(lengths <= 0):
            raise ZoneError(f"{self.name}: consecutive points must differ")
        breaks = np.concatenate(([0.0], np.cumsum(lengths)))
        stops = breaks[1:].copy() if self.stops is None else np.array(self.stops, dtype=float).reshape(-1)
        if stops.size == 0 or np.any(np.diff(stops) <= 0) or stops[0] <= 0 or abs(stops[-1] - breaks[-1]) > TOUCH:
            raise ZoneError(f"{self.name}: stops must increase from > 0 to the path's length (m)")
        stops[-1] = breaks[-1]
        for a in (pts, breaks, stops):
            a.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "stops", stops)

    @classmethod
    def from_plan(cls, name: str, plan: object) -> Route:
        """The route of a :class:`mecanum.model.missions.NominalPlan`: its path, progress profile and missions."""
        path = plan.path  # type: ignore[attr-defined]
        stops = np.array([m.s_end for m in plan.missions], dtype=float)  # type: ignore[attr-defined]
        return cls(name, np.asarray(path.points), plan.progress, stops)  # type: ignore[attr-defined]

    @property
    def length(self) -> float:
        """Total arc length (m)."""
        return float(self.breaks[-1])


@dataclass(frozen=True, slots=True)
class DiscZone:
    """A user zone: a disc of ``radius`` (m) about ``center`` (m)."""

    name: str
    center: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius >= 0):
            raise ZoneError(f"{self.name}: radius must be ≥ 0 (m)")
        if not np.all(np.isfinite(self.center)):
            raise ZoneError(f"{self.name}: center must be finite (m)")


@dataclass(frozen=True, slots=True)
class PolygonZone:
    """A user zone: a convex polygon (vertices (m), either orientation, at least 3)."""

    name: str
    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.all(np.isfinite(v)):
            raise ZoneError(f"{self.name}: vertices must be ≥ 3 finite points (m)")
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        if not (np.all(cross > 0) or np.all(cross < 0)):
            raise ZoneError(f"{self.name}: vertices must form a strictly convex polygon")


@dataclass(frozen=True, slots=True)
class Visit:
    """One robot's visit of a zone.

    Attributes
    ----------
    robot : int
        Index of the route (robot) in the list given.
    s_enter, s_exit : float
        Progress along the route over which the robot holds the zone (m).
    nominal_enter, nominal_exit : float
        Nominal times (s): first time at ``s_enter``, last time at ``s_exit`` (``inf`` when the
        robot ends its route inside the zone).
    """

    robot: int
    s_enter: float
    s_exit: float
    nominal_enter: float
    nominal_exit: float


@dataclass(frozen=True, slots=True)
class Zone:
    """An exclusive zone: at most one robot at a time, visits in their nominal order.

    Attributes
    ----------
    index : int
        Position in the list of zones (0-based).
    name : str
        ``"zone <index>"``, or the user zones it holds joined by ``+``.
    visits : tuple of Visit
        In nominal order (entry time, then robot order, then progress).
    sources : tuple of str
        Names of the user zones merged into it (empty for a zone from paths only).
    """

    index: int
    name: str
    visits: tuple[Visit, ...]
    sources: tuple[str, ...] = ()

    @property
    def robots(self) -> tuple[int, ...]:
        """The visiting robots, each once, in order of first visit."""
        return tuple(dict.fromkeys(v.robot for v in self.visits))


# ----------------------------------------------------------------------------------------------
# closed-form geometry, vectorised over pieces


def _clip(a: Array, b: Array, lo: Array | float, hi: Array | float) -> tuple[Array, Array]:
    """Interval of u with lo ≤ a + u b ≤ hi (empty as (inf, -inf))."""
    small = np.abs(b) <= _EPS
    with np.errstate(divide="ignore", invalid="ignore"):
        u1 = (lo - a) / b
        u2 = (hi - a) / b
    inside = (a >= lo) & (a <= hi)
    u_lo = np.where(small, np.where(inside, -np.inf, np.inf), np.minimum(u1, u2))
    u_hi = np.where(small, np.where(inside, np.inf, -np.inf), np.maximum(u1, u2))
    return u_lo, u_hi


def _disc(p0: Array, d: Array, c: Array, r: Array) -> tuple[Array, Array]:
    """Interval of u with |p0 + u d − c| ≤ r, d a unit vector (empty as (inf, -inf))."""
    w = p0 - c
    b = np.einsum("...i,...i->...", d, w)
    q = b * b - (np.einsum("...i,...i->...", w, w) - r * r)
    ok = q >= 0
    h = np.sqrt(np.where(ok, q, 0.0))
    return np.where(ok, -b - h, np.inf), np.where(ok, -b + h, -np.inf)


def _capsule(p0: Array, d: Array, q0: Array, e: Array, lb: Array, r: Array) -> tuple[Array, Array]:
    """Interval of u with dist(p0 + u d, segment q0 + w e, w ∈ [0, lb]) ≤ r (unbounded u; d, e unit)."""
    n = np.stack((-e[..., 1], e[..., 0]), axis=-1)
    rel = p0 - q0
    alpha = np.einsum("...i,...i->...", rel, e)
    beta = np.einsum("...i,...i->...", d, e)
    gamma = np.einsum("...i,...i->...", rel, n)
    delta = np.einsum("...i,...i->...", d, n)
    a_lo, a_hi = _clip(alpha, beta, 0.0, lb)
    g_lo, g_hi = _clip(gamma, delta, -r, r)
    s_lo, s_hi = np.maximum(a_lo, g_lo), np.minimum(a_hi, g_hi)
    empty = s_lo > s_hi
    s_lo, s_hi = np.where(empty, np.inf, s_lo), np.where(empty, -np.inf, s_hi)
    c0_lo, c0_hi = _disc(p0, d, q0, r)
    c1_lo, c1_hi = _disc(p0, d, q0 + lb[..., None] * e, r)
    # the three pieces cover the capsule, which is convex: their union on the line is one interval
    return np.minimum(np.minimum(s_lo, c0_lo), c1_lo), np.maximum(np.maximum(s_hi, c0_hi), c1_hi)


def segment_intervals(
    a0: ArrayLike, a1: ArrayLike, b0: ArrayLike, b1: ArrayLike, threshold: ArrayLike
) -> tuple[Array, Array, Array, Array]:
    """Where two segments come within ``threshold`` of each other, exactly, for many pairs at once.

    Parameters
    ----------
    a0, a1, b0, b1 : array_like, shape (..., 2)
        End points of segments A and B (m), each of positive length.
    threshold : array_like, shape (...)
        Distance R (m).

    Returns
    -------
    ua_lo, ua_hi : ndarray, shape (...)
        Arc length from ``a0`` along A (m) of the interval of points of A within R of B.
    ub_lo, ub_hi : ndarray, shape (...)
        The same on B, from ``b0``. Where the segments never come within R, lo > hi.
    """
    a0, a1, b0, b1 = (np.asarray(x, dtype=float) for x in (a0, a1, b0, b1))
    r = np.asarray(threshold, dtype=float)
    la = np.hypot(*np.moveaxis(a1 - a0, -1, 0))
    lb = np.hypot(*np.moveaxis(b1 - b0, -1, 0))
    da = (a1 - a0) / la[..., None]
    db = (b1 - b0) / lb[..., None]
    ua_lo, ua_hi = _capsule(a0, da, b0, db, lb, r)
    ub_lo, ub_hi = _capsule(b0, db, a0, da, la, r)
    ua_lo, ua_hi = np.maximum(ua_lo, 0.0), np.minimum(ua_hi, la)
    ub_lo, ub_hi = np.maximum(ub_lo, 0.0), np.minimum(ub_hi, lb)
    return ua_lo, ua_hi, ub_lo, ub_hi


def _shape_intervals(shape: DiscZone | PolygonZone, p0: Array, p1: Array, inflate: Array) -> tuple[Array, Array]:
    """Arc-length interval (m) of each segment (p0 → p1) within ``inflate`` of the user zone."""
    length = np.hypot(*(p1 - p0).T)
    d = (p1 - p0) / length[:, None]
    if isinstance(shape, DiscZone):
        lo, hi = _disc(p0, d, np.asarray(shape.center, dtype=float), shape.radius + inflate)
    else:
        v = np.asarray(shape.vertices, dtype=float)
        e = np.roll(v, -1, axis=0) - v
        ccw = np.sum(v[:, 0] * np.roll(v, -1, axis=0)[:, 1] - v[:, 1] * np.roll(v, -1, axis=0)[:, 0]) > 0
        ev = np.hypot(*e.T)
        eu = e / ev[:, None]
        outward = np.stack((eu[:, 1], -eu[:, 0]), axis=-1) * (1.0 if ccw else -1.0)
        # the polygon itself: every half-plane (x − v_k)·n_k ≤ 0
        lo = np.full(length.shape, -np.inf)
        hi = np.full(length.shape, np.inf)
        for k in range(v.shape[0]):
            a = (p0 - v[k]) @ outward[k]
            b = d @ outward[k]
            c_lo, c_hi = _clip(a, b, -np.inf, 0.0)
            lo, hi = np.maximum(lo, c_lo), np.minimum(hi, c_hi)
        empty = lo > hi
        lo, hi = np.where(empty, np.inf, lo), np.where(empty, -np.inf, hi)
        # and the capsule of every edge (the Minkowski sum with the disc is the union: convex)
        for k in range(v.shape[0]):
            c_lo, c_hi = _capsule(p0, d, np.broadcast_to(v[k], p0.shape), np.broadcast_to(eu[k], p0.shape),
                                  np.full(length.shape, ev[k]), inflate)
            lo, hi = np.minimum(lo, c_lo), np.maximum(hi, c_hi)
    return np.maximum(lo, 0.0), np.minimum(hi, length)


# ----------------------------------------------------------------------------------------------
# broad phase


def _candidate_pairs(lo: Array, hi: Array, owner: NDArray[np.intp]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs (i, j) of boxes (lo, hi: (n, 2), m) that overlap, of different owners (owner[i] < owner[j]).

    A uniform grid of cells twice the median box size: each box is listed in the cells it covers,
    pairs are formed within a cell, and a pair is kept only in the cell of the low corner of the
    two boxes' intersection (so once). All vectorised.
    """
    n = lo.shape[0]
    empty = np.empty(0, dtype=np.intp)
    if n < 2:
        return empty, empty
    ext = np.max(hi - lo, axis=1)
    cell = max(2.0 * float(np.median(ext)), 1e-9)
    origin = lo.min(axis=0)
    while True:
        c_lo = np.floor((lo - origin) / cell).astype(np.int64)
        c_hi = np.floor((hi - origin) / cell).astype(np.int64)
        nx = c_hi[:, 0] - c_lo[:, 0] + 1
        ny = c_hi[:, 1] - c_lo[:, 1] + 1
        cnt = nx * ny
        if cnt.sum() <= 64 * n:
            break
        cell *= 2.0  # a few very long boxes: coarser cells
    box = np.repeat(np.arange(n), cnt)
    k = np.arange(box.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = c_lo[box, 0] + k % nx[box]
    cy = c_lo[box, 1] + k // nx[box]
    key = cx * (int(c_hi[:, 1].max()) + 1) + cy
    # by cell, then owner within the cell: a box pairs only with the boxes of later owners in its
    # cell, so one robot's many segments in one cell (a robot going to and fro 10,000 times) make no
    # pairs among themselves (they made (10⁴)²/2 before being dropped: 3.3 GB)
    own = owner[box]
    order = np.lexsort((own, key))
    key, box, cx, cy, own = key[order], box[order], cx[order], cy[order], own[order]
    change = np.flatnonzero((key[1:] != key[:-1]) | (own[1:] != own[:-1])) + 1
    run_end = np.repeat(np.append(change, key.size), np.diff(np.concatenate(([0], change, [key.size]))))
    count = np.searchsorted(key, key, side="right") - run_end
    first = np.repeat(np.arange(key.size), count)
    second = np.repeat(run_end, count) + (np.arange(first.size) - np.repeat(np.cumsum(count) - count, count))
    i, j = box[first], box[second]
    keep = (
        (owner[i] != owner[j])
        & (lo[i, 0] <= hi[j, 0]) & (lo[j, 0] <= hi[i, 0])
        & (lo[i, 1] <= hi[j, 1]) & (lo[j, 1] <= hi[i, 1])
        & (cx[first] == np.maximum(c_lo[i, 0], c_lo[j, 0]))
        & (cy[first] == np.maximum(c_lo[i, 1], c_lo[j, 1]))
    )
    i, j = i[keep], j[keep]
    swap = owner[i] > owner[j]
    return np.where(swap, j, i), np.where(swap, i, j)


def _segment_candidates(
    p0: Array, p1: Array, owner: NDArray[np.intp], pad: Array
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs of segments (of different owners) whose boxes, inflated by their ``pad`` (m), overlap.

    Long segments are cut into pieces of about twice the median segment length for the boxes only,
    so that a long diagonal leg does not make a box that meets everything; piece pairs are mapped
    back to segment pairs, each once.
    """
    n = p0.shape[0]
    if n < 2:
        return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
    length = np.hypot(*(p1 - p0).T)
    piece = 2.0 * float(np.median(length))
    while True:
        parts = np.maximum(np.ceil(length / piece).astype(np.int64), 1)
        if parts.sum() <= 8 * n:
            break
        piece *= 2.0
    seg = np.repeat(np.arange(n), parts)
    k = np.arange(seg.size) - np.repeat(np.cumsum(parts) - parts, parts)
    w0 = (k / parts[seg])[:, None]
    w1 = ((k + 1) / parts[seg])[:, None]
    a = p0[seg] + w0 * (p1[seg] - p0[seg])
    b = p0[seg] + w1 * (p1[seg] - p0[seg])
    lo = np.minimum(a, b) - pad[seg, None]
    hi = np.maximum(a, b) + pad[seg, None]
    i, j = _candidate_pairs(lo, hi, owner[seg])
    if seg.size == n:
        return i, j
    code = np.unique(seg[i].astype(np.int64) * n + seg[j])
    return (code // n).astype(np.intp), (code % n).astype(np.intp)


# ----------------------------------------------------------------------------------------------
# assembling zones


def _as_radii(routes: Sequence[Route], radii: ArrayLike) -> Array:
    r = np.broadcast_to(np.asarray(radii, dtype=float), (len(routes),)).copy()
    if not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ZoneError("radii: footprint radii must be finite and ≥ 0 (m)")
    return r


def _segments(routes: Sequence[Route]) -> tuple[Array, Array, NDArray[np.intp], Array]:
    p0 = np.concatenate([r.points[:-1] for r in routes]) if routes else np.empty((0, 2))
    p1 = np.concatenate([r.points[1:] for r in routes]) if routes else np.empty((0, 2))
    owner = np.concatenate([np.full(r.points.shape[0] - 1, i) for i, r in enumerate(routes)]).astype(np.intp) \
        if routes else np.empty(0, np.intp)
    s0 = np.concatenate([r.breaks[:-1] for r in routes]) if routes else np.empty(0)
    return p0, p1, owner, s0


def _snap(s: Array, breaks: Array) -> Array:
    """Progress values within TOUCH of a vertex (m) put on it."""
    k = np.clip(np.searchsorted(breaks, s), 0, breaks.size - 1)
    km = np.clip(k - 1, 0, breaks.size - 1)
    near = np.where(np.abs(breaks[k] - s) <= np.abs(breaks[km] - s), breaks[k], breaks[km])
    return np.where(np.abs(near - s) <= TOUCH, near, s)


def _components(n: int, ea: NDArray[np.intp], eb: NDArray[np.intp]) -> NDArray[np.intp]:
    """The connected components of ``n`` nodes joined by the edges ``ea[k]–eb[k]``: per node the
    smallest node of its component. Roots hooked to the smaller root, then full pointer jumping
    (Shiloach–Vishkin style), vectorised; O(log n) rounds."""
    label = np.arange(n, dtype=np.intp)
    while True:
        la, lb = label[ea], label[eb]
        differ = la != lb
        if not np.any(differ):
            return label
        np.minimum.at(label, np.maximum(la[differ], lb[differ]), np.minimum(la[differ], lb[differ]))
        while True:
            nxt = label[label]
            if np.array_equal(nxt, label):
                break
            label = nxt


def conflict_zones(
    routes: Sequence[Route],
    radii: ArrayLike,
    margin: float = 0.0,
    user_zones: Sequence[DiscZone | PolygonZone] = (),
    join: ArrayLike = 0.0,
) -> tuple[Zone, ...]:
    """The exclusive zones of a fleet, their visits in nominal order.

    Parameters
    ----------
    routes : sequence of Route
        One per robot; a robot is named by its index here.
    radii : array_like, shape (n,) or scalar
        Footprint radius of each robot (m).
    margin : float
        Clearance (m) added to r_a + r_b between two robots, and to r_i around a user zone.
    user_zones : sequence of DiscZone or PolygonZone
        Zones given by the user; each route's interval is where its footprint (inflated by the
        margin) meets the shape.
    join : array_like, shape (n,) or scalar
        Per route (m, ≥ 0): pieces of one route closer than this along it are one run — one visit,
        held across the gap, and one zone. The fleet passes the distance short of a gate at which a
        robot held there may stop (:func:`mecanum.fleet.scenario.hold_distance`), so that a robot
        held at a zone's entry never still holds the zone it has just passed.

    Returns
    -------
    tuple of Zone
        Zones from paths and user zones, merged where they overlap on a route; numbered in order
        of their first nominal entry time. A zone of paths has ≥ 2 robots; a user zone may have one
        or none (a zone no route meets is dropped).
    """
    with no_collection():  # a pass of many small containers (fleet.passes)
        return _conflict_zones(routes, radii, margin, user_zones, join)


def _conflict_zones(routes: Sequence[Route], radii: ArrayLike, margin: float, user_zones: Sequence[DiscZone | PolygonZone],
                    join: ArrayLike) -> tuple[Zone, ...]:
    if not (np.isfinite(margin) and margin >= 0):
        raise ZoneError("margin: must be finite and ≥ 0 (m)")
    names = [r.name for r in routes]
    if len(set(names)) != len(names):
        raise ZoneError("routes: robot names must be unique")
    rad = _as_radii(routes, radii)
    gap = np.broadcast_to(np.asarray(join, dtype=float), (len(routes),)).copy()
    if not np.all(np.isfinite(gap)) or np.any(gap < 0):
        raise ZoneError("join: distances must be finite and ≥ 0 (m)")
    gap = np.maximum(gap, TOUCH)
    p0, p1, owner, s0 = _segments(routes)

    # hits: (robot, s_lo, s_hi, hit id); a hit is one piece of evidence of a zone
    h_robot: list[NDArray[np.intp]] = []
    h_lo: list[Array] = []
    h_hi: list[Array] = []
    h_id: list[NDArray[np.intp]] = []
    n_hits = 0

    if p0.shape[0]:
        i, j = _segment_candidates(p0, p1, owner, rad[owner] + 0.5 * margin)
        if i.size:
            thr = rad[owner[i]] + rad[owner[j]] + margin
            ua_lo, ua_hi, ub_lo, ub_hi = segment_intervals(p0[i], p1[i], p0[j], p1[j], thr)
            # strictly closer than the threshold: both intervals of positive length
            hit = (ua_hi > ua_lo) & (ub_hi > ub_lo)
            i, j = i[hit], j[hit]
            ids = np.arange(i.size, dtype=np.intp)
            n_hits = i.size
            h_robot += [owner[i], owner[j]]
            h_lo += [s0[i] + ua_lo[hit], s0[j] + ub_lo[hit]]
            h_hi += [s0[i] + ua_hi[hit], s0[j] + ub_hi[hit]]
            h_id += [ids, ids]

    user_of_hit: dict[int, str] = {}
    for shape in user_zones:
        if p0.shape[0] == 0:
            break
        lo, hi = _shape_intervals(shape, p0, p1, rad[owner] + margin)
        inside = hi > lo
        if not np.any(inside):
            continue
        k = np.flatnonzero(inside)
        # every piece of one user zone is one hit, so that it is one zone
        user_of_hit[n_hits] = shape.name
        h_robot.append(owner[k])
        h_lo.append(s0[k] + lo[k])
        h_hi.append(s0[k] + hi[k])
        h_id.append(np.full(k.size, n_hits, dtype=np.intp))
        n_hits += 1

    if n_hits == 0:
        return ()
    robot = np.concatenate(h_robot)
    lo = np.concatenate(h_lo)
    hi = np.concatenate(h_hi)
    hid = np.concatenate(h_id)
    for r_i, route in enumerate(routes):
        m = robot == r_i
        lo[m] = _snap(lo[m], route.breaks)
        hi[m] = _snap(hi[m], route.breaks)

    # on each route, pieces that overlap or touch (closer than its join distance) are one run; a run
    # joins the hits it holds
    order = np.lexsort((lo, robot))
    robot, lo, hi, hid = robot[order], lo[order], hi[order], hid[order]
    # one running maximum over all routes: each route's progress shifted past the previous ones'
    offset = np.concatenate(([0.0], np.cumsum([r.length + 1.0 for r in routes])))[robot]
    reach = np.maximum.accumulate(hi + offset)
    new_run = np.ones(robot.size, dtype=bool)
    new_run[1:] = (lo[1:] + offset[1:] > reach[:-1] + gap[robot[1:]]) | (robot[1:] != robot[:-1])
    run = np.cumsum(new_run) - 1
    run_start = np.flatnonzero(new_run)

    # zones = connected components of the hits, joined by the runs they share: every piece is an
    # edge (its hit, the first hit of its run)
    label = _components(n_hits, hid, hid[run_start][run])

    # a visit: one run of one robot (its hull); each run lies in exactly one component
    r_lo = np.minimum.reduceat(lo, run_start)
    r_hi = np.maximum.reduceat(hi, run_start)
    r_robot = robot[run_start]
    r_comp = label[hid[run_start]]
    t_in = np.empty(run_start.size)
    t_out = np.empty(run_start.size)
    for rr in np.unique(r_robot).tolist():
        m = r_robot == rr
        t_in[m] = routes[rr].timing.time_at(r_lo[m])[0]
        t_out[m] = routes[rr].timing.time_at(r_hi[m])[1]
    visits_by_comp: dict[int, list[Visit]] = {}
    for rl, rh, rr, rc, ti, to in zip(r_lo.tolist(), r_hi.tolist(), r_robot.tolist(), r_comp.tolist(),
                                      t_in.tolist(), t_out.tolist()):
        visits_by_comp.setdefault(rc, []).append(Visit(rr, rl, rh, ti, to))

    sources_of: dict[int, set[str]] = {}
    for h, name in user_of_hit.items():
        sources_of.setdefault(int(label[h]), set()).add(name)
    pieces = []
    for c, vs in visits_by_comp.items():
        sources = tuple(sorted(sources_of.get(c, ())))
        # a robot that starts inside the zone holds it from the start: it comes first
        vs.sort(key=lambda v: (-np.inf if v.s_enter <= TOUCH else v.nominal_enter, v.robot, v.s_enter))
        pieces.append((vs, sources))
    pieces.sort(key=lambda p: (p[0][0].nominal_enter, p[0][0].robot, p[0][0].s_enter))
    zones = []
    for k, (vs, sources) in enumerate(pieces):
        name = "+".join(sources) if sources else f"zone {k}"
        zones.append(Zone(k, name, tuple(vs), sources))
    return tuple(zones)


def start_conflicts(routes: Sequence[Route], radii: ArrayLike, margin: float = 0.0) -> tuple[tuple[str, str], ...]:
    """Pairs of robots (names, in route order) whose start discs come closer than r_a + r_b + margin (m)."""
    rad = _as_radii(routes, radii)
    if len(routes) < 2:
        return ()
    p = np.array([r.points[0] for r in routes], dtype=float)
    # a grid of cells as wide as the largest reach: a pair can conflict only between neighbouring
    # cells, so the check is linear in the robots (an all-pairs matrix of 15,000 starts was 1.7 GiB)
    cell = max(2.0 * float(np.max(rad)) + margin, 1e-9)
    keys = np.floor(p / cell).astype(np.int64)
    buckets: dict[tuple[int, int], list[int]] = {}
    for i, (cx, cy) in enumerate(keys.tolist()):
        buckets.setdefault((cx, cy), []).append(i)
    pairs: list[tuple[int, int]] = []
    for (cx, cy), members in buckets.items():
        near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in buckets.get((cx + dx, cy + dy), ())]
        cand = np.array(near, dtype=np.int64)
        for a in members:
            others = cand[cand > a]
            if others.size:
                d = np.hypot(p[others, 0] - p[a, 0], p[others, 1] - p[a, 1])
                pairs += [(a, int(b)) for b in others[d < rad[a] + rad[others] + margin]]
    return tuple((routes[a].name, routes[b].name) for a, b in sorted(pairs))
