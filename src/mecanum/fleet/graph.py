"""The dependency graph of a fleet: events, ordering edges, delay propagation (longest paths).

Nodes are events with a nominal time (s): for every robot, each mission's start and arrival; for
every zone visit, the robot's entry and exit. An edge u → v with lag ℓ ≥ 0 (s) says that v cannot
happen before u has happened plus ℓ:

- ``own``: consecutive events of one robot along its route, ℓ = the nominal time between them, so
  a delay at u carries in full to v (absorbing it is the robot's own catch-up, not the graph's);
- ``handoff``: a mission of one robot starts only after a mission of another has arrived (ℓ given,
  0 by default);
- ``zone``: the next visitor of an exclusive zone enters only after the previous one has left (ℓ = 0).

This is the Action Dependency Graph of Hönig et al. (RA-L 2019) with the lags of a simple temporal
network (MAPF-POST, ICAPS 2016): executing an event only when its predecessors have happened is
collision- and deadlock-free under any delays if the graph is acyclic. The earliest (release)
time of every event is its longest path from the sources:

    t[v] = max(nominal[v] + delay[v], max over u → v of t[u] + ℓ(u, v)),

and its latest time that does not delay the global end E = max t is the backward longest path
``latest[v] = min(E, min over v → w of latest[w] − ℓ(v, w))``; slack = latest − t ≥ 0.

The graph is built once into arrays (a topological order, predecessors and successors in CSR
form); :func:`propagate` runs one forward and one backward pass over them, compiled.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.fleet.zones import TOUCH, Route, Zone

__all__ = [
    "GraphError",
    "Event",
    "Handoff",
    "DependencyGraph",
    "Propagation",
    "DelayMessage",
    "Release",
    "check_acyclic",
    "build_graph",
    "propagate",
    "release",
]

Array = NDArray[np.float64]
Index = NDArray[np.intp]

#: Event kinds, in the order events at the same progress happen (reach before leave).
KINDS = ("enter", "arrive", "start", "exit")
#: Edge kinds.
EDGE_KINDS = ("own", "handoff", "zone")


class GraphError(ValueError):
    """A dependency graph that cannot be executed (a cycle, an unknown mission, …): the message names it."""


@dataclass(frozen=True, slots=True)
class Event:
    """One node of the graph.

    Attributes
    ----------
    robot : int
        Index of the robot (route).
    kind : str
        ``"start"`` / ``"arrive"`` (of a mission) or ``"enter"`` / ``"exit"`` (of a zone visit).
    mission : int
        Mission number (1-based) for start/arrive, else 0.
    zone : int
        Zone index for enter/exit, else -1.
    s : float
        Progress along the robot's route at the event (m).
    label : str
        Human-readable name, e.g. ``"A.mission 2 arrive"`` or ``"zone 3 enter (B)"``.
    """

    robot: int
    kind: str
    mission: int
    zone: int
    s: float
    label: str


@dataclass(frozen=True, slots=True)
class Handoff:
    """Mission ``after`` (robot name, 1-based mission) starts only once mission ``before`` has arrived.

    ``lag`` (s, ≥ 0) is the least time between the arrival and the start.
    """

    before: tuple[str, int]
    after: tuple[str, int]
    lag: float = 0.0


def _csr(n: int, key: Index, other: Index, lag: Array) -> tuple[Index, Index, Array]:
    order = np.argsort(key, kind="stable")
    ptr = np.zeros(n + 1, dtype=np.intp)
    np.add.at(ptr, key + 1, 1)
    return np.cumsum(ptr), other[order].astype(np.intp), lag[order].astype(float)


def _find_cycle(n: int, remaining: NDArray[np.bool_], pred_ptr: Index, pred_idx: Index) -> list[int]:
    """One cycle among the nodes Kahn's algorithm left (each has a predecessor among them)."""
    v = int(np.flatnonzero(remaining)[0])
    seen: dict[int, int] = {}
    walk: list[int] = []
    while v not in seen:
        seen[v] = len(walk)
        walk.append(v)
        preds = pred_idx[pred_ptr[v]:pred_ptr[v + 1]]
        v = int(next(p for p in preds.tolist() if remaining[p]))
    cycle = walk[seen[v]:]
    cycle.reverse()  # the walk follows predecessors: reversed, it follows the edges
    return cycle


def check_acyclic(n: int, src: ArrayLike, dst: ArrayLike, labels: Sequence[str] | None = None) -> Index:
    """A topological order of the n nodes, or :class:`GraphError` naming the events of one cycle.

    Kahn's algorithm, ties taken in node order (deterministic). The message reads
    ``"cycle: a → b → c → a"`` with the events' labels (their indices when ``labels`` is None).
    """
    src = np.asarray(src, dtype=np.intp)
    dst = np.asarray(dst, dtype=np.intp)
    if src.size and (src.min() < 0 or dst.min() < 0 or src.max() >= n or dst.max() >= n):
        raise GraphError("edges: node index out of range")
    indeg = np.bincount(dst, minlength=n).astype(np.intp)
    sp, si, _ = _csr(n, src, dst, np.zeros(src.size))
    indeg_l = indeg.tolist()
    ptr_l, idx_l = sp.tolist(), si.tolist()
    stack = [v for v in range(n - 1, -1, -1) if indeg_l[v] == 0]
    order: list[int] = []
    while stack:
        v = stack.pop()
        order.append(v)
        for w in idx_l[ptr_l[v]:ptr_l[v + 1]]:
            indeg_l[w] -= 1
            if indeg_l[w] == 0:
                stack.append(w)
    if len(order) < n:
        remaining = np.ones(n, dtype=bool)
        remaining[order] = False
        pp, pi, _ = _csr(n, dst, src, np.zeros(src.size))
        cycle = _find_cycle(n, remaining, pp, pi)
        name = (lambda k: labels[k]) if labels is not None else str
        raise GraphError("cycle: " + " → ".join(name(k) for k in cycle + cycle[:1]))
    return np.array(order, dtype=np.intp)


@dataclass(frozen=True, slots=True)
class DependencyGraph:
    """An acyclic dependency graph in arrays (build with :meth:`from_edges` or :func:`build_graph`).

    Attributes
    ----------
    nominal : ndarray, shape (n,)
        Nominal time of each event (s).
    src, dst : ndarray of intp, shape (m,)
        Edges u → v.
    lag : ndarray, shape (m,)
        Least time from u to v (s, ≥ 0).
    edge_kind : ndarray of int8, shape (m,)
        Index into ``EDGE_KINDS``.
    labels : tuple of str
        One per node.
    robot : ndarray of intp, shape (n,)
        Robot of each node (-1 when none).
    robot_names : tuple of str
    events : tuple of Event
        Empty for a graph built from bare edges.
    order : ndarray of intp, shape (n,)
        A topological order.
    pred_ptr, pred_idx, pred_lag ; succ_ptr, succ_idx, succ_lag
        Predecessors and successors of each node in CSR form (node v's are ``[ptr[v]:ptr[v+1]]``).
    """

    nominal: Array
    src: Index
    dst: Index
    lag: Array
    edge_kind: NDArray[np.int8]
    labels: tuple[str, ...]
    robot: Index
    robot_names: tuple[str, ...] = ()
    events: tuple[Event, ...] = ()
    order: Index = field(init=False, repr=False, compare=False)
    pred_ptr: Index = field(init=False, repr=False, compare=False)
    pred_idx: Index = field(init=False, repr=False, compare=False)
    pred_lag: Array = field(init=False, repr=False, compare=False)
    succ_ptr: Index = field(init=False, repr=False, compare=False)
    succ_idx: Index = field(init=False, repr=False, compare=False)
    succ_lag: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        nominal = np.array(self.nominal, dtype=float).reshape(-1)
        n = nominal.size
        src = np.array(self.src, dtype=np.intp).reshape(-1)
        dst = np.array(self.dst, dtype=np.intp).reshape(-1)
        lag = np.array(self.lag, dtype=float).reshape(-1)
        kind = np.array(self.edge_kind, dtype=np.int8).reshape(-1)
        robot = np.array(self.robot, dtype=np.intp).reshape(-1)
        if not np.all(np.isfinite(nominal)):
            raise GraphError("nominal: event times must be finite (s)")
        if not (src.shape == dst.shape == lag.shape == kind.shape):
            raise GraphError("edges: src, dst, lag and edge_kind must have the same length")
        if not np.all(np.isfinite(lag)) or np.any(lag < 0):
            raise GraphError("lag: must be finite and ≥ 0 (s)")
        if len(self.labels) != n or robot.shape != (n,):
            raise GraphError("labels, robot: one per node")
        order = check_acyclic(n, src, dst, self.labels)
        pp, pi, pl = _csr(n, dst, src, lag)
        sp, si, sl = _csr(n, src, dst, lag)
        for name, a in (("nominal", nominal), ("src", src), ("dst", dst), ("lag", lag), ("edge_kind", kind),
                        ("robot", robot), ("order", order), ("pred_ptr", pp), ("pred_idx", pi), ("pred_lag", pl),
                        ("succ_ptr", sp), ("succ_idx", si), ("succ_lag", sl)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "labels", tuple(self.labels))

    @classmethod
    def from_edges(
        cls,
        nominal: ArrayLike,
        src: ArrayLike,
        dst: ArrayLike,
        lag: ArrayLike,
        labels: Sequence[str] | None = None,
        edge_kind: ArrayLike | None = None,
    ) -> DependencyGraph:
        """A graph of bare events (no robots): nominal times (s), edges and lags (s)."""
        n = np.asarray(nominal).size
        m = np.asarray(src).size
        return cls(
            np.asarray(nominal, dtype=float), np.asarray(src), np.asarray(dst), np.asarray(lag, dtype=float),
            np.zeros(m, np.int8) if edge_kind is None else np.asarray(edge_kind),
            tuple(labels) if labels is not None else tuple(f"event {k}" for k in range(n)),
            np.full(n, -1, dtype=np.intp),
        )

    @property
    def size(self) -> int:
        """Number of events."""
        return int(self.nominal.size)

    def index(self, label: str) -> int:
        """The node of an event label."""
        try:
            return self.labels.index(label)
        except ValueError:
            raise GraphError(f"no event named {label!r}") from None

    def violations(self, tol: float = 1e-9) -> Index:
        """Edges the nominal schedule breaks (nominal[v] < nominal[u] + lag − tol): indices into src/dst.

        A zone edge here means the nominal plans have two robots in one zone at once; the gated
        schedule (``propagate(graph)`` with no delay) is then later than the nominal one.
        """
        return np.flatnonzero(self.nominal[self.dst] < self.nominal[self.src] + self.lag - tol)

    def robot_events(self, robot: int) -> Index:
        """Nodes of one robot, in their own order."""
        mine = self.order[self.robot[self.order] == robot]
        return mine


# ----------------------------------------------------------------------------------------------
# the passes (plain loops, compiled on first use)


def _forward(order: Index, ptr: Index, idx: Index, lag: Array, base: Array, out: Array) -> None:
    for k in range(order.size):
        v = order[k]
        t = base[v]
        for e in range(ptr[v], ptr[v + 1]):
            c = out[idx[e]] + lag[e]
            if c > t:
                t = c
        out[v] = t


def _backward(order: Index, ptr: Index, idx: Index, lag: Array, end: float, out: Array) -> None:
    for k in range(order.size - 1, -1, -1):
        v = order[k]
        t = end
        for e in range(ptr[v], ptr[v + 1]):
            c = out[idx[e]] - lag[e]
            if c < t:
                t = c
        out[v] = t


def _reach(order: Index, ptr: Index, idx: Index, pos: Index, source: int, out: NDArray[np.bool_]) -> None:
    out[source] = True
    for k in range(pos[source] + 1, order.size):
        v = order[k]
        for e in range(ptr[v], ptr[v + 1]):
            if out[idx[e]]:
                out[v] = True
                break


@functools.cache
def _passes():  # type: ignore[no-untyped-def]
    """The passes compiled with numba (imported here, so building and checking a graph never loads it)."""
    from numba import njit

    jit = njit(cache=True, nogil=True)
    return jit(_forward), jit(_backward), jit(_reach)


@dataclass(frozen=True, slots=True)
class Propagation:
    """Result of :func:`propagate`.

    Attributes
    ----------
    times : ndarray, shape (n,)
        Release (earliest) time of every event (s).
    latest : ndarray, shape (n,)
        Latest time of every event that does not delay the end (s).
    slack : ndarray, shape (n,)
        ``latest − times`` (s, ≥ 0 up to rounding).
    end : float
        The global end: the latest release time (s).
    """

    times: Array
    latest: Array
    slack: Array
    end: float


def _delays(graph: DependencyGraph, delays: ArrayLike | None) -> Array:
    if delays is None:
        return np.zeros(graph.size)
    d = np.asarray(delays, dtype=float)
    if d.shape != (graph.size,):
        raise GraphError(f"delays: shape must be ({graph.size},), one per event (s)")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise GraphError("delays: must be finite and ≥ 0 (s)")
    return d


def propagate(graph: DependencyGraph, delays: ArrayLike | None = None, end: float | None = None) -> Propagation:
    """Release times, latest times and slack of every event under the events' own ``delays``.

    Parameters
    ----------
    graph : DependencyGraph
    delays : array_like, shape (n,), optional
        Each event's own delay (s, ≥ 0): it cannot happen before nominal + delay. Zero by default.
    end : float, optional
        The end (s) latest times are measured against; by default the latest release time.
    """
    fwd, bwd, _ = _passes()
    base = graph.nominal + _delays(graph, delays)
    times = np.empty(graph.size)
    fwd(graph.order, graph.pred_ptr, graph.pred_idx, graph.pred_lag, base, times)
    e = float(times.max()) if end is None else float(end)
    latest = np.empty(graph.size)
    bwd(graph.order, graph.succ_ptr, graph.succ_idx, graph.succ_lag, e, latest)
    return Propagation(times, latest, latest - times, e)


@dataclass(frozen=True, slots=True)
class DelayMessage:
    """What a robot tells the others: at ``time`` (s), ``robot`` predicts it will be ``delay`` (s) late.

    The delay is against the nominal schedule, at the robot's next event (or at ``node`` when given).
    """

    time: float
    robot: str
    delay: float
    node: int | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.time):
            raise GraphError("message.time: must be finite (s)")
        if not (np.isfinite(self.delay) and self.delay >= 0):
            raise GraphError("message.delay: must be finite and ≥ 0 (s)")


@dataclass(frozen=True, slots=True)
class Release:
    """New release times after a delay message.

    Attributes
    ----------
    node : int
        The event the delay was placed at.
    delays : ndarray, shape (n,)
        The events' own delays with the message applied (s).
    nodes : ndarray of intp
        The event and every event that depends on it, in topological order.
    times : ndarray
        Their new release times (s), aligned with ``nodes``.
    before : ndarray
        Their release times before the message (s).
    propagation : Propagation
        The whole graph's new times.
    """

    node: int
    delays: Array
    nodes: Index
    times: Array
    before: Array
    propagation: Propagation


def release(graph: DependencyGraph, message: DelayMessage, delays: ArrayLike | None = None) -> Release:
    """Apply a robot's predicted delay and return the new release times of everything depending on it.

    The delay is placed at ``message.node``, or else at the robot's first event, in its own order,
    whose release time under ``delays`` is ≥ ``message.time`` (its next event). It replaces that
    event's own delay. Its dependents are the events reachable from it.
    """
    d = _delays(graph, delays)
    if message.robot not in graph.robot_names:
        raise GraphError(f"message.robot: no robot named {message.robot!r}")
    r = graph.robot_names.index(message.robot)
    old = propagate(graph, d)
    if message.node is not None:
        node = int(message.node)
        if not (0 <= node < graph.size) or graph.robot[node] != r:
            raise GraphError(f"message.node: {message.node} is not an event of {message.robot}")
    else:
        mine = graph.robot_events(r)
        ahead = mine[old.times[mine] >= message.time]
        if ahead.size == 0:
            raise GraphError(f"message.time: {message.robot} has no event left after {message.time} s")
        node = int(ahead[0])
    d = d.copy()
    d[node] = message.delay
    new = propagate(graph, d)
    _, _, reach = _passes()
    pos = np.empty(graph.size, dtype=np.intp)
    pos[graph.order] = np.arange(graph.size)
    mark = np.zeros(graph.size, dtype=np.bool_)
    reach(graph.order, graph.pred_ptr, graph.pred_idx, pos, node, mark)
    nodes = graph.order[mark[graph.order]]
    return Release(node, d, nodes, new.times[nodes], old.times[nodes], new)


# ----------------------------------------------------------------------------------------------
# from routes, zones and hand-offs


_RANK = {k: i for i, k in enumerate(KINDS)}


def build_graph(routes: Sequence[Route], zones: Sequence[Zone] = (), handoffs: Sequence[Handoff] = ()) -> DependencyGraph:
    """The dependency graph of a fleet: own sequences, hand-offs and zone order.

    Parameters
    ----------
    routes : sequence of Route
        One per robot (names unique), as given to :func:`~mecanum.fleet.zones.conflict_zones`.
    zones : sequence of Zone
        Their zones, visits in nominal order.
    handoffs : sequence of Handoff

    Raises
    ------
    GraphError
        A cycle (naming its events), an unknown robot or mission in a hand-off, two robots that
        start inside one zone, or a robot that ends its route inside a zone before another's visit.
    """
    names = tuple(r.name for r in routes)
    if len(set(names)) != len(names):
        raise GraphError("routes: robot names must be unique")
    events: list[Event] = []
    nominal: list[float] = []
    mission_node: dict[tuple[int, int, str], int] = {}

    def add(ev: Event, t: float) -> int:
        events.append(ev)
        nominal.append(t)
        return len(events) - 1

    for r, route in enumerate(routes):
        s_from = np.concatenate(([0.0], route.stops[:-1]))
        first, _ = route.timing.time_at(route.stops)
        _, last = route.timing.time_at(s_from)
        for m, (s0, s1, t0, t1) in enumerate(zip(s_from.tolist(), route.stops.tolist(), last.tolist(), first.tolist())):
            for kind, s, t in (("start", s0, t0), ("arrive", s1, t1)):
                if not math.isfinite(t):
                    raise GraphError(f"{route.name}: mission {m + 1} {kind} has no finite nominal time")
                mission_node[(r, m + 1, kind)] = add(
                    Event(r, kind, m + 1, -1, float(s), f"{route.name}.mission {m + 1} {kind}"), float(t))

    zone_src: list[int] = []
    zone_dst: list[int] = []
    for z in zones:
        count: dict[int, int] = {}
        visits_of: dict[int, int] = {}
        for v in z.visits:
            visits_of[v.robot] = visits_of.get(v.robot, 0) + 1
        multi = {rb for rb, c in visits_of.items() if c > 1}
        prev_exit: int | None = None
        for k, v in enumerate(z.visits):
            if not (0 <= v.robot < len(routes)):
                raise GraphError(f"{z.name}: visit of unknown robot {v.robot}")
            rn = names[v.robot]
            count[v.robot] = count.get(v.robot, 0) + 1
            tag = f"{rn}, visit {count[v.robot]}" if v.robot in multi else rn
            if k > 0 and v.s_enter <= TOUCH:
                raise GraphError(f"{z.name}: {rn} starts inside it, but {names[z.visits[0].robot]} visits it first")
            enter = add(Event(v.robot, "enter", 0, z.index, v.s_enter, f"{z.name} enter ({tag})"), v.nominal_enter)
            if prev_exit is not None:
                zone_src.append(prev_exit)
                zone_dst.append(enter)
            if math.isinf(v.nominal_exit):
                if k < len(z.visits) - 1:
                    raise GraphError(f"{z.name}: {rn} ends its route inside it, before "
                                     f"{names[z.visits[k + 1].robot]}'s visit")
                prev_exit = None
                continue
            prev_exit = add(Event(v.robot, "exit", 0, z.index, v.s_exit, f"{z.name} exit ({tag})"), v.nominal_exit)

    src: list[int] = []
    dst: list[int] = []
    lag: list[float] = []
    kind: list[int] = []
    robot = np.array([e.robot for e in events], dtype=np.intp)
    nom = np.array(nominal, dtype=float)
    by_robot: list[list[int]] = [[] for _ in routes]
    for k, ev in enumerate(events):
        by_robot[ev.robot].append(k)
    for mine in by_robot:
        mine.sort(key=lambda k: (events[k].s, _RANK[events[k].kind], nominal[k]))
        for u, v in zip(mine[:-1], mine[1:]):
            src.append(u)
            dst.append(v)
            lag.append(max(0.0, nominal[v] - nominal[u]))
            kind.append(0)

    for h, ho in enumerate(handoffs):
        ends = []
        for part, (rn, m), kd in (("before", ho.before, "arrive"), ("after", ho.after, "start")):
            if rn not in names:
                raise GraphError(f"handoffs[{h}].{part}: no robot named {rn!r}")
            key = (names.index(rn), int(m), kd)
            if key not in mission_node:
                raise GraphError(f"handoffs[{h}].{part}: {rn} has no mission {m}")
            ends.append(mission_node[key])
        if not (np.isfinite(ho.lag) and ho.lag >= 0):
            raise GraphError(f"handoffs[{h}].lag: must be finite and ≥ 0 (s)")
        src.append(ends[0])
        dst.append(ends[1])
        lag.append(float(ho.lag))
        kind.append(1)

    src += zone_src
    dst += zone_dst
    lag += [0.0] * len(zone_src)
    kind += [2] * len(zone_src)
    s_a, d_a, l_a = np.array(src, dtype=np.intp), np.array(dst, dtype=np.intp), np.array(lag, dtype=float)
    # own lags rounded down so that nominal[u] + lag ≤ nominal[v] in floating point: the nominal
    # schedule is then a fixed point of the propagation, exactly
    own = np.array(kind) == 0
    while True:
        over = own & (nom[s_a] + l_a > nom[d_a]) & (l_a > 0.0)  # a lag of 0 is as low as it goes
        if not np.any(over):
            break
        l_a[over] = np.maximum(0.0, np.nextafter(l_a[over], 0.0))
    return DependencyGraph(
        nom, s_a, d_a, l_a,
        np.array(kind, dtype=np.int8), tuple(e.label for e in events), robot, names, tuple(events),
    )
