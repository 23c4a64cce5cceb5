"""The fleet engine: many robots, one global mission, gated by the dependency graph (docs/fleet.md).

Every robot is the single-robot loop of :mod:`mecanum.simulation` (its own reference, obstacles,
noise and re-planning). Robots interact only through the dependency graph of
:func:`mecanum.fleet_scenario.plan_fleet` — the order of visits of every exclusive zone and the
hand-offs — and through delay messages. A run has two passes:

1. **Deciding the references** (a discrete-event pass over the robots' reference profiles, no
   tracking needed: gating is on the references, which lead the robots by the tracking error that
   the zone margin covers). Events, in time order on the fleet's common sample clock:

   - a robot's own blockage starts or ends (its :class:`~mecanum.executor.Supervisor` stops or
     re-plans its reference, exactly as for a robot alone);
   - a robot reaches the *decision point* of its next gate (a zone entry, or the start of a
     mission that waits for a hand-off): the last sample from which braking with its own limits
     still stops it before the gate. If every predecessor of the gate has *happened* (the previous
     visitor has left the zone, the hand-off's mission has arrived, plus its lag), it goes on;
     otherwise it brakes there — a blockage named by the gate — and waits;
   - an event of the graph happens (the reference reaches or leaves the event's progress), which
     may open a waiting robot's gate: its reference is re-planned by its policy from there;
   - under the ``shared`` policy, a robot whose re-planned reference is late at its next
     dependency publishes a :class:`~mecanum.results.Message` (predicted delay); delivered after
     the latency (unless lost), it lets a robot that would have to wait at a gate depending on that
     event re-plan now to pass the gate's decision point just when it is predicted to open —
     moving, rather than stopping before it — and catch up from there at up to v_max.

2. **Tracking**: each robot's closed loop runs once through the compiled kernel with its decided
   references replayed at the samples they were decided (the same calls as a robot alone), so a
   fleet of one robot is exactly the single-robot run.

Policies: ``none`` (robots resume the plan's shape after any stop, no messages), ``independent``
(each robot catches up its own delay, the paper's strategy), ``shared`` (and tells the others).
Safety rests on gating on what happened, never on messages.
"""

from __future__ import annotations

import bisect
import heapq
import time
import os
import logging
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from .executor import Supervisor
from .fleet import DependencyGraph
from .fleet.graph import EDGE_KINDS
from .fleet_scenario import FLEET_POLICIES, FleetPlan, FleetPolicy, FleetScenario, plan_fleet, robot_seed
from .missions import NominalPlan
from .profiles import InfeasibleProfileError, PiecewiseProfile, ProfileError, fit_between, plan_stop
from .reconfig import _mission_at, replan
from .results import (
    FleetBatchResult,
    FleetResult,
    Message,
    RunFailure,
    SimulationResult,
    Wait,
    ZoneRecord,
    ZoneVisit,
)
from .scenario import Scenario
from .sensors import ObstacleMonitor
from .simulation import _engine, _figures, _index, _result, last_index, resolve

__all__ = ["simulate_fleet", "simulate_fleet_batch", "FleetDecisions", "decide_fleet"]

_log = logging.getLogger(__name__)

_OWN = EDGE_KINDS.index("own")
#: Position tolerance (m, relative to max(1, |s|)) of "the reference is at the gate".
_AT = 1e-9


def _robot_policy(policy: str) -> str:
    return "none" if policy == "none" else "catch-up"


def _reached(p: PiecewiseProfile, s: float) -> bool:
    return p.p_end >= s - _AT * max(1.0, abs(s))


def _node_time(p: PiecewiseProfile, s: float, leave: bool) -> float:
    """When profile ``p`` is first at (``leave`` False) or last at (True) progress ``s`` (s); inf if never."""
    if not _reached(p, s):
        return math.inf
    first, last = p.time_at(s)
    return float(last if leave else first)


class _Replay:
    """Acts like a :class:`~mecanum.executor.Supervisor` for the tracking pass: sets, at the sample
    indices decided, the references decided in the first pass, with the same events."""

    def __init__(self, nominal: NominalPlan, changes: dict[int, PiecewiseProfile], events: list, policy: str,
                 limits) -> None:
        self.nominal = nominal
        self.progress = nominal.progress
        self.policy = policy
        self.limits = limits
        self.stopped = False
        self.active: set[str] = set()
        self.events = events
        self._changes = changes
        self.transitions = sorted(changes)

    def look(self, k: int, t: float, probe: object, reported: Sequence[str] = ()) -> bool:
        new = self._changes.get(k)
        if new is None:
            return False
        self.progress = new
        return True


class _Robot:
    """One robot in the deciding pass."""

    def __init__(self, i: int, name: str, spec: Scenario, nominal: NominalPlan, own: list[int],
                 offset: int, cross_in: np.ndarray, cross_out: np.ndarray) -> None:
        self.i, self.name, self.spec, self.nominal = i, name, spec, nominal
        self.ts = spec.controller.sample_time
        self.t0 = spec.global_mission.start_time
        self.offset = offset
        monitor = ObstacleMonitor(spec.obstacles, spec.sonar, nominal.path)
        self.sup = Supervisor(nominal, monitor, spec.policy, spec)  # type: ignore[arg-type]
        self.own_ks = sorted({_index(t, self.t0, self.ts) for b in monitor.blockages for t in (b.start, b.end)})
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
            reach = p.p_end >= q - _AT * np.maximum(1.0, np.abs(q))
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
        specs.append(resolve(sc, robot_seed(seed, i), _robot_policy(policy)))  # type: ignore[arg-type]
    return tuple(specs)


def decide_fleet(fleet: FleetScenario, seed: int, policy: FleetPolicy, fplan: FleetPlan | None = None) -> FleetDecisions:
    """The deciding pass (see the module notes): every robot's references, the gates' waits, the
    graph events' times and the messages, for the run of ``seed`` under ``policy``."""
    if policy not in FLEET_POLICIES:
        raise ValueError(f"policy: must be one of {', '.join(FLEET_POLICIES)}, got {policy!r}")
    fp = plan_fleet(fleet) if fplan is None else fplan
    graph = fp.graph
    specs = _specs(fleet, seed, policy)
    ts = specs[0].controller.sample_time
    T0 = min(sp.global_mission.start_time for sp in specs)
    offsets = [int(round((sp.global_mission.start_time - T0) / ts)) for sp in specs]
    n = graph.size
    ev = graph.events
    happened = np.full(n, math.nan)
    predicted = np.full(n, math.nan)  # what the messages delivered say (s)
    leave = [e.kind in ("start", "exit") for e in ev]
    s_of = [e.s for e in ev]
    cross_pred: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    cross_succ: list[list[int]] = [[] for _ in range(n)]
    # the edges a gate waits on: from another robot's events (a robot's own next visit of a zone it
    # has just left comes after that exit by its own order: it never waits for itself)
    cross = np.flatnonzero((graph.edge_kind != _OWN) & (graph.robot[graph.src] != graph.robot[graph.dst]))
    for u, v, lag in zip(graph.src[cross].tolist(), graph.dst[cross].tolist(), graph.lag[cross].tolist()):
        cross_pred[v].append((u, lag))
        cross_succ[u].append(v)
    cross_in = np.array([bool(c) for c in cross_pred])
    cross_out = np.array([bool(c) for c in cross_succ])
    topo = graph.order[np.argsort(graph.robot[graph.order], kind="stable")]  # each robot's events in order
    cuts = np.searchsorted(graph.robot[topo], np.arange(len(specs) + 1))
    robots = [_Robot(i, r.name, sp, nm, topo[cuts[i]:cuts[i + 1]].tolist(), off, cross_in, cross_out)
              for i, (r, sp, nm, off) in enumerate(zip(fleet.robots, specs, fp.nominals, offsets))]
    rng = np.random.default_rng([int(seed), 3])
    messages: list[Message] = []
    deliveries: list[tuple[float, float, int]] = []
    replans = [0]
    shared = policy == "shared"
    heap: list[tuple[int, int, int, int, str, int, object]] = []
    seq = 0

    def push(K: int, prio: int, r: int, tag: str, version: int = -1, data: object = None) -> None:
        nonlocal seq
        seq += 1
        heapq.heappush(heap, (K, prio, seq, r, tag, version, data))

    def time_of(K: int) -> float:
        return T0 + ts * K

    def global_k(t: float) -> int:
        return _index(t, T0, ts)

    def schedule(rb: _Robot, K: int, changed: bool = True) -> None:
        """(Re)schedule the robot's next graph event (after its reference ``changed``) and its next
        gate decision."""
        if changed:
            rb.version += 1
        if changed and rb.node_ptr < len(rb.nodes):
            v = rb.nodes[rb.node_ptr]
            t = rb.node_time(v, s_of, leave)
            if math.isfinite(t):
                push(max(global_k(t), K), 0, rb.i, "node", rb.version)
        rb.kd = None
        if rb.waiting is None and rb.gate_ptr < len(rb.gates):
            kd = rb.kd = decision(rb, K)
            if kd is not None:
                push(kd, 2, rb.i, "gate", rb.version, rb.gate_ptr)

    def stop_end(rb: _Robot, k: int) -> float:
        t = rb.t0 + rb.ts * k
        s, v, a = rb.progress.state3(t)
        if not rb.sup.limits.jerk_limited:
            v = max(v, 0.0)
            return s + v * v / (2.0 * rb.sup.limits.d_max)
        return plan_stop(t, s, v, a, rb.sup.limits).p_end

    def decision(rb: _Robot, K: int) -> int | None:
        """Global sample of the robot's next gate decision: the last sample from which a stop ends
        before the gate (now, if that is already past); None if its reference does not get there."""
        g = rb.gates[rb.gate_ptr]
        s_g = s_of[g]
        tol = _AT * max(1.0, abs(s_g))
        p = rb.progress
        if not _reached(p, s_g) or (p.rests_at_end and p.p_end <= s_g + tol):
            return None  # it does not get there, or it comes to rest there and stays: nothing to decide
        lo = max(K - rb.offset, 0)
        if stop_end(rb, lo) > s_g + tol:
            return lo + rb.offset
        if not rb.sup.limits.jerk_limited:
            guess = _crossing(p, s_g, rb.sup.limits.d_max, rb.t0 + rb.ts * lo)
            if guess is not None:  # the crossing of s + v²/(2 d) = s_g in closed form: check ±1 sample
                k = max(int(math.floor((guess - rb.t0) / rb.ts)), lo)
                if k > lo and stop_end(rb, k) > s_g + tol:  # rounding put the crossing a sample late
                    while k > lo and stop_end(rb, k) > s_g + tol:
                        k -= 1
                else:
                    top = k + rb.budget_k
                    while stop_end(rb, k + 1) <= s_g + tol:  # at rest at the gate until it leaves
                        k += 1
                        if k > top:
                            return None
                return k + rb.offset
        first, last = p.time_at(s_g)
        t_hi = float(last) if math.isfinite(float(last)) else float(first)
        hi = max(_index(t_hi, rb.t0, rb.ts) + 1, lo + 1)
        while stop_end(rb, hi) <= s_g + tol:  # rests exactly at the gate on a sample: look further
            if hi - lo > rb.budget_k:
                return None
            hi = lo + 2 * (hi - lo)
        while hi - lo > 1:  # stop_end is non-decreasing in time: the last sample that still stops in time
            mid = (lo + hi) // 2
            if stop_end(rb, mid) <= s_g + tol:
                lo = mid
            else:
                hi = mid
        return lo + rb.offset

    def gate_open(g: int, t: float) -> bool:
        return all(not math.isnan(happened[u]) and happened[u] + lag <= t + 1e-9 for u, lag in cross_pred[g])

    def open_time(g: int) -> float | None:
        if any(math.isnan(happened[u]) for u, _ in cross_pred[g]):
            return None
        return max((happened[u] + lag for u, lag in cross_pred[g]), default=-math.inf)

    def act(rb: _Robot, K: int, reported: tuple[str, ...]) -> bool:
        k = K - rb.offset
        # the robot's own clock, as its lane's (t0 + k Ts): the fleet's T0 + K Ts can round below a
        # blockage's end at the sample it ends, and the robot would stay stopped for ever
        changed = rb.sup.look(k, rb.t0 + rb.ts * k, _NO_PROBE, reported)
        if changed:
            rb.changes[k] = rb.sup.progress
        return changed

    def publish(rb: _Robot, K: int) -> None:
        """Shared policy: tell the others the predicted delay at the next dependency, if late."""
        if not shared or rb.sup.stopped:
            return
        nxt = rb.next_dep[rb.node_ptr]
        if nxt is None:
            return
        t_pred = rb.node_time(nxt, s_of, leave)
        if not math.isfinite(t_pred):
            return
        d = t_pred - graph.nominal[nxt]
        if d <= ts or abs(d - rb.published.get(nxt, 0.0)) <= ts:
            return
        rb.published[nxt] = d
        t = time_of(K)
        lost = fleet.message_loss > 0 and rng.random() < fleet.message_loss
        at = math.nan if lost else t + fleet.message_latency
        messages.append(Message(t, rb.name, float(d), graph.labels[nxt], at))
        if not lost:
            push(max(global_k(at), K), 1, rb.i, "deliver", -1, (nxt, t_pred))

    def known(u: int) -> float:
        if not math.isnan(happened[u]):
            return float(happened[u])
        if not math.isnan(predicted[u]):
            return float(predicted[u])
        return float(graph.nominal[u])

    def consider(rb: _Robot, K: int) -> None:
        """Shared policy: re-plan to pass the next gate's decision point when it is predicted to open."""
        if not shared or rb.waiting is not None or rb.gate_ptr >= len(rb.gates) or rb.sup.stopped:
            return
        g = rb.gates[rb.gate_ptr]
        if ev[g].kind != "enter" or g in rb.slowed:
            return
        release = max((known(u) + lag for u, lag in cross_pred[g]), default=-math.inf)
        kd = rb.kd  # the gate's decision point under the current reference (see schedule)
        if kd is None or time_of(kd) >= release:
            return  # it does not get there before the gate is predicted to open
        if _slow_down(rb, K, g, release + 2 * ts, ev[g].s):
            rb.slowed.add(g)
            replans[0] += 1
            schedule(rb, K)
            publish(rb, K)

    def _slow_down(rb: _Robot, K: int, g: int, t_pass: float, s_g: float) -> bool:
        k = K - rb.offset
        t = rb.t0 + rb.ts * k
        p = rb.progress
        lim = rb.sup.limits
        if lim.jerk_limited:
            return False  # jerk-limited references stop at the gate (docs/fleet.md)
        s, v, _ = p.state3(t)
        v = max(v, 0.0)
        i = _mission_at(rb.nominal, s, v)
        if i is None or s_g > rb.nominal.missions[i].s_end + _AT * max(1.0, s_g):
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

    for rb in robots:
        for k in rb.own_ks:
            push(k + rb.offset, 2, rb.i, "own")
        schedule(rb, 0)

    n_cap = [min(rb.budget_k, _cap(rb)) for rb in robots]
    while heap:
        K, prio, _, r, tag, version, data = heapq.heappop(heap)
        rb = robots[r]
        if tag != "deliver" and K - rb.offset > rb.end(n_cap[r]):
            continue  # past the robot's run (the tracking pass looks no further either)
        if tag in ("node", "gate") and version != rb.version or tag == "gate" and data != rb.gate_ptr:
            continue
        t = time_of(K)
        if tag == "node":
            moved = False
            while rb.node_ptr < len(rb.nodes):
                v = rb.nodes[rb.node_ptr]
                tv = rb.node_time(v, s_of, leave)
                if not tv <= t + 1e-12:
                    break
                happened[v] = tv
                rb.node_ptr += 1
                moved = True
                for w in cross_succ[v]:  # a robot waiting at a gate this opens
                    wr = robots[int(graph.robot[w])]
                    if wr.waiting == w:
                        ot = open_time(w)
                        if ot is not None:
                            push(max(global_k(ot), K), 2, wr.i, "release", wr.version)
            if moved and rb.node_ptr < len(rb.nodes):
                v = rb.nodes[rb.node_ptr]
                tv = rb.node_time(v, s_of, leave)
                if math.isfinite(tv):
                    push(max(global_k(tv), K), 0, rb.i, "node", rb.version)
                publish(rb, K)
            continue
        if tag == "deliver":
            node, t_pred = data  # type: ignore[misc]
            wall, before = time.perf_counter(), replans[0]
            predicted[node] = t_pred
            for w in cross_succ[node]:
                consider(robots[int(graph.robot[w])], K)
            deliveries.append((t, time.perf_counter() - wall, replans[0] - before))
            continue
        if tag == "own":
            reported = (graph.labels[rb.waiting],) if rb.waiting is not None else ()
            if act(rb, K, reported):
                schedule(rb, K)
                publish(rb, K)
            continue
        if tag == "gate":
            g = rb.gates[rb.gate_ptr]
            if gate_open(g, t):
                rb.gate_ptr += 1
                schedule(rb, K, changed=False)
                consider(rb, K)
                continue
            rb.waiting = g
            rb.wait_since = t
            act(rb, K, (graph.labels[g],))
            schedule(rb, K)
            ot = open_time(g)
            if ot is not None:  # every predecessor happened; only the lag is left
                push(max(global_k(ot), K), 2, rb.i, "release", rb.version)
            continue
        if tag == "release":
            g = rb.waiting
            if g is None or not gate_open(g, t):
                continue
            waits_for = tuple(dict.fromkeys(robots[int(graph.robot[u])].name for u, _ in cross_pred[g]))
            rb.waits.append(Wait(rb.name, graph.labels[g], waits_for, rb.wait_since, t))
            rb.waiting = None
            rb.gate_ptr += 1
            if act(rb, K, ()):
                pass
            schedule(rb, K)
            publish(rb, K)
            consider(rb, K)
            continue

    for rb in robots:  # every other event: when the final reference did it, within the robot's run
        rest = [v for v in rb.all_nodes if math.isnan(happened[v])]
        if rest:
            p = rb.progress
            q = np.array([s_of[v] for v in rest])
            first, last = p.time_at(q)
            t = np.where([leave[v] for v in rest], last, first)
            t_end = rb.t0 + rb.ts * rb.end(n_cap[rb.i])
            ok = (p.p_end >= q - _AT * np.maximum(1.0, np.abs(q))) & (t <= t_end + 1e-9)
            happened[rest] = np.where(ok, t, math.nan)
    waits: list[Wait] = []
    for rb in robots:
        if rb.waiting is not None:
            g = rb.waiting
            waits_for = tuple(dict.fromkeys(robots[int(graph.robot[u])].name for u, _ in cross_pred[g]))
            rb.waits.append(Wait(rb.name, graph.labels[g], waits_for, rb.wait_since, math.nan))
        waits.extend(rb.waits)
    last = [rb.end(n_cap[rb.i]) for rb in robots]
    deadlock, unfinished = _unfinished(robots, last, n_cap, cross_pred, happened, graph)
    wait_time = np.array([sum(w.until - w.since for w in rb.waits if math.isfinite(w.until)) for rb in robots])
    return FleetDecisions(
        specs=specs,
        plan=fp,
        profiles=tuple(rb.progress for rb in robots),
        changes=tuple(rb.changes for rb in robots),
        events=tuple(rb.sup.events for rb in robots),
        happened=happened,
        waits=tuple(sorted(waits, key=lambda w: (w.since, w.robot))),
        messages=tuple(messages),
        wait_time=wait_time,
        deadlock=tuple(deadlock),
        deliveries=tuple(deliveries),
        last_sample=tuple(last),
        unfinished=unfinished,
    )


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


def _crossing(p: PiecewiseProfile, s_g: float, d: float, t_from: float) -> float | None:
    """First time ≥ ``t_from`` (s) at which a trapezoid profile's stopping point s + v²/(2 d) (m)
    reaches ``s_g`` (m), solved per phase (a quadratic in the time into the phase); None if never
    within the profile (it then holds its end)."""
    kt, kp, kv, acc = p._kt, p._kp, p._kv, p.accelerations
    for i in range(max(bisect.bisect_right(kt, t_from) - 1, 0), len(acc)):
        t1 = kt[i + 1]
        if t1 < t_from:
            continue
        v1 = max(kv[i + 1], 0.0)
        if kp[i + 1] + v1 * v1 / (2.0 * d) < s_g:
            continue
        t0, v0, a = kt[i], kv[i], acc[i]
        # f(τ) = p0 + v0 τ + a τ²/2 + (v0 + a τ)²/(2 d) − s_g = A τ² + B τ + C
        A = 0.5 * a + a * a / (2.0 * d)
        B = v0 + a * v0 / d
        C = kp[i] + v0 * v0 / (2.0 * d) - s_g
        if C >= 0.0:
            return max(t0, t_from)
        if abs(A) < 1e-300:
            tau = -C / B if B > 0 else 0.0
        else:
            disc = max(B * B - 4.0 * A * C, 0.0)
            roots = [(-B + sgn * math.sqrt(disc)) / (2.0 * A) for sgn in (1.0, -1.0)]
            good = [r for r in roots if 0.0 <= r <= (t1 - t0) * (1 + 1e-12) + 1e-12]
            tau = min(good) if good else (t1 - t0)
        return max(t0 + tau, t_from)
    return None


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
        return _index(rb.t0 + sp.horizon, rb.t0, rb.ts)
    return 10 ** 12  # open-ended: decided until nothing else can happen


def _track(fleet: FleetScenario, dec: FleetDecisions, workers: int = 1, record: str = "pose") -> list[SimulationResult]:
    """The tracking pass: every robot's closed loop with its decided references, robots in
    ``workers`` threads (the compiled kernel releases the GIL); ``record`` as in :func:`simulate_fleet`."""

    def one(i: int) -> SimulationResult:
        sp, nm = dec.specs[i], dec.plan.nominals[i]
        rep = _Replay(nm, dec.changes[i], list(dec.events[i]), sp.policy, sp.limits)
        o = _engine([sp], nm, True, supervisor=rep, last_sample=dec.last_sample[i],  # type: ignore[arg-type]
                    record=record)
        if o.lanes[0].failure is not None:
            raise ProfileError(f"{fleet.robots[i].name}: re-planning failed {o.lanes[0].failure}")
        return _result(o, _figures(o), 0)

    n = len(dec.specs)
    if workers <= 1 or n == 1:
        return [one(i) for i in range(n)]
    with ThreadPoolExecutor(min(workers, n)) as pool:
        return list(pool.map(one, range(n)))


def _zones(dec: FleetDecisions, names: Sequence[str]) -> tuple[ZoneRecord, ...]:
    """The zones as they happened: each visit's entry (first time at s_enter) and exit (last time at
    s_exit) on its robot's final reference, computed per robot at once; NaN past the end of the
    robot's run (a reference beyond it was never tracked, nor gated)."""
    zones = dec.plan.zones
    by_robot: dict[int, list[tuple[int, int]]] = {}
    for zi, z in enumerate(zones):
        for vi, v in enumerate(z.visits):
            by_robot.setdefault(v.robot, []).append((zi, vi))
    times: dict[tuple[int, int], tuple[float, float]] = {}
    for r, keys in by_robot.items():
        p = dec.profiles[r]
        vs = [zones[zi].visits[vi] for zi, vi in keys]
        s_in = np.array([v.s_enter for v in vs])
        s_out = np.array([v.s_exit for v in vs])
        first = p.time_at(s_in)[0]
        last = p.time_at(s_out)[1]
        tol = _AT * np.maximum(1.0, np.abs(s_out))
        sp = dec.specs[r]
        t_end = sp.global_mission.start_time + sp.controller.sample_time * dec.last_sample[r] + 1e-9
        first = np.where((p.p_end >= s_in - _AT * np.maximum(1.0, np.abs(s_in))) & (first <= t_end), first, np.nan)
        last = np.where((p.p_end >= s_out - tol) & (last <= t_end), last, np.nan)
        for key, v, a, b in zip(keys, vs, first.tolist(), last.tolist()):
            times[key] = (a, math.inf if math.isinf(v.nominal_exit) else (b if math.isfinite(b) else math.nan))
    out = []
    for zi, z in enumerate(zones):
        visits = tuple(
            ZoneVisit(names[v.robot], float(v.s_enter), float(v.s_exit), *times[(zi, vi)],
                      float(v.nominal_enter), float(v.nominal_exit))
            for vi, v in enumerate(z.visits)
        )
        out.append(ZoneRecord(z.name, visits, tuple(z.sources)))
    return tuple(out)


def _positions(runs: Sequence[SimulationResult], of: str = "state") -> tuple[np.ndarray, float, float]:
    """Every robot's true position (``of="state"``) or reference position (``"reference_pose"``)
    on the common clock, (n, N, 2) (m): parked at its start before its first sample and at its last
    position after its last one; the clock's start and step (s)."""
    ts = runs[0].scenario.controller.sample_time
    T0 = min(float(r.time[0]) for r in runs)
    T1 = max(float(r.time[-1]) for r in runs)
    N = int(round((T1 - T0) / ts)) + 1
    pos = np.empty((len(runs), N, 2))
    for i, r in enumerate(runs):
        off = int(round((float(r.time[0]) - T0) / ts))
        xy = getattr(r, of)[:, :2]
        pos[i, :off] = xy[0]
        pos[i, off:off + len(xy)] = xy[: N - off]
        pos[i, off + len(xy):] = xy[-1]
    return pos, T0, ts


#: Samples per block of the separation search.
_BLOCK = 64


def separation(runs: Sequence[SimulationResult], radii: Sequence[float] | None = None,
               of: str = "state") -> tuple[float, tuple[float, str, str]]:
    """Smallest centre-to-centre distance (m) of any two robots at any common sample, and where:
    ``(time in s, robot a, robot b)``. Robots are parked at their start before their first sample
    and at their last position after their last one. With ``radii`` (m, per robot), the smallest
    clearance d − r_a − r_b instead (negative: the footprints overlapped). ``of="reference_pose"``:
    of their references instead of their true positions. Exact
    (:func:`mecanum.kernel.pair_clearance`: blocks of samples pruned by their bounding boxes)."""
    from .kernel import pair_clearance

    if len(runs) < 2:
        return math.inf, (math.nan, "", "")
    pos, T0, ts = _positions(runs, of)
    rad = np.zeros(len(runs)) if radii is None else np.asarray(radii, dtype=float)
    best, k, a, b = pair_clearance(pos, rad, _BLOCK)
    names = [r.scenario.name for r in runs]
    return float(best), (T0 + ts * int(k), names[int(a)], names[int(b)])


def simulate_fleet(
    fleet: FleetScenario, *, seed: int | None = None, policy: FleetPolicy | None = None, fplan: FleetPlan | None = None,
    workers: int = 1,
    record: str = "pose",
) -> FleetResult:
    """Simulate a fleet's global mission (see the module notes).

    Parameters
    ----------
    fleet : FleetScenario
    seed : int, optional
        Overrides ``fleet.seed``: every robot's noise and random obstacles (robot i: :func:`robot_seed`).
    policy : {"none", "independent", "shared"}, optional
        Overrides ``fleet.policy``.
    fplan : FleetPlan, optional
        ``plan_fleet(fleet)``, when already computed (it does not depend on the seed or policy).
    workers : int
        Threads that track the robots (0: every core); the results do not depend on it.
    record : {"pose", "all"}
        What each robot's run stores per sample: ``"pose"`` (default) its true pose, its reference's
        progress and pose and δ — what the fleet's outputs and figures use, 64 bytes a sample; the
        run's other arrays (measurement, estimate, wheel speeds, saturation, reference velocity,
        nominal pose, the robot's own δ) then read NaN. ``"all"``: everything, as a single run (216
        bytes a sample). The figures (``runs[i].figures``) are the same either way.

    Returns
    -------
    FleetResult
        A :class:`~mecanum.results.SimulationResult` per robot (named by the robot in its
        ``scenario.name``), zone visits, waits, messages, the smallest separation.

    Raises
    ------
    mecanum.profiles.ProfileError
        When a robot's re-plan is impossible within its limits.
    mecanum.fleet.GraphError, mecanum.fleet.ZoneError
        When the fleet cannot be planned (``fleet_problems`` says why, one line each).
    """
    if seed is not None and (isinstance(seed, bool) or int(seed) != seed):
        raise ValueError(f"seed: must be an integer, got {seed!r}")
    seed = fleet.seed if seed is None else int(seed)
    policy = fleet.policy if policy is None else policy
    if policy not in FLEET_POLICIES:
        raise ValueError(f"policy: must be one of {', '.join(FLEET_POLICIES)}, got {policy!r}")
    if record not in ("pose", "all"):
        raise ValueError(f"record: must be 'pose' or 'all', got {record!r}")
    dec = decide_fleet(fleet, seed, policy, fplan)
    runs = _track(fleet, dec, (os.cpu_count() or 1) if workers <= 0 else workers, record)
    named = [replace(r, scenario=r.scenario.with_changes(name=n)) if r.scenario.name != n else r
             for r, n in zip(runs, fleet.names)]
    sep, where = separation(named)
    radii = [float(r) for r in dec.plan.radii]
    clear = sep - 2 * radii[0] if len(set(radii)) == 1 else separation(named, radii)[0]
    ref_clear = separation(named, [r + 0.5 * fleet.margin for r in radii], "reference_pose")[0]
    for w in dec.waits:
        _log.info("%s waits at %s for %s from t = %.2f s to %.2f s", w.robot, w.gate, ", ".join(w.waits_for),
                  w.since, w.until)
    for name, why in dec.unfinished:
        (_log.warning if name in dec.deadlock else _log.info)("%s did not finish: %s", name, why)
    if clear < 0:
        _log.warning("collision: the footprints of %s and %s overlapped by %.3f m at t = %.2f s", where[1], where[2],
                     -clear, where[0])
    return FleetResult(
        scenario=replace(fleet, seed=seed, policy=policy),
        policy=policy,
        runs=tuple(named),
        zones=_zones(dec, fleet.names),
        waits=dec.waits,
        messages=dec.messages,
        footprint_radius=tuple(float(r) for r in dec.plan.radii),
        min_separation=sep,
        min_separation_at=where,
        min_clearance=clear,
        nominal_end=max(float(nm.missions[-1].nominal_end) for nm in dec.plan.nominals),
        reference_clearance=ref_clear,
        deadlock=dec.deadlock,
        unfinished=dec.unfinished,
    )


def simulate_fleet_batch(
    fleet: FleetScenario,
    seeds: Sequence[int],
    *,
    policy: FleetPolicy | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> FleetBatchResult:
    """One fleet run per seed under one policy; a run whose re-planning fails is reported in
    ``failures`` and left out. ``progress(done, total)`` is called after each run; ``workers``
    threads track each run's robots (0: every core), the figures do not depend on it."""
    policy = fleet.policy if policy is None else policy
    fp = plan_fleet(fleet)
    rows: list[tuple] = []
    ok: list[int] = []
    failures: list[RunFailure] = []
    for j, s in enumerate(seeds):
        try:
            res = simulate_fleet(fleet, seed=int(s), policy=policy, fplan=fp, workers=workers)
        except ProfileError as exc:
            failures.append(RunFailure(int(s), str(exc)))
        else:
            touch = res.collided
            wait = np.zeros(len(fleet.robots))
            for w in res.waits:
                if math.isfinite(w.until):
                    wait[fleet.names.index(w.robot)] += w.until - w.since
            rows.append((res.lateness, res.completed, [r.figures.lateness for r in res.runs],
                         [r.figures.completed for r in res.runs], wait, res.min_separation, touch, len(res.messages),
                         bool(res.deadlock)))
            ok.append(int(s))
        if progress is not None:
            progress(j + 1, len(seeds))
    n = len(fleet.robots)
    col = list(zip(*rows)) if rows else [[]] * 9
    return FleetBatchResult(
        scenario=fleet,
        policy=policy,
        seeds=np.array(ok, dtype=np.int64),
        robots=fleet.names,
        lateness=np.array(col[0], dtype=float),
        completed=np.array(col[1], dtype=bool),
        robot_lateness=np.array(col[2], dtype=float).reshape(-1, n),
        robot_completed=np.array(col[3], dtype=bool).reshape(-1, n),
        zone_wait=np.array(col[4], dtype=float).reshape(-1, n),
        min_separation=np.array(col[5], dtype=float),
        collision=np.array(col[6], dtype=bool),
        messages=np.array(col[7], dtype=np.int64),
        deadlock=np.array(col[8], dtype=bool),
        failures=tuple(failures),
    )
