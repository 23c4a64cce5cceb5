"""The fleet's deciding pass: a discrete-event coordinator over the robots' references (docs/fleet.md).

:class:`FleetCoordinator` holds the run's state — each robot's supervisor and reference, the graph
events that happened, the gates robots wait at, the messages — and processes typed events
(:class:`Pending`, of a :class:`Kind`) in the order of the fleet's sample clock, one handler per
kind: a robot's own blockage starts or ends (``on_own``), it reaches its next gate's decision point
(``on_gate``: go on if every other robot's event the gate waits on has happened, else brake and
wait), a graph event happens (``on_node``: may open a waiting robot's gate, ``on_release``), a delay
message arrives (``on_deliver``, shared policy: a robot that would wait re-plans to pass the gate
moving when it is predicted to open; ``reorder``: a visit may also swap with the one before it).
:meth:`FleetCoordinator.run` returns the :class:`FleetDecisions` the tracking pass
(:mod:`mecanum.fleet.tracking`) replays.

Online, the same object is fed with what happens in time order: :meth:`~FleetCoordinator.blocked`
and :meth:`~FleetCoordinator.cleared` report a robot's blockages as they begin and end (a live
robot's sonar instead of the scenario's scripted obstacles), :meth:`~FleetCoordinator.advance`
processes everything up to a time, :meth:`~FleetCoordinator.reference` is the reference to send
each robot. Fed with a scenario's blockages as reports, it decides exactly what the offline pass does.

Times in s on the fleet's sample clock (sample K at T0 + K Ts, T0 the earliest robot start),
progress in m along each robot's path.
"""

from __future__ import annotations

import bisect
import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np

from mecanum.fleet import DependencyGraph
from mecanum.fleet.graph import EDGE_KINDS
from mecanum.fleet.passes import no_collection
from mecanum.fleet.reorder import ZoneOrders
from mecanum.fleet.results import Message, Swap, Wait, WaitKind
from mecanum.fleet.scenario import (
    AT_GATE,
    FleetPlan,
    FleetPolicy,
    FleetScenario,
    decision_sample,
    fleet_policy_problem,
    plan_fleet,
    reached,
    robot_horizon,
    robot_policy,
    robot_seed,
    stop_point,
)
from mecanum.model.missions import NominalPlan
from mecanum.model.profiles import InfeasibleProfileError, PiecewiseProfile, ProfileError, fit_between, min_time
from mecanum.model.sensors import ObstacleMonitor
from mecanum.reconfig.policies import mission_at, replan
from mecanum.reconfig.supervisor import LookEvent, Supervisor
from mecanum.scenario.spec import Scenario
from mecanum.sim.lanes import last_index, sample_index
from mecanum.sim.simulate import resolve

__all__ = ["Kind", "Pending", "FleetCoordinator", "FleetDecisions", "decide_fleet"]

_OWN = EDGE_KINDS.index("own")


def _node_time(p: PiecewiseProfile, s: float, leave: bool) -> float:
    """When profile ``p`` is first at (``leave`` False) or last at (True) progress ``s`` (s); inf if never."""
    if not reached(p, s):
        return math.inf
    first, last = p.time_at(s)
    return float(last if leave else first)


class _Robot:
    """One robot in the deciding pass."""

    def __init__(self, i: int, name: str, spec: Scenario, nominal: NominalPlan, own: list[int],
                 offset: int, cross_in: np.ndarray, cross_out: np.ndarray) -> None:
        self.i, self.name, self.spec, self.nominal = i, name, spec, nominal
        self.ts = spec.controller.sample_time
        self.t0 = spec.global_mission.start_time
        self.offset = offset
        monitor = ObstacleMonitor(spec.obstacles, spec.sonar, nominal.path)
        self.sup = Supervisor(nominal, monitor, spec.policy, spec.limits)  # type: ignore[arg-type]
        self.own_ks = sorted({sample_index(t, self.t0, self.ts) for b in monitor.blockages for t in (b.start, b.end)})
        self.changes: dict[int, PiecewiseProfile] = {}
        self.version = 0
        mine = own
        self.all_nodes = mine
        self.gates = [v for v in mine if cross_in[v]]  # events another robot's event must precede
        self.gate_ptr = 0
        # the events another robot's event waits for: the only ones whose happening is an event of
        # the pass (the others' times are read off the final reference at the end)
        self.nodes = [v for v in mine if cross_out[v]]
        self.node_ptr = 0
        self.next_dep = self.nodes + [None]
        self.waiting: int | None = None
        self.wait_since = math.nan
        self.waits: list[Wait] = []
        self.published: dict[int, float] = {}
        self.slowed: set[int] = set()
        self.budget_k = spec.budget.max_samples - 1
        self._end: tuple[int, int] = (-1, 0)
        self._times: tuple[int, dict[int, float]] = (-1, {})
        self.kd: int | None = None  # global sample of the next gate's decision point
        self.live: set[str] = set()  # blockages reported from outside, in force
        self.said_stop = False  # reorder: its last message said it is stopped
        lim = spec.limits
        #: reorder: how long before a gate (s) it decides at it, at most: braking from v_max takes
        #: v_max / (2 d_max) of lead at cruise, and a sample either side
        self.lead = lim.v_max / (2.0 * lim.d_max) + 2.0 * self.ts

    @property
    def progress(self) -> PiecewiseProfile:
        return self.sup.progress

    def next_gate(self) -> int | None:
        """The gate the robot decides at next (a graph event), None when it has passed them all."""
        return self.gates[self.gate_ptr] if self.gate_ptr < len(self.gates) else None

    def node_time(self, v: int, s_of: list[float], leave: list[bool]) -> float:
        """When the current reference does graph event ``v`` (one of this robot's, at or after
        ``node_ptr``): computed for the next ``_CHUNK`` events at once per reference."""
        cache = self._times
        if cache[0] != self.version or v not in cache[1]:
            upto = self.nodes[self.node_ptr:self.node_ptr + _CHUNK]
            if v not in upto:
                upto = [v]
            p = self.progress
            q = np.array([s_of[u] for u in upto])
            first, last = p.time_at(q)
            reach = p.p_end >= q - AT_GATE * np.maximum(1.0, np.abs(q))
            times = np.where(reach, np.where([leave[u] for u in upto], last, first), np.inf)
            cache = self._times = (self.version, dict(zip(upto, times.tolist())))
        return cache[1][v]

    def end(self, n_cap: int) -> int:
        """The robot's last sample (its own) under its current reference."""
        if self._end[0] != self.version:
            self._end = (self.version, last_index(self.progress, self.nominal, self.t0, self.ts, n_cap,
                                                  self.spec.horizon is None))
        return self._end[1]


@dataclass(frozen=True, slots=True)
class FleetDecisions:
    """What the deciding pass decided, per robot and for the fleet.

    Attributes
    ----------
    specs : tuple of Scenario
        Each robot's resolved scenario (seed, policy, obstacles drawn).
    plan : FleetPlan
    profiles : tuple of PiecewiseProfile
        Each robot's final reference progress (m along its path).
    changes : tuple of dict
        Per robot, sample index (its own) → the reference from that sample on.
    events : tuple of list
        Per robot, the Supervisor's events ``(k, kind, names)``.
    happened : ndarray
        Time (s) each graph event happened; NaN if never within the run.
    waits : tuple of Wait
    messages : tuple of Message
    wait_time : ndarray
        Per robot, total time held at gates (s).
    deadlock : tuple of str
        Robots held for ever: each waits for robots held in turn, none of whose runs ended (empty
        for a fleet ``validate`` accepts; a failure of the run).
    deliveries : tuple of (float, float, int)
        Per message delivered: its delivery time (s), the wall time (s) spent acting on it (the
        re-plans of the robots it reached, their own messages sent), and how many robots re-planned.
    last_sample : tuple of int
        Per robot, the last sample (its own index) of its run: the tracking pass runs exactly this
        far, so that no event is decided past the end of the run that tracks it.
    unfinished : tuple of (str, str)
        ``(robot, reason)`` for every robot that did not complete: its run ended at its horizon or
        the sample budget, it was held at the end by such a run, or a deadlock.
    swaps : tuple of Swap
        The zone visits re-ordered at run time (``reorder`` policy), in time order.
    orders : tuple of tuple of int
        Per zone of ``plan.zones``, its visits (indices into the zone's ``visits``) in the order
        they were granted; empty when no swap was made (the nominal order).
    """

    specs: tuple[Scenario, ...]
    plan: FleetPlan
    profiles: tuple[PiecewiseProfile, ...]
    changes: tuple[dict[int, PiecewiseProfile], ...]
    events: tuple[list, ...]
    happened: np.ndarray
    waits: tuple[Wait, ...]
    messages: tuple[Message, ...]
    wait_time: np.ndarray
    deadlock: tuple[str, ...]
    deliveries: tuple[tuple[float, float, int], ...] = ()
    last_sample: tuple[int, ...] = ()
    unfinished: tuple[tuple[str, str], ...] = ()
    swaps: tuple[Swap, ...] = ()
    orders: tuple[tuple[int, ...], ...] = ()


def _specs(fleet: FleetScenario, seed: int, policy: str) -> tuple[Scenario, ...]:
    specs = []
    first = min(r.scenario.global_mission.start_time for r in fleet.robots)
    for i, r in enumerate(fleet.robots):
        sc = r.scenario
        own = robot_horizon(fleet.horizon, sc.global_mission.start_time, first, sc.controller.sample_time)
        if fleet.horizon is not None and sc.horizon != own:
            sc = sc.with_changes(horizon=own)
        specs.append(resolve(sc, robot_seed(seed, i), robot_policy(policy)))  # type: ignore[arg-type]
    return tuple(specs)


class Kind(IntEnum):
    """The kinds of event of the deciding pass (:class:`Pending`)."""

    NODE = 0  #: the robot's next graph event may have happened (its reference reached it)
    DELIVER = 1  #: a delay message arrives (shared policy)
    OWN = 2  #: one of the robot's own blockages starts or ends
    GATE = 3  #: the robot is at the decision point of its next gate
    RELEASE = 4  #: the gate the robot waits at may open
    REPORT = 5  #: a blockage reported from outside begins or ends (a live robot's sonar)


class Pending(NamedTuple):
    """An event of the deciding pass, ordered by the fleet's sample ``K``, then ``priority`` (graph
    events before messages before the rest), then the order it was scheduled in (``seq``).

    ``version``: the robot's reference version it was computed for (a node or gate event of an
    older reference is stale); ``gate``: the robot's gate index (gate events); ``node`` and
    ``t_pred`` (s): the event a message is about and its predicted time (deliveries); ``name``
    and ``active`` (reports): the blockage and whether it begins; ``plan``
    and ``stopped_at`` (reorder): the sender's reference when it sent the message, or where it
    stood (m) when the message says it is stopped; ``report``: a reorder report (stopped, moving
    again), not a shared delay prediction."""

    K: int
    priority: int
    seq: int
    robot: int
    kind: Kind
    version: int = -1
    gate: int = -1
    node: int = -1
    t_pred: float = math.nan
    plan: PiecewiseProfile | None = None
    stopped_at: float = math.nan
    report: bool = False
    name: str = ""
    active: bool = False


class FleetCoordinator:
    """The deciding pass of one fleet run (see the module notes): every robot's references, the
    gates' waits, the graph events' times and the messages, for the run of ``seed`` under
    ``policy``. :meth:`run` processes the events in order and returns the :class:`FleetDecisions`;
    each kind of event has its own handler (``on_node``, ``on_deliver``, ``on_own``, ``on_gate``,
    ``on_release``)."""

    def __init__(self, fleet: FleetScenario, seed: int, policy: FleetPolicy, fplan: FleetPlan | None = None) -> None:
        if (problem := fleet_policy_problem(policy)) is not None:
            raise ValueError(f"policy: {problem}, got {policy!r}")
        self.fleet = fleet
        self.plan = fp = plan_fleet(fleet) if fplan is None else fplan
        self.graph = graph = fp.graph
        self.specs = specs = _specs(fleet, seed, policy)
        self.ts = specs[0].controller.sample_time
        self.T0 = min(sp.global_mission.start_time for sp in specs)
        offsets = [int(round((sp.global_mission.start_time - self.T0) / self.ts)) for sp in specs]
        n = graph.size
        self.ev = graph.events
        self.robot_of: list[int] = graph.robot.tolist()  # each event's robot, as Python ints
        self.is_enter = [e.kind == "enter" for e in self.ev]
        self.happened = np.full(n, math.nan)
        self.predicted = np.full(n, math.nan)  # what the messages delivered say (s)
        self.leave = [e.kind in ("start", "exit") for e in self.ev]
        self.s_of = [e.s for e in self.ev]
        self.cross_pred: list[list[tuple[int, float]]] = [[] for _ in range(n)]
        self.cross_succ: list[list[int]] = [[] for _ in range(n)]
        # the edges a gate waits on: from another robot's events (a robot's own next visit of a zone it
        # has just left comes after that exit by its own order: it never waits for itself)
        cross = np.flatnonzero((graph.edge_kind != _OWN) & (graph.robot[graph.src] != graph.robot[graph.dst]))
        for u, v, lag in zip(graph.src[cross].tolist(), graph.dst[cross].tolist(), graph.lag[cross].tolist()):
            self.cross_pred[v].append((u, lag))
            self.cross_succ[u].append(v)
        cross_in = np.array([bool(c) for c in self.cross_pred])
        cross_out = np.array([bool(c) for c in self.cross_succ])
        self.reorder = policy == "reorder"
        self.orders: ZoneOrders | None = None
        self.swaps: list[Swap] = []
        self.view: dict[int, tuple[float, float, PiecewiseProfile | None]] = {}
        self.zone_names = {z.index: z.name for z in fp.zones}
        if self.reorder:
            self.orders = ZoneOrders(graph)
            self.first_index = {e: j for seq in self.orders.seq.values() for j, (e, _) in enumerate(seq)}
        topo = graph.order[np.argsort(graph.robot[graph.order], kind="stable")]  # each robot's events in order
        cuts = np.searchsorted(graph.robot[topo], np.arange(len(specs) + 1))
        self.robots = [_Robot(i, r.name, sp, nm, topo[cuts[i]:cuts[i + 1]].tolist(), off, cross_in, cross_out)
                       for i, (r, sp, nm, off) in enumerate(zip(fleet.robots, specs, fp.nominals, offsets))]
        self.seed = int(seed)
        self.rngs: dict[tuple[int, int], np.random.Generator] = {}  # message losses: see loss_rng
        self.messages: list[Message] = []
        self.deliveries: list[tuple[float, float, int]] = []
        self.replans = 0
        self.shared = policy in ("shared", "reorder")
        self.rank = np.empty(n, dtype=np.intp)  # each event's place in its robot's own order
        for rb in self.robots:
            self.rank[rb.all_nodes] = np.arange(len(rb.all_nodes))
        self.heap: list[Pending] = []
        self.seq = 0
        self.n_cap = [min(rb.budget_k, _cap(rb)) for rb in self.robots]
        self.handled = 0  # events acted on (stale ones skipped): the pass's unit of work
        self.started = False
        self.K_now = 0  # the fleet's sample processed up to

    # --- the event queue -------------------------------------------------------------------------

    def push(self, K: int, priority: int, r: int, kind: Kind, version: int = -1, **data: Any) -> None:
        """Schedule an event of robot ``r`` at the fleet's sample ``K``."""
        self.seq += 1
        heapq.heappush(self.heap, Pending(K, priority, self.seq, r, kind, version, **data))

    def time_of(self, K: int) -> float:
        """The time (s) of the fleet's sample ``K``."""
        return self.T0 + self.ts * K

    def global_k(self, t: float) -> int:
        """The fleet's sample at time ``t`` (s)."""
        return sample_index(t, self.T0, self.ts)

    def run(self, finished: Callable[[list[int]], None] | None = None) -> FleetDecisions:
        """Process every event in order; the decisions of the run (the offline pass: the robots'
        own blockages are the scenarios' obstacles).

        The robots are taken a connected component of the graph at a time (:meth:`components`):
        nothing of one reaches another (gates, messages and swaps travel along the graph's edges,
        each robot draws its own message losses), so each component's events in time order are
        the whole run's, restricted to it — the same decisions as one pass over all. After each
        component, ``finished(robots)`` is called with its robots' indices: their references,
        events and last samples (:meth:`robot_decisions`) are final."""
        self.start()
        comps = self.components()
        comp_of = np.empty(len(self.robots), dtype=np.intp)
        for c, members in enumerate(comps):
            comp_of[members] = c
        parts: list[list[Pending]] = [[] for _ in comps]
        for e in self.heap:
            parts[comp_of[e.robot]].append(e)
        for members, part in zip(comps, parts):
            heapq.heapify(part)
            self.heap = part
            self.advance(math.inf)
            if finished is not None:
                finished(members)
        return self.decisions()

    def components(self) -> list[list[int]]:
        """The robots in groups that no edge of the graph between two robots joins (hand-offs, zone
        orders: a swap only re-orders the visitors of one zone, who are joined already), each group's
        indices ascending, the groups by their first robot."""
        parent = list(range(len(self.robots)))

        def root(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        robot_of = self.robot_of
        for v, preds in enumerate(self.cross_pred):
            for u, _ in preds:
                a, b = root(robot_of[u]), root(robot_of[v])
                if a != b:
                    parent[max(a, b)] = min(a, b)
        groups: dict[int, list[int]] = {}
        for i in range(len(self.robots)):
            groups.setdefault(root(i), []).append(i)
        return list(groups.values())

    def robot_decisions(self, i: int) -> tuple[dict[int, PiecewiseProfile], list[LookEvent], int]:
        """Robot ``i``'s decided references by its own sample, its supervisor's events and its last
        sample — what its tracking replays."""
        rb = self.robots[i]
        return rb.changes, list(rb.sup.events), rb.end(self.n_cap[i])

    def loss_rng(self, robot: int, stream: int) -> np.random.Generator:
        """Robot ``robot``'s draws of message losses: ``default_rng([seed, stream, robot])``, stream 3
        for its delay messages, 4 for the reorder policy's stop reports (so shared's draws are the
        same with or without them); a robot's own, so the order robots are processed in changes none."""
        key = (robot, stream)
        rng = self.rngs.get(key)
        if rng is None:
            rng = self.rngs[key] = np.random.default_rng([self.seed, stream, robot])
        return rng

    # --- online: fed with what happens, in time order -----------------------------------------------

    def start(self) -> None:
        """Schedule each robot's first gate and graph event and its scripted blockages (once)."""
        if self.started:
            return
        self.started = True
        for rb in self.robots:
            for k in rb.own_ks:
                self.push(k + rb.offset, 2, rb.i, Kind.OWN)
            self.schedule(rb, 0)

    def advance(self, t: float) -> float:
        """Process every event up to time ``t`` (s; ``inf``: all); returns the time (s) of the next
        pending event (``inf`` when none). What was decided is in :meth:`reference` and, at the end,
        :meth:`decisions`."""
        self.start()
        K_end = math.inf if math.isinf(t) else self.global_k(t)
        handlers = {Kind.NODE: self.on_node, Kind.DELIVER: self.on_deliver, Kind.OWN: self.on_own,
                    Kind.GATE: self.on_gate, Kind.RELEASE: self.on_release, Kind.REPORT: self.on_report}
        while self.heap and self.heap[0].K <= K_end:
            e = heapq.heappop(self.heap)
            self.K_now = max(self.K_now, e.K)
            rb = self.robots[e.robot]
            if e.kind not in (Kind.DELIVER, Kind.REPORT) and e.K - rb.offset > rb.end(self.n_cap[e.robot]):
                continue  # past the robot's run (the tracking pass looks no further either)
            if e.kind in (Kind.NODE, Kind.GATE) and e.version != rb.version or e.kind == Kind.GATE and (
                    rb.gate_ptr >= len(rb.gates) or e.gate != rb.gates[rb.gate_ptr]):
                continue  # stale: computed for an older reference, or a gate already passed
            handlers[e.kind](rb, e)
            self.handled += 1
        if not math.isinf(t):
            self.K_now = max(self.K_now, int(K_end))
        return self.time_of(self.heap[0].K) if self.heap else math.inf

    def blocked(self, robot: str, t: float, name: str = "reported") -> None:
        """Robot ``robot``'s way is blocked from time ``t`` (s) on by ``name`` (a live robot's sonar,
        an operator): its reference stops at the sample of ``t``, as for a scripted blockage."""
        self.report(robot, t, name, True)

    def cleared(self, robot: str, t: float, name: str = "reported") -> None:
        """The blockage ``name`` of robot ``robot`` ends at time ``t`` (s): its reference is
        re-planned by its policy (unless another blockage or a gate still holds it)."""
        self.report(robot, t, name, False)

    def report(self, robot: str, t: float, name: str, active: bool) -> None:
        """Queue a blockage report (see :meth:`blocked`); ``t`` must not be before what was processed."""
        if robot not in self.fleet.names:
            raise ValueError(f"robot: no robot named {robot!r}")
        if not math.isfinite(t):
            raise ValueError(f"t: must be finite (s), got {t!r}")
        K = self.global_k(t)
        if K < self.K_now:
            raise ValueError(f"t: {t:g} s is before the coordinator's time {self.time_of(self.K_now):g} s "
                             "(reports come in time order)")
        self.start()
        self.push(K, 2, self.fleet.names.index(robot), Kind.REPORT, name=name, active=active)

    def reference(self, robot: str) -> PiecewiseProfile:
        """Robot ``robot``'s current reference: progress (m along its path) against time (s)."""
        return self.robots[self.fleet.names.index(robot)].progress

    def held_at(self, robot: str) -> str | None:
        """The gate (graph label) robot ``robot`` is held at, or None."""
        rb = self.robots[self.fleet.names.index(robot)]
        return None if rb.waiting is None else self.graph.labels[rb.waiting]

    def waiting_for(self, robot: str) -> tuple[str, ...]:
        """The robots whose events the gate robot ``robot`` is held at waits on and that have not
        happened yet (empty when it is not held)."""
        rb = self.robots[self.fleet.names.index(robot)]
        if rb.waiting is None:
            return ()
        return tuple(dict.fromkeys(self.robots[int(self.graph.robot[u])].name for u, _ in self.cross_pred[rb.waiting]
                                   if math.isnan(self.happened[u])))

    def state(self, robot: str) -> tuple[bool, tuple[str, ...], list]:
        """Robot ``robot``'s reference now: whether it is stopped, what blocks it (its blockages,
        reported ones, the gate it is held at), and its events ``(k, kind, names)`` so far (k: the
        robot's own sample)."""
        sup = self.robots[self.fleet.names.index(robot)].sup
        return sup.stopped, tuple(sorted(sup.active)), sup.events

    # --- the handlers, one per kind of event --------------------------------------------------------

    def on_node(self, rb: _Robot, e: Pending) -> None:
        """The robot's graph events up to now have happened: record them, release the robots they
        open gates for, schedule its next one and publish its delay."""
        K, t = e.K, self.time_of(e.K)
        moved = False
        while rb.node_ptr < len(rb.nodes):
            v = rb.nodes[rb.node_ptr]
            tv = rb.node_time(v, self.s_of, self.leave)
            if not tv <= t + 1e-12:
                break
            self.happened[v] = tv
            rb.node_ptr += 1
            moved = True
            for w in self.cross_succ[v]:  # a robot waiting at a gate this opens
                self.recheck(w, K)
        if moved and rb.node_ptr < len(rb.nodes):
            v = rb.nodes[rb.node_ptr]
            tv = rb.node_time(v, self.s_of, self.leave)
            if math.isfinite(tv):
                self.push(max(self.global_k(tv), K), 0, rb.i, Kind.NODE, rb.version)
            self.publish(rb, K)

    def on_deliver(self, rb: _Robot, e: Pending) -> None:
        """A delay message arrives: the robots whose next gate depends on its event may re-plan."""
        wall, before = time.perf_counter(), self.replans
        if not e.report:  # a report (stopped, moving again) is for re-ordering only
            self.predicted[e.node] = e.t_pred
        if self.reorder:  # what the sender said of itself: its plan, or that it is stopped
            self.view[rb.i] = (self.time_of(e.K) - self.fleet.message_latency, e.stopped_at, e.plan)
            self.reorder_behind(rb, e.K)
        if not e.report:
            for w in self.cross_succ[e.node]:
                self.consider(self.robots[int(self.graph.robot[w])], e.K)
        self.deliveries.append((self.time_of(e.K), time.perf_counter() - wall, self.replans - before))

    def on_own(self, rb: _Robot, e: Pending) -> None:
        """One of the robot's own blockages starts or ends: its supervisor acts (a robot held at a
        gate stays held: the gate blocks its way too)."""
        reported = (self.graph.labels[rb.waiting],) if rb.waiting is not None else ()
        if self.act(rb, e.K, reported):
            self.schedule(rb, e.K)
            self.publish(rb, e.K)

    def on_report(self, rb: _Robot, e: Pending) -> None:
        """A blockage reported from outside begins or ends: as :meth:`on_own`."""
        if e.active:
            rb.live.add(e.name)
        else:
            rb.live.discard(e.name)
        self.on_own(rb, e)

    def on_gate(self, rb: _Robot, e: Pending) -> None:
        """The robot is at its next gate's decision point: go on if the gate is open, else stop
        before it and wait."""
        K, t = e.K, self.time_of(e.K)
        g = rb.gates[rb.gate_ptr]
        if self.gate_open(g, t) or self.reorder and self.try_swaps(rb, g, K, at_decision=True) and self.gate_open(g, t):
            rb.gate_ptr += 1
            self.schedule(rb, K, changed=False)
            self.consider(rb, K)
            return
        rb.waiting = g
        rb.wait_since = t
        self.act(rb, K, (self.graph.labels[g],))
        self.schedule(rb, K)
        self.recheck(g, K)  # every predecessor happened already: only the lag is left

    def on_release(self, rb: _Robot, e: Pending) -> None:
        """The gate the robot waits at may be open: if so, record the wait and re-plan it on."""
        K, t = e.K, self.time_of(e.K)
        g = rb.waiting
        if g is None or not self.gate_open(g, t):
            return
        rb.waits.append(Wait(rb.name, self.graph.labels[g], self.waits_for(g), rb.wait_since, t, self.gate_kind(g)))
        rb.waiting = None
        rb.gate_ptr += 1
        self.act(rb, K, ())
        self.schedule(rb, K)
        self.publish(rb, K)
        self.consider(rb, K)

    # --- gates ---------------------------------------------------------------------------------------

    def gate_open(self, g: int, t: float) -> bool:
        """Whether every other robot's event gate ``g`` waits on has happened, lag included, by ``t`` (s)."""
        return all(not math.isnan(self.happened[u]) and self.happened[u] + lag <= t + 1e-9 for u, lag in self.cross_pred[g])

    def open_time(self, g: int) -> float | None:
        """When gate ``g`` opens (s), once every event it waits on has happened; None before."""
        if any(math.isnan(self.happened[u]) for u, _ in self.cross_pred[g]):
            return None
        return max((self.happened[u] + lag for u, lag in self.cross_pred[g]), default=-math.inf)

    def gate_kind(self, g: int) -> WaitKind:
        """What gate ``g`` is: a mission's start waiting for a hand-off, else a zone's entry."""
        return "hand-off" if self.ev[g].kind == "start" else "zone"

    def waits_for(self, g: int) -> tuple[str, ...]:
        """The robots gate ``g`` waits on, in the graph's order."""
        return tuple(dict.fromkeys(self.robots[int(self.graph.robot[u])].name for u, _ in self.cross_pred[g]))

    def schedule(self, rb: _Robot, K: int, changed: bool = True) -> None:
        """(Re)schedule the robot's next graph event (after its reference ``changed``) and its next
        gate decision."""
        if changed:
            rb.version += 1
        if changed and rb.node_ptr < len(rb.nodes):
            v = rb.nodes[rb.node_ptr]
            t = rb.node_time(v, self.s_of, self.leave)
            if math.isfinite(t):
                self.push(max(self.global_k(t), K), 0, rb.i, Kind.NODE, rb.version)
        rb.kd = None
        if rb.waiting is None and rb.gate_ptr < len(rb.gates):
            kd = rb.kd = self.decision(rb, K)
            if kd is not None:
                self.push(kd, 2, rb.i, Kind.GATE, rb.version, gate=rb.gates[rb.gate_ptr])

    def decision(self, rb: _Robot, K: int) -> int | None:
        """Global sample of the robot's next gate decision (:func:`~mecanum.fleet.scenario.decision_sample`
        from the fleet's sample ``K`` on); None if its reference does not get there."""
        k = decision_sample(rb.progress, rb.sup.limits, rb.t0, rb.ts, self.s_of[rb.gates[rb.gate_ptr]],
                            max(K - rb.offset, 0), rb.budget_k)
        return None if k is None else k + rb.offset

    def act(self, rb: _Robot, K: int, reported: tuple[str, ...]) -> bool:
        """The robot's supervisor looks at the fleet's sample ``K`` with ``reported`` blocking its
        way; whether its reference changed (recorded for the tracking pass)."""
        k = K - rb.offset
        if rb.live:  # blockages reported from outside
            reported = reported + tuple(sorted(rb.live))
        # the robot's own clock, as its lane's (t0 + k Ts): the fleet's T0 + K Ts can round below a
        # blockage's end at the sample it ends, and the robot would stay stopped for ever
        changed = rb.sup.look(k, rb.t0 + rb.ts * k, _NO_PROBE, reported)
        if changed:
            rb.changes[k] = rb.sup.progress
        return changed

    # --- the shared policy: messages and slow-downs ----------------------------------------------------

    def next_dependency(self, rb: _Robot) -> int | None:
        """The robot's next event that another robot's event waits for (None when none is left)."""
        if not self.reorder:
            return rb.next_dep[rb.node_ptr]
        return next((v for v in rb.nodes[rb.node_ptr:] if self.cross_succ[v]), None)

    def publish(self, rb: _Robot, K: int) -> None:
        """Shared policy: tell the others the predicted delay at the next dependency, if late.
        Reorder: also that the robot is stopped (by a blockage or a gate), and its plan once it
        moves again."""
        if not self.shared:
            return
        nxt = self.next_dependency(rb)
        if nxt is None:
            return
        if rb.sup.stopped:
            if self.reorder and not rb.said_stop:  # a lower bound: from rest where it stands, now
                rb.said_stop = True
                t = self.time_of(K)
                s = float(rb.progress.state3(rb.t0 + rb.ts * max(K - rb.offset, 0))[0])
                t_pred = t + self.run_time(rb, s, self.s_of[nxt])
                self.send(rb, K, t_pred, nxt, 4, stopped_at=s, report=True)
            return
        t_pred = rb.node_time(nxt, self.s_of, self.leave)
        if not math.isfinite(t_pred):
            return
        d = t_pred - self.graph.nominal[nxt]
        if d <= self.ts or abs(d - rb.published.get(nxt, 0.0)) <= self.ts:
            if rb.said_stop:  # moving again: its plan, as a report (the shared messages as they were)
                rb.said_stop = False
                self.send(rb, K, t_pred, nxt, 4, plan=rb.progress, report=True)
            return
        rb.said_stop = False
        rb.published[nxt] = d
        self.send(rb, K, t_pred, nxt, 3, plan=rb.progress if self.reorder else None)

    def send(self, rb: _Robot, K: int, t_pred: float, node: int, stream: int, **data: Any) -> None:
        """Send the robot's message about ``node`` (predicted at ``t_pred``, s): lost with the
        fleet's probability (drawn from the robot's ``stream``, :meth:`loss_rng`), else delivered
        after its latency."""
        t = self.time_of(K)
        fleet = self.fleet
        lost = fleet.message_loss > 0 and self.loss_rng(rb.i, stream).random() < fleet.message_loss
        at = math.nan if lost else t + fleet.message_latency
        self.messages.append(Message(t, rb.name, float(t_pred - self.graph.nominal[node]), self.graph.labels[node], at))
        if not lost:
            self.push(max(self.global_k(at), K), 1, rb.i, Kind.DELIVER, node=node, t_pred=t_pred, **data)

    # --- the reorder policy: swapping two robots' visits of a zone ---------------------------------------

    @property
    def zone_orders(self) -> ZoneOrders:
        """The zones' visit orders as they change (the ``reorder`` policy only)."""
        if self.orders is None:
            raise RuntimeError("zone orders change under the reorder policy only")
        return self.orders

    def seen(self, u: int, t: float) -> float:
        """When event ``u`` happened (s), if it has by ``t`` (s) — also an event no gate waited on
        till now, off its robot's reference —, else :meth:`known`."""
        if math.isnan(self.happened[u]):
            r = self.robots[int(self.graph.robot[u])]
            tu = _node_time(r.progress, self.s_of[u], self.leave[u])
            if tu <= t + 1e-12:
                return tu
        return self.known(u)

    def run_time(self, rb: _Robot, s0: float, s1: float) -> float:
        """The least time (s) the robot takes from rest at ``s0`` to ``s1`` (m): a lower bound."""
        dist = s1 - s0
        if dist <= 0.0:
            return 0.0
        lim = rb.sup.limits
        v1 = min(lim.v_max, math.sqrt(2.0 * lim.a_max * dist)) * (1.0 - 1e-9)
        try:
            return min_time(0.0, 0.0, dist, v1, lim)
        except ProfileError:
            return dist / lim.v_max

    def predict_entry(self, rb: _Robot, g: int, t: float) -> float:
        """When the robot will enter at gate ``g`` (s), as far as the others know at ``t`` (s):
        from where it is held at a gate (the coordinator's own decision) or stopped (its message),
        at the earliest; else on the plan its last message carried; else on time (nominal)."""
        s_g = self.s_of[g]
        if rb.waiting is not None:
            w = rb.waiting
            opens = max((self.known(u) + lag for u, lag in self.cross_pred[w]), default=t)
            return max(t, opens) + self.run_time(rb, self.s_of[w], s_g)
        view = self.view.get(rb.i)
        if view is None:
            return max(t, float(self.graph.nominal[g]))
        sent, stopped_at, plan = view
        if not math.isnan(stopped_at):
            return max(t, sent) + self.run_time(rb, stopped_at, s_g)
        tt = _node_time(plan, s_g, False) if plan is not None else math.inf
        return max(t, tt if math.isfinite(tt) else float(self.graph.nominal[g]))

    def swap_gain(self, rb: _Robot, g: int, K: int, at_decision: bool) -> float | None:
        """Whether robot ``rb``'s visit at gate ``g`` should go ahead of the visit before it in its
        zone: the time (s) it would otherwise wait, or None. The swap must cost the other robot
        nothing as predicted — ``rb`` passes through and leaves (without waiting for anyone else)
        before the other reaches its decision point — and neither has passed its decision point
        for the zone (``rb`` is at it, or before it)."""
        orders = self.zone_orders
        prev = orders.previous(g)
        if prev is None or prev[1] is None:
            return None
        a_enter, a_exit = prev
        ar = self.robots[int(self.graph.robot[a_enter])]
        if ar is rb or not self.can_stop(ar, a_enter, K):
            return None  # the other is in the zone, or has passed its decision point for it
        b_exit = orders.exit_of(g)
        if b_exit is None:
            return None
        t = self.time_of(K)
        if at_decision or rb.waiting == g:
            t_bd = t
        elif rb.kd is not None:
            t_bd = self.time_of(rb.kd)
        else:
            return None
        before = orders.previous(a_enter)
        if before is not None and before[1] is not None and int(self.graph.robot[before[1]]) != rb.i \
                and self.seen(before[1], t) > t_bd + 1e-9:
            return None  # it would wait for the visitor before them anyway
        if rb.waiting == g:  # held at the gate: from rest where it stands, re-planned at the next sample
            s = float(rb.progress.state3(rb.t0 + rb.ts * max(K - rb.offset, 0))[0])
            t_bx = t + 2.0 * self.ts + self.run_time(rb, s, self.s_of[b_exit])
        else:
            t_bx = _node_time(rb.progress, self.s_of[b_exit], True)
        t_ae = self.predict_entry(ar, a_enter, t)
        if not math.isfinite(t_bx) or t_bx + 2.0 * self.ts > t_ae - ar.lead:
            return None
        gain = t_ae + float(self.graph.nominal[a_exit] - self.graph.nominal[a_enter]) - t_bd
        return gain if gain > 2.0 * self.ts else None

    def try_swaps(self, rb: _Robot, g: int, K: int, at_decision: bool = False) -> bool:
        """Reorder: move the robot's visit at gate ``g`` ahead of the visits before it while each
        swap pays and keeps the graph acyclic; whether any was made."""
        if rb.next_gate() != g or not self.is_enter[g]:
            return False  # only a robot's next gate (it has not passed its decision point), a zone's
        made = False
        while (gain := self.swap_gain(rb, g, K, at_decision)) is not None:
            a_enter = self.zone_orders.previous(g)[0]  # type: ignore[index]  # swap_gain found one
            changed = self.zone_orders.swap(g)
            if changed is None:
                break  # it would close a cycle
            removed, added = changed
            for u, v in removed:
                self.unlink_cross(u, v)
            for u, v in added:
                if self.link_cross(u, v):
                    self.enlist(u, v, K)
            ar = self.robots[int(self.graph.robot[a_enter])]
            self.swaps.append(Swap(self.time_of(K), self.zone_names[self.ev[g].zone], rb.name, ar.name, float(gain)))
            made = True
            for u, v in added:  # a robot held at a gate whose predecessors changed
                self.recheck(v, K)
            if ar.waiting is None:
                self.consider(ar, K)
        if made:
            self.publish(rb, K)
        return made

    def reorder_behind(self, rb: _Robot, K: int) -> None:
        """Reorder: after news of robot ``rb``, the robots right behind it at its coming zones, at
        their next gate, try to go first."""
        orders, robot_of, robots, is_enter = self.zone_orders, self.robot_of, self.robots, self.is_enter
        for g in rb.gates[rb.gate_ptr:]:
            if not is_enter[g] or (nxt := orders.following(g)) is None:
                continue
            b = nxt[0]
            br = robots[robot_of[b]]
            if br is not rb and br.next_gate() == b:  # only a robot whose next gate this is can go first
                self.try_swaps(br, b, K)

    def unlink_cross(self, u: int, v: int) -> None:
        """Forget the zone edge u → v among the edges gates wait on (another robot's only)."""
        if self.graph.robot[u] != self.graph.robot[v]:
            self.cross_pred[v] = [(x, lag) for x, lag in self.cross_pred[v] if x != u]
            self.cross_succ[u] = [w for w in self.cross_succ[u] if w != v]

    def link_cross(self, u: int, v: int) -> bool:
        """Add the zone edge u → v (lag 0) to the edges gates wait on, if between two robots
        (whether it was)."""
        if self.graph.robot[u] == self.graph.robot[v]:
            return False
        self.cross_pred[v].append((u, 0.0))
        self.cross_succ[u].append(v)
        return True

    def can_stop(self, rb: _Robot, g: int, K: int) -> bool:
        """Whether the robot has not passed its decision point for gate ``g`` at the fleet's sample
        ``K``: it is held, or it is before ``g`` in its gates' order, or — for an event that is no
        gate of it yet — braking from the next sample still ends before it."""
        t = rb.t0 + rb.ts * max(K - rb.offset, 0)
        if _node_time(rb.progress, self.s_of[g], False) <= t + 1e-9:
            return False  # its reference is there already (in the zone)
        if g in rb.gates:
            return rb.gates.index(g) >= rb.gate_ptr
        if rb.waiting is not None:
            return self.rank[g] > self.rank[rb.waiting]
        if rb.gate_ptr < len(rb.gates) and self.rank[g] > self.rank[rb.gates[rb.gate_ptr]]:
            return True
        k = max(K - rb.offset, 0) + 1
        return stop_point(rb.progress, rb.sup.limits, rb.t0 + rb.ts * k) < self.s_of[g] - 1e-9 * max(1.0, self.s_of[g])

    def enlist(self, u: int, v: int, K: int) -> None:
        """After a swap added the cross-robot edge u → v: make ``v`` a gate of its robot and ``u``
        an event its robot's pass reports, where they were not, scheduling what becomes next."""
        vr, ur = self.robots[int(self.graph.robot[v])], self.robots[int(self.graph.robot[u])]
        if v not in vr.gates:
            at = bisect.bisect([int(self.rank[x]) for x in vr.gates], int(self.rank[v]))
            vr.gates.insert(at, v)
            if at == vr.gate_ptr and vr.waiting is None:
                self.schedule(vr, K, changed=False)  # its next gate is this one now
        if u not in ur.nodes:
            at = bisect.bisect([int(self.rank[x]) for x in ur.nodes], int(self.rank[u]))
            ur.nodes.insert(at, u)
            tu = _node_time(ur.progress, self.s_of[u], self.leave[u])
            if tu <= self.time_of(K) + 1e-12:  # it has happened already (an event nobody waited for till now)
                self.happened[u] = tu
                if at <= ur.node_ptr:
                    ur.node_ptr += 1
                self.recheck(v, K)
            elif at == ur.node_ptr and math.isfinite(tu):
                self.push(max(self.global_k(tu), K), 0, ur.i, Kind.NODE, ur.version)

    def recheck(self, g: int, K: int) -> None:
        """If a robot is held at gate ``g`` and every event it waits on has happened, schedule its
        release when the gate opens (the lag after the last of them)."""
        wr = self.robots[int(self.graph.robot[g])]
        if wr.waiting == g:
            ot = self.open_time(g)
            if ot is not None:
                self.push(max(self.global_k(ot), K) if math.isfinite(ot) else K, 2, wr.i, Kind.RELEASE, wr.version)

    def known(self, u: int) -> float:
        """The best knowledge of when event ``u`` happens (s): happened, predicted, else nominal."""
        if not math.isnan(self.happened[u]):
            return float(self.happened[u])
        if not math.isnan(self.predicted[u]):
            return float(self.predicted[u])
        return float(self.graph.nominal[u])

    def consider(self, rb: _Robot, K: int) -> None:
        """Shared policy: re-plan to pass the next gate's decision point when it is predicted to open."""
        if not self.shared or rb.waiting is not None or rb.gate_ptr >= len(rb.gates) or rb.sup.stopped:
            return
        g = rb.gates[rb.gate_ptr]
        if self.ev[g].kind != "enter" or g in rb.slowed:
            return
        release = max((self.known(u) + lag for u, lag in self.cross_pred[g]), default=-math.inf)
        kd = rb.kd  # the gate's decision point under the current reference (see schedule)
        if kd is None or self.time_of(kd) >= release:
            return  # it does not get there before the gate is predicted to open
        if self.slow_down(rb, K, release + 2 * self.ts, self.ev[g].s):
            rb.slowed.add(g)
            self.replans += 1
            self.schedule(rb, K)
            self.publish(rb, K)

    def slow_down(self, rb: _Robot, K: int, t_pass: float, s_g: float) -> bool:
        """Re-plan the robot to pass ``s_g`` (m) moving at ``t_pass`` (s), then catch up with its
        policy; whether a passing speed fitted. A robot that has not started yet is re-planned from
        its start (a message delivered before it leaves shapes its first plan)."""
        k = max(K - rb.offset, 0)
        t = rb.t0 + rb.ts * k
        p = rb.progress
        lim = rb.sup.limits
        if lim.jerk_limited:
            return False  # jerk-limited references stop at the gate (docs/fleet.md)
        s, v, _ = p.state3(t)
        v = max(v, 0.0)
        i = mission_at(rb.nominal, s, v)
        if i is None or s_g > rb.nominal.missions[i].s_end + AT_GATE * max(1.0, s_g):
            return False
        ml = rb.nominal.missions[i].limits
        d = min(lim.d_max, ml.d_max)
        gap = s_g - s - 1e-6 * max(1.0, s_g)
        if gap <= 0 or t_pass <= t:
            return False
        for frac in _PASS_SPEEDS:  # the fastest passing speed that fits: less to catch up after the gate
            v_p = min(frac * ml.v_max, math.sqrt(2.0 * d * gap) * 0.9)
            s_d = s_g - v_p * v_p / (2.0 * d) - 1e-6 * max(1.0, s_g)
            if s_d <= s:
                continue
            try:
                pieces = _arrive_moving(t, s, min(v, ml.v_max), s_d, v_p, t_pass - t, ml)
                if pieces is None:
                    continue
                new = PiecewiseProfile.join([p.head(t)] + pieces)
                new = replan(rb.sup.policy, new, t_pass, rb.nominal)
            except ProfileError:
                continue
            break
        else:
            return False
        rb.sup.progress = new
        rb.changes[k] = new
        return True

    # --- the end of the run ----------------------------------------------------------------------------

    def decisions(self) -> FleetDecisions:
        """After the last event: every other graph event's time off the final references, the waits
        still open, what did not finish and why."""
        robots, happened, s_of, leave = self.robots, self.happened, self.s_of, self.leave
        for rb in robots:  # every other event: when the final reference did it, within the robot's run
            rest = [v for v in rb.all_nodes if math.isnan(happened[v])]
            if rest:
                p = rb.progress
                q = np.array([s_of[v] for v in rest])
                first, last = p.time_at(q)
                t = np.where([leave[v] for v in rest], last, first)
                t_end = rb.t0 + rb.ts * rb.end(self.n_cap[rb.i])
                ok = (p.p_end >= q - AT_GATE * np.maximum(1.0, np.abs(q))) & (t <= t_end + 1e-9)
                happened[rest] = np.where(ok, t, math.nan)
        waits: list[Wait] = []
        last = [rb.end(self.n_cap[rb.i]) for rb in robots]
        for rb in robots:
            if rb.waiting is not None and rb.wait_since <= rb.t0 + rb.ts * last[rb.i] + 1e-9:
                # held at the end; a gate it would have reached only after its run ended held nothing
                rb.waits.append(Wait(rb.name, self.graph.labels[rb.waiting], self.waits_for(rb.waiting), rb.wait_since, math.nan,
                                     self.gate_kind(rb.waiting)))
            waits.extend(rb.waits)
        deadlock, unfinished = _unfinished(robots, last, self.n_cap, self.cross_pred, happened, self.graph)
        wait_time = np.array([sum(w.until - w.since for w in rb.waits if math.isfinite(w.until)) for rb in robots])
        index = {rb.name: rb.i for rb in robots}  # messages and swaps by time, then robot (as in one pass)
        return FleetDecisions(
            specs=self.specs,
            plan=self.plan,
            profiles=tuple(rb.progress for rb in robots),
            changes=tuple(rb.changes for rb in robots),
            events=tuple(rb.sup.events for rb in robots),
            happened=happened,
            waits=tuple(sorted(waits, key=lambda w: (w.since, w.robot))),
            messages=tuple(sorted(self.messages, key=lambda m: (m.time, index[m.robot]))),
            wait_time=wait_time,
            deadlock=tuple(deadlock),
            deliveries=tuple(sorted(self.deliveries, key=lambda d: d[0])),
            last_sample=tuple(last),
            unfinished=unfinished,
            swaps=tuple(sorted(self.swaps, key=lambda w: (w.time, index[w.first]))),
            orders=self.final_orders(),
        )

    def final_orders(self) -> tuple[tuple[int, ...], ...]:
        """Per zone of the plan, its visits in the order granted (indices into its ``visits``);
        empty when no swap was made."""
        if not self.swaps:
            return ()
        seq = self.zone_orders.seq
        return tuple(tuple(self.first_index[e] for e, _ in seq.get(z.index, ())) for z in self.plan.zones)


def decide_fleet(fleet: FleetScenario, seed: int, policy: FleetPolicy, fplan: FleetPlan | None = None) -> FleetDecisions:
    """The deciding pass (see the module notes) of the run of ``seed`` under ``policy``:
    :meth:`FleetCoordinator.run`."""
    with no_collection():
        return FleetCoordinator(fleet, seed, policy, fplan).run()


def _unfinished(robots: list[_Robot], last: list[int], n_cap: list[int], cross_pred: list[list[tuple[int, float]]],
                happened: np.ndarray, graph: DependencyGraph) -> tuple[tuple[str, ...], tuple[tuple[str, str], ...]]:
    """The robots that did not finish, and why: a run ended by its horizon or the sample budget;
    a robot held at the end by such a run (directly or through robots held by it); or a deadlock —
    a robot held by robots that are all held in turn, none of whose runs ended (nothing could ever
    release them). Returns ``(deadlocked robots, ((robot, reason), …))`` in the fleet's order."""
    def cut_reason(rb: _Robot) -> str:
        t = rb.t0 + rb.ts * last[rb.i]
        if rb.spec.horizon is not None and n_cap[rb.i] < rb.budget_k:
            return f"its run ended at its horizon ({rb.spec.horizon:g} s) at t = {t:.2f} s"
        return f"its run ended at the sample budget ({rb.spec.budget.max_samples} samples) at t = {t:.2f} s"

    def blockers(rb: _Robot) -> list[int]:
        g = rb.waiting
        return sorted({int(graph.robot[u]) for u, _ in cross_pred[g] if math.isnan(happened[u])}) if g is not None else []

    def finished(rb: _Robot) -> bool:  # its reference reached its last goal within its run
        length = rb.nominal.path.length
        return _node_time(rb.progress, length, False) <= rb.t0 + rb.ts * last[rb.i] + 1e-9

    # a run that ended before the robot finished: moving, or held at a gate that opened only after
    # its own run's end (every predecessor happened, within its own run)
    cut = {rb.i for rb in robots if (rb.waiting is None and not finished(rb)) or (rb.waiting is not None and not blockers(rb))}
    held: dict[int, int] = {}  # waiting robot -> the robot it waits for whose run ended (or that is held so)
    grew = True
    while grew:
        grew = False
        for rb in robots:
            if rb.waiting is not None and rb.i not in held:
                by = next((b for b in blockers(rb) if b in cut or b in held), None)
                if by is not None:
                    held[rb.i] = by
                    grew = True
    reasons: list[tuple[str, str]] = []
    deadlock: list[str] = []
    for rb in robots:
        if rb.i in cut:
            held_at = f" while held at {graph.labels[rb.waiting]} (from t = {rb.wait_since:.2f} s)" if rb.waiting is not None else ""
            reasons.append((rb.name, cut_reason(rb) + held_at))
        elif rb.i in held:
            root = held[rb.i]
            while root in held:
                root = held[root]
            by = robots[held[rb.i]].name
            why = (f"whose {cut_reason(robots[root])[4:]}" if root == held[rb.i]
                   else f"held in turn by {robots[root].name}, whose {cut_reason(robots[root])[4:]}")
            reasons.append((rb.name, f"held at {graph.labels[rb.waiting]} from t = {rb.wait_since:.2f} s "  # type: ignore[index]
                                     f"by {by}, {why}"))
        elif rb.waiting is not None:
            deadlock.append(rb.name)
            names = ", ".join(robots[b].name for b in blockers(rb))
            reasons.append((rb.name, f"deadlock: held at {graph.labels[rb.waiting]} from t = {rb.wait_since:.2f} s "
                                     f"for {names}, who are held in turn"))
    return tuple(deadlock), tuple(reasons)


_NO_PROBE = np.zeros(2)


#: Graph events whose times are computed at once when a robot's reference changes.
_CHUNK = 16


#: Passing speeds tried at a gate's decision point under the shared policy, as fractions of v_max.
_PASS_SPEEDS = (1.0, 0.75, 0.5, 0.35, 0.25, 0.15)


def _arrive_moving(t: float, s: float, v: float, s1: float, v1: float, duration: float, limits) -> list | None:
    """Forward motion from (s, v) at ``t`` to (s1, v1) (m, m/s) lasting ``duration`` (s): one speed
    change–cruise–speed change, or, when that cannot take so long, a stop short of s1, a wait and an
    acceleration to v1 at s1; None when neither fits (too short a time or too little room)."""
    try:
        return [fit_between(s, v, s1, v1, duration, limits, t0=t)]
    except InfeasibleProfileError:
        pass
    run_up = v1 / limits.a_max
    s_w = s1 - v1 * v1 / (2.0 * limits.a_max)
    if s_w <= s or duration <= run_up:
        return None
    try:
        rest = fit_between(s, v, s_w, 0.0, duration - run_up, limits, t0=t)
    except InfeasibleProfileError:
        return None
    go = PiecewiseProfile(rest.t_end, s_w, 0.0, (run_up,), (limits.a_max,))
    return [rest, go]


def _cap(rb: _Robot) -> int:
    """The last sample (the robot's own) the deciding pass looks at: its horizon, or a generous
    bound on its run (the tracking pass cuts each run the same way)."""
    sp = rb.spec
    if sp.horizon is not None:
        return sample_index(rb.t0 + sp.horizon, rb.t0, rb.ts)
    return 10 ** 12  # open-ended: decided until nothing else can happen
