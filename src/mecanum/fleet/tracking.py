"""The fleet engine: many robots, one global mission, gated by the dependency graph (docs/fleet.md).

Every robot is the single-robot loop of :mod:`mecanum.sim.simulate` (its own reference, obstacles,
noise and re-planning). Robots interact only through the dependency graph of
:func:`mecanum.fleet.scenario.plan_fleet` — the order of visits of every exclusive zone and the
hand-offs — and through delay messages. A run has two passes:

1. **Deciding the references** (a discrete-event pass over the robots' reference profiles, no
   tracking needed: gating is on the references, which lead the robots by the tracking error that
   the zone margin covers). Events, in time order on the fleet's common sample clock:

   - a robot's own blockage starts or ends (its :class:`~mecanum.reconfig.supervisor.Supervisor` stops or
     re-plans its reference, exactly as for a robot alone);
   - a robot reaches the *decision point* of its next gate (a zone entry, or the start of a
     mission that waits for a hand-off): the last sample from which braking with its own limits
     still stops it before the gate. If every predecessor of the gate has *happened* (the previous
     visitor has left the zone, the hand-off's mission has arrived, plus its lag), it goes on;
     otherwise it brakes there — a blockage named by the gate — and waits;
   - an event of the graph happens (the reference reaches or leaves the event's progress), which
     may open a waiting robot's gate: its reference is re-planned by its policy from there;
   - under the ``shared`` policy, a robot whose re-planned reference is late at its next
     dependency publishes a :class:`~mecanum.fleet.results.Message` (predicted delay); delivered after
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

import logging
import math
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mecanum.fleet.coordinator import FleetCoordinator, FleetDecisions, decide_fleet
from mecanum.fleet.passes import no_collection, quick_handover
from mecanum.fleet.results import FleetBatchResult, FleetResult, ZoneRecord, ZoneVisit
from mecanum.fleet.scenario import AT_GATE, FleetPlan, FleetPolicy, FleetScenario, fleet_policy_problem, plan_fleet
from mecanum.model.missions import NominalPlan
from mecanum.model.profiles import PiecewiseProfile, ProfileError
from mecanum.reconfig.supervisor import LookEvent
from mecanum.scenario.spec import Scenario
from mecanum.sim.lanes import lane_outcomes, lane_result, run_lanes
from mecanum.sim.results import RunFailure, SimulationResult

__all__ = ["Replay", "simulate_fleet", "simulate_fleet_batch", "separation"]

_log = logging.getLogger(__name__)


class Replay:
    """The tracking pass's :class:`~mecanum.reconfig.supervisor.Lookout`: sets, at the sample indices
    decided (``transitions``), the references the deciding pass chose (``changes``, progress in m),
    with the events the deciding pass recorded."""

    def __init__(self, nominal: NominalPlan, changes: dict[int, PiecewiseProfile],
                 events: list[LookEvent]) -> None:
        self.progress: PiecewiseProfile = nominal.progress
        self.events = events
        self.transitions = sorted(changes)
        self._changes = changes

    def look(self, k: int, t: float, probe: ArrayLike, reported: Sequence[str] = ()) -> bool:
        """Set the reference decided for sample ``k`` (time ``t``, s); whether there was one."""
        new = self._changes.get(k)
        if new is None:
            return False
        self.progress = new
        return True


def _track_robot(name: str, spec: Scenario, nominal: NominalPlan, changes: dict[int, PiecewiseProfile],
                 events: list[LookEvent], last: int, record: str) -> SimulationResult:
    """One robot's closed loop with its decided references (``changes`` by its own sample, its
    supervisor's ``events``) up to its ``last`` sample; ``record`` as in :func:`simulate_fleet`."""
    o = run_lanes([spec], nominal, True, supervisor=Replay(nominal, changes, events), last_sample=last, record=record)
    if o.lanes[0].failure is not None:
        raise ProfileError(f"{name}: re-planning failed {o.lanes[0].failure}")
    return lane_result(o, lane_outcomes(o), 0)


def _track(fleet: FleetScenario, dec: FleetDecisions, workers: int = 1, record: str = "pose") -> list[SimulationResult]:
    """The tracking pass after the deciding pass: every robot's closed loop with its decided
    references, robots in ``workers`` threads (the compiled kernel releases the GIL)."""

    def one(i: int) -> SimulationResult:
        return _track_robot(fleet.robots[i].name, dec.specs[i], dec.plan.nominals[i], dec.changes[i],
                            list(dec.events[i]), dec.last_sample[i], record)

    n = len(dec.specs)
    if workers <= 1 or n == 1:
        return [one(i) for i in range(n)]
    with ThreadPoolExecutor(min(workers, n)) as pool:
        return list(pool.map(one, range(n)))


def _decide_and_track(fleet: FleetScenario, seed: int, policy: FleetPolicy, fplan: FleetPlan | None, workers: int,
                      record: str) -> tuple[FleetDecisions, list[SimulationResult]]:
    """Both passes. With ``workers`` > 1 they overlap: the deciding pass takes the graph's
    components one after another (:meth:`FleetCoordinator.run`), and a component's robots are
    tracked (compiled, the GIL released) while the next one is decided — in ``workers`` − 1
    threads while the deciding pass runs (it keeps a core of its own: it is the longer of the two),
    in ``workers`` after."""
    if workers <= 1 or len(fleet.robots) == 1:
        dec = decide_fleet(fleet, seed, policy, fplan)
        return dec, _track(fleet, dec, workers, record)
    co = FleetCoordinator(fleet, seed, policy, fplan)
    cores = threading.Semaphore(workers)
    cores.acquire()  # the deciding pass's

    def track(*args: Any) -> SimulationResult:
        with cores:
            return _track_robot(*args)

    with ThreadPoolExecutor(workers) as pool, quick_handover():
        futures: dict[int, Future[SimulationResult]] = {}

        def finished(robots: list[int]) -> None:
            for i in robots:
                futures[i] = pool.submit(track, fleet.robots[i].name, co.specs[i], co.plan.nominals[i],
                                         *co.robot_decisions(i), record)

        try:
            try:
                dec = co.run(finished)
            finally:
                cores.release()
            return dec, [futures[i].result() for i in range(len(fleet.robots))]
        finally:  # after a failure: what has not started does not
            for f in futures.values():
                f.cancel()


def _concurrently(workers: int, *calls: Callable[[], object]) -> list:
    """The results of independent ``calls``, in threads when ``workers`` > 1 (for compiled work that
    releases the GIL), else one after another; an exception is raised as the call raised it."""
    if workers <= 1 or len(calls) == 1:
        return [c() for c in calls]
    with ThreadPoolExecutor(len(calls)) as pool:
        return [f.result() for f in [pool.submit(c) for c in calls]]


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
        tol = AT_GATE * np.maximum(1.0, np.abs(s_out))
        sp = dec.specs[r]
        t_end = sp.global_mission.start_time + sp.controller.sample_time * dec.last_sample[r] + 1e-9
        first = np.where((p.p_end >= s_in - AT_GATE * np.maximum(1.0, np.abs(s_in))) & (first <= t_end), first, np.nan)
        last = np.where((p.p_end >= s_out - tol) & (last <= t_end), last, np.nan)
        for key, v, a, b in zip(keys, vs, first.tolist(), last.tolist()):
            times[key] = (a, math.inf if math.isinf(v.nominal_exit) else (b if math.isfinite(b) else math.nan))
    out = []
    for zi, z in enumerate(zones):
        order = dec.orders[zi] if dec.orders else range(len(z.visits))  # as granted (reorder swaps)
        visits = tuple(
            ZoneVisit(names[z.visits[vi].robot], float(z.visits[vi].s_enter), float(z.visits[vi].s_exit),
                      *times[(zi, vi)], float(z.visits[vi].nominal_enter), float(z.visits[vi].nominal_exit))
            for vi in order
        )
        out.append(ZoneRecord(z.name, visits, tuple(z.sources)))
    return tuple(out)


def _clock(runs: Sequence[SimulationResult]) -> tuple[np.ndarray, list[tuple[int, int]], float, float]:
    """The samples of the common clock where any robot moves (K,) — where every robot is parked
    (before the first start, between one robot's end and another's late start) the positions do
    not change, so one sample stands for the whole gap —, each robot's span [first, last + 1) on
    that clock, and the clock's start and step (s)."""
    ts = runs[0].scenario.controller.sample_time
    T0 = min(float(r.time[0]) for r in runs)
    spans = []
    for r in runs:
        off = int(round((float(r.time[0]) - T0) / ts))
        spans.append((off, off + len(r.time)))
    keep: list[np.ndarray] = []
    end = -1  # the union of the spans, each gap after it kept as one sample
    for lo, hi in sorted(spans):
        if lo > end:
            if end >= 0:
                keep.append(np.array([end], dtype=np.int64))  # the gap: everyone parked
            keep.append(np.arange(lo, hi, dtype=np.int64))
        elif hi > end:
            keep.append(np.arange(end, hi, dtype=np.int64))
        end = max(end, hi)
    return np.concatenate(keep), spans, T0, ts


def _positions(runs: Sequence[SimulationResult], ks: np.ndarray, spans: Sequence[tuple[int, int]],
               of: str = "state", out: np.ndarray | None = None) -> np.ndarray:
    """Every robot's true position (``of="state"``) or reference position (``"reference_pose"``)
    at the clock's samples ``ks`` (:func:`_clock`), (n, K, 2) (m): parked at its start before its
    first sample and at its last position after its last one. Written into ``out`` (at least
    (n, K, 2)) when given: a chunk's buffer reused, not allocated again."""
    shape = (len(runs), ks.size, 2)
    pos = np.empty(shape) if out is None else out.reshape(-1)[:math.prod(shape)].reshape(shape)  # contiguous
    for i, (r, (off, stop)) in enumerate(zip(runs, spans)):
        xy = getattr(r, of)
        lo, hi = np.searchsorted(ks, (off, stop))  # the chunk's samples within the robot's span
        if hi > lo and ks[hi - 1] - ks[lo] == hi - 1 - lo:  # consecutive there: a slice, parked around it
            pos[i, lo:hi] = xy[ks[lo] - off:ks[hi - 1] - off + 1, :2]
            pos[i, :lo] = xy[0, :2]
            pos[i, hi:] = xy[stop - off - 1, :2]
        else:
            pos[i] = xy[np.clip(ks - off, 0, stop - off - 1), :2]
    return pos


#: Floats (8 B) the separation search holds at once: the clock is searched in chunks of samples so
#: that memory follows this, not the fleet's span × robots (a 19,000 s mission among 1,000 robots);
#: small enough that one chunk's buffer, reused, stays in the processor's cache.
_CHUNK_FLOATS = 1 << 21


#: Samples per block of the separation search.
_BLOCK = 64


def separation(runs: Sequence[SimulationResult], radii: Sequence[float] | None = None,
               of: str = "state") -> tuple[float, tuple[float, str, str]]:
    """Smallest centre-to-centre distance (m) of any two robots at any common sample, and where:
    ``(time in s, robot a, robot b)``. Robots are parked at their start before their first sample
    and at their last position after their last one. With ``radii`` (m, per robot), the smallest
    clearance d − r_a − r_b instead (negative: the footprints overlapped). ``of="reference_pose"``:
    of their references instead of their true positions. Exact
    (:func:`mecanum.kernel.loop.pair_clearance`: blocks of samples pruned by their bounding boxes)."""
    from mecanum.kernel.loop import pair_clearance

    if len(runs) < 2:
        return math.inf, (math.nan, "", "")
    ks, spans, T0, ts = _clock(runs)
    rad = np.zeros(len(runs)) if radii is None else np.asarray(radii, dtype=float)
    chunk = max(_BLOCK, _CHUNK_FLOATS // (2 * len(runs)) // _BLOCK * _BLOCK)
    best, where = math.inf, (0, 0, 1)
    buf = np.empty((len(runs), min(chunk, ks.size), 2))
    for c0 in range(0, ks.size, chunk):  # chunks of samples, in time order: the first minimum is kept
        kc = ks[c0:c0 + chunk]
        d, k, a, b = pair_clearance(_positions(runs, kc, spans, of, buf), rad, _BLOCK)
        if d < best:
            best, where = float(d), (int(kc[int(k)]), int(a), int(b))
    names = [r.scenario.name for r in runs]
    return best, (T0 + ts * where[0], names[where[1]], names[where[2]])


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
    policy : {"none", "independent", "shared", "reorder"}, optional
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
        bytes a sample). The figures (``runs[i].outcome``) are the same either way.

    Returns
    -------
    FleetResult
        A :class:`~mecanum.sim.results.SimulationResult` per robot (named by the robot in its
        ``scenario.name``), zone visits, waits, messages, the smallest separation.

    Raises
    ------
    mecanum.model.profiles.ProfileError
        When a robot's re-plan is impossible within its limits.
    mecanum.fleet.GraphError, mecanum.fleet.ZoneError
        When the fleet cannot be planned (``fleet_problems`` says why, one line each).
    """
    if seed is not None and (isinstance(seed, bool) or int(seed) != seed):
        raise ValueError(f"seed: must be an integer, got {seed!r}")
    seed = fleet.seed if seed is None else int(seed)
    policy = fleet.policy if policy is None else policy
    if (problem := fleet_policy_problem(policy)) is not None:
        raise ValueError(f"policy: {problem}, got {policy!r}")
    if record not in ("pose", "all"):
        raise ValueError(f"record: must be 'pose' or 'all', got {record!r}")
    with no_collection():  # the passes' containers are freed by reference counting (fleet.passes)
        workers = (os.cpu_count() or 1) if workers <= 0 else workers
        dec, runs = _decide_and_track(fleet, seed, policy, fplan, workers, record)
        named = [replace(r, scenario=r.scenario.with_changes(name=n)) if r.scenario.name != n else r
                 for r, n in zip(runs, fleet.names)]
        radii = [float(r) for r in dec.plan.radii]
        same = len(set(radii)) == 1
        (sep, where), ref_clear, clear = _concurrently(
            workers, lambda: separation(named),
            lambda: separation(named, [r + 0.5 * fleet.margin for r in radii], "reference_pose")[0],
            lambda: None if same else separation(named, radii)[0])
        clear = sep - 2 * radii[0] if same else clear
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
            swaps=dec.swaps,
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
            zone, handoff = res.time_held("zone"), res.time_held("hand-off")
            rows.append((res.lateness, res.completed, [r.outcome.lateness for r in res.runs],
                         [r.outcome.completed for r in res.runs], [zone[n] for n in fleet.names], res.min_separation,
                         touch, len(res.messages), bool(res.deadlock), [handoff[n] for n in fleet.names],
                         res.unreleased, len(res.swaps)))
            ok.append(int(s))
        if progress is not None:
            progress(j + 1, len(seeds))
    n = len(fleet.robots)
    col = list(zip(*rows)) if rows else [[]] * 12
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
        handoff_wait=np.array(col[9], dtype=float).reshape(-1, n),
        unreleased=np.array(col[10], dtype=np.int64),
        swaps=np.array(col[11], dtype=np.int64),
    )
