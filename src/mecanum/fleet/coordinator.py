"""The fleet's deciding pass: a discrete-event coordinator over the robots' references (docs/fleet.md).

:class:`FleetCoordinator` holds the run's state — each robot's supervisor and reference, the graph
events that happened, the gates robots wait at, the messages — and processes typed events
(:class:`Pending`, of a :class:`Kind`) in the order of the fleet's sample clock, one handler per
kind: a robot's own blockage starts or ends (``on_own``), it reaches its next gate's decision point
(``on_gate``: go on if every other robot's event the gate waits on has happened, else brake and
wait), a graph event happens (``on_node``: may open a waiting robot's gate, ``on_release``), a delay
message arrives (``on_deliver``, shared policy: a robot that would wait re-plans to pass the gate
moving when it is predicted to open). :meth:`FleetCoordinator.run` returns the
:class:`FleetDecisions` the tracking pass (:mod:`mecanum.fleet.tracking`) replays.

Times in s on the fleet's sample clock (sample K at T0 + K Ts, T0 the earliest robot start),
progress in m along each robot's path.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np

from mecanum.fleet import DependencyGraph
from mecanum.fleet.graph import EDGE_KINDS
from mecanum.fleet.results import Message, Wait, WaitKind
from mecanum.fleet.scenario import (
    AT_GATE,
    FleetPlan,
    FleetPolicy,
    FleetScenario,
    decision_sample,
    fleet_policy_problem,
    plan_fleet,
    reached,
    robot_policy,
    robot_seed,
)
from mecanum.model.missions import NominalPlan
from mecanum.model.profiles import InfeasibleProfileError, PiecewiseProfile, ProfileError, fit_between
from mecanum.model.sensors import ObstacleMonitor
from mecanum.reconfig.policies import mission_at, replan
from mecanum.reconfig.supervisor import Supervisor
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

    @property
    def progress(self) -> PiecewiseProfile:
        return self.sup.progress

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


def _specs(fleet: FleetScenario, seed: int, policy: str) -> tuple[Scenario, ...]:
    specs = []
    for i, r in enumerate(fleet.robots):
        sc = r.scenario
        if fleet.horizon is not None and sc.horizon != fleet.horizon:
            sc = sc.with_changes(horizon=fleet.horizon)
        specs.append(resolve(sc, robot_seed(seed, i), robot_policy(policy)))  # type: ignore[arg-type]
    return tuple(specs)


class Kind(IntEnum):
    """The kinds of event of the deciding pass (:class:`Pending`)."""

    NODE = 0  #: the robot's next graph event may have happened (its reference reached it)
    DELIVER = 1  #: a delay message arrives (shared policy)
    OWN = 2  #: one of the robot's own blockages starts or ends
    GATE = 3  #: the robot is at the decision point of its next gate
    RELEASE = 4  #: the gate the robot waits at may open


class Pending(NamedTuple):
    """An event of the deciding pass, ordered by the fleet's sample ``K``, then ``priority`` (graph
    events before messages before the rest), then the order it was scheduled in (``seq``).

    ``version``: the robot's reference version it was computed for (a node or gate event of an
    older reference is stale); ``gate``: the robot's gate index (gate events); ``node`` and
    ``t_pred`` (s): the event a message is about and its predicted time (deliveries)."""

    K: int
    priority: int
    seq: int
    robot: int
    kind: Kind
    version: int = -1
    gate: int = -1
    node: int = -1
    t_pred: float = math.nan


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
        topo = graph.order[np.argsort(graph.robot[graph.order], kind="stable")]  # each robot's events in order
        cuts = np.searchsorted(graph.robot[topo], np.arange(len(specs) + 1))
        self.robots = [_Robot(i, r.name, sp, nm, topo[cuts[i]:cuts[i + 1]].tolist(), off, cross_in, cross_out)
                       for i, (r, sp, nm, off) in enumerate(zip(fleet.robots, specs, fp.nominals, offsets))]
        self.rng = np.random.default_rng([int(seed), 3])
        self.messages: list[Message] = []
        self.deliveries: list[tuple[float, float, int]] = []
        self.replans = 0
        self.shared = policy == "shared"
        self.heap: list[Pending] = []
        self.seq = 0
        self.n_cap = [min(rb.budget_k, _cap(rb)) for rb in self.robots]
        self.handled = 0  # events acted on (stale ones skipped): the pass's unit of work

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

    def run(self) -> FleetDecisions:
        """Process every event in order; the decisions of the run."""
        for rb in self.robots:
            for k in rb.own_ks:
                self.push(k + rb.offset, 2, rb.i, Kind.OWN)
            self.schedule(rb, 0)
        handlers = {Kind.NODE: self.on_node, Kind.DELIVER: self.on_deliver, Kind.OWN: self.on_own,
                    Kind.GATE: self.on_gate, Kind.RELEASE: self.on_release}
        while self.heap:
            e = heapq.heappop(self.heap)
            rb = self.robots[e.robot]
            if e.kind != Kind.DELIVER and e.K - rb.offset > rb.end(self.n_cap[e.robot]):
                continue  # past the robot's run (the tracking pass looks no further either)
            if e.kind in (Kind.NODE, Kind.GATE) and e.version != rb.version or e.kind == Kind.GATE and e.gate != rb.gate_ptr:
                continue  # stale: computed for an older reference, or a gate already passed
            handlers[e.kind](rb, e)
            self.handled += 1
        return self.decisions()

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
                wr = self.robots[int(self.graph.robot[w])]
                if wr.waiting == w:
                    ot = self.open_time(w)
                    if ot is not None:
                        self.push(max(self.global_k(ot), K), 2, wr.i, Kind.RELEASE, wr.version)
        if moved and rb.node_ptr < len(rb.nodes):
            v = rb.nodes[rb.node_ptr]
            tv = rb.node_time(v, self.s_of, self.leave)
            if math.isfinite(tv):
                self.push(max(self.global_k(tv), K), 0, rb.i, Kind.NODE, rb.version)
            self.publish(rb, K)

    def on_deliver(self, rb: _Robot, e: Pending) -> None:
        """A delay message arrives: the robots whose next gate depends on its event may re-plan."""
        wall, before = time.perf_counter(), self.replans
        self.predicted[e.node] = e.t_pred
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

    def on_gate(self, rb: _Robot, e: Pending) -> None:
        """The robot is at its next gate's decision point: go on if the gate is open, else stop
        before it and wait."""
        K, t = e.K, self.time_of(e.K)
        g = rb.gates[rb.gate_ptr]
        if self.gate_open(g, t):
            rb.gate_ptr += 1
            self.schedule(rb, K, changed=False)
            self.consider(rb, K)
            return
        rb.waiting = g
        rb.wait_since = t
        self.act(rb, K, (self.graph.labels[g],))
        self.schedule(rb, K)
        ot = self.open_time(g)
        if ot is not None:  # every predecessor happened; only the lag is left
            self.push(max(self.global_k(ot), K), 2, rb.i, Kind.RELEASE, rb.version)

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
                self.push(kd, 2, rb.i, Kind.GATE, rb.version, gate=rb.gate_ptr)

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
        # the robot's own clock, as its lane's (t0 + k Ts): the fleet's T0 + K Ts can round below a
        # blockage's end at the sample it ends, and the robot would stay stopped for ever
        changed = rb.sup.look(k, rb.t0 + rb.ts * k, _NO_PROBE, reported)
        if changed:
            rb.changes[k] = rb.sup.progress
        return changed

    # --- the shared policy: messages and slow-downs ----------------------------------------------------

    def publish(self, rb: _Robot, K: int) -> None:
        """Shared policy: tell the others the predicted delay at the next dependency, if late."""
        if not self.shared or rb.sup.stopped:
            return
        nxt = rb.next_dep[rb.node_ptr]
        if nxt is None:
            return
        t_pred = rb.node_time(nxt, self.s_of, self.leave)
        if not math.isfinite(t_pred):
            return
        d = t_pred - self.graph.nominal[nxt]
        if d <= self.ts or abs(d - rb.published.get(nxt, 0.0)) <= self.ts:
            return
        rb.published[nxt] = d
        t = self.time_of(K)
        fleet = self.fleet
        lost = fleet.message_loss > 0 and self.rng.random() < fleet.message_loss
        at = math.nan if lost else t + fleet.message_latency
        self.messages.append(Message(t, rb.name, float(d), self.graph.labels[nxt], at))
        if not lost:
            self.push(max(self.global_k(at), K), 1, rb.i, Kind.DELIVER, node=nxt, t_pred=t_pred)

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
        for rb in robots:
            if rb.waiting is not None:
                rb.waits.append(Wait(rb.name, self.graph.labels[rb.waiting], self.waits_for(rb.waiting), rb.wait_since, math.nan,
                                     self.gate_kind(rb.waiting)))
            waits.extend(rb.waits)
        last = [rb.end(self.n_cap[rb.i]) for rb in robots]
        deadlock, unfinished = _unfinished(robots, last, self.n_cap, self.cross_pred, happened, self.graph)
        wait_time = np.array([sum(w.until - w.since for w in rb.waits if math.isfinite(w.until)) for rb in robots])
        return FleetDecisions(
            specs=self.specs,
            plan=self.plan,
            profiles=tuple(rb.progress for rb in robots),
            changes=tuple(rb.changes for rb in robots),
            events=tuple(rb.sup.events for rb in robots),
            happened=happened,
            waits=tuple(sorted(waits, key=lambda w: (w.since, w.robot))),
            messages=tuple(self.messages),
            wait_time=wait_time,
            deadlock=tuple(deadlock),
            deliveries=tuple(self.deliveries),
            last_sample=tuple(last),
            unfinished=unfinished,
        )


def decide_fleet(fleet: FleetScenario, seed: int, policy: FleetPolicy, fplan: FleetPlan | None = None) -> FleetDecisions:
    """The deciding pass (see the module notes) of the run of ``seed`` under ``policy``:
    :meth:`FleetCoordinator.run`."""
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
