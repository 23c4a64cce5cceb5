"""Lanes: runs that share a reference, advanced by the compiled loop between their events.

:func:`run_lanes` is the engine behind :func:`mecanum.sim.simulate.simulate`, ``simulate_batch``
and the fleet's tracking pass: it builds the frozen loop parameters once (:func:`loop_params`),
groups runs into lanes (:class:`_Lane`), and between events (a blockage starts, the way clears, a
:class:`~mecanum.reconfig.supervisor.Lookout` changes the reference) stops or re-plans a lane's
reference — changing only its knots — while every lane's runs advance on their own to their lane's
next event. :func:`lane_outcomes` and :func:`lane_result` turn its :class:`LaneOutput` into figures
and :class:`~mecanum.sim.results.SimulationResult` objects.

Times in s (sample k at t0 + k Ts, :func:`sample_index`), positions in m.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mecanum.kernel.loop import (
    ACC_DTYPE,
    LANE_DTYPE,
    FilterParams,
    Knots,
    LaneStats,
    LoopParams,
    PlanArrays,
    RunState,
    Trace,
    advance,
    trace_extras,
)
from mecanum.kernel.random import pcg64_states_from
from mecanum.model.control import FeedbackLinearizingController
from mecanum.model.estimation import ekf_initial, process_noise
from mecanum.model.kinematics import wrap_angle
from mecanum.model.metrics import TrackingStatistics, moments_from_sums
from mecanum.model.missions import NominalPlan, plan_arrays
from mecanum.model.profiles import PiecewiseProfile, ProfileError
from mecanum.model.reference import Reference
from mecanum.model.sensors import Blockage, CircleObstacle, Obstacle, ObstacleMonitor
from mecanum.reconfig.policies import compiled, replan_arrays
from mecanum.reconfig.supervisor import Lookout, Supervisor
from mecanum.scenario.spec import Scenario
from mecanum.sim.results import Contact, Event, RunOutcome, SimulationResult, TraceExtras

__all__ = ["POSE_FIELDS", "LaneOutput", "run_lanes", "lane_outcomes", "lane_result", "loop_params", "profile_knots",
           "sample_index", "last_index"]

_log = logging.getLogger(__name__)


def loop_params(scenario: Scenario) -> LoopParams:
    """The frozen parameters of the compiled loop for a scenario (see :class:`mecanum.kernel.loop.LoopParams`)."""
    est, act, geom = scenario.estimator, scenario.actuation, scenario.geometry
    ts = scenario.controller.sample_time
    q_xy, q_t, walk2 = process_noise(est, geom, ts)
    return LoopParams(
        law=FeedbackLinearizingController(geom, scenario.controller).law,
        factor=np.ascontiguousarray(scenario.sensor.factor),
        ekf=FilterParams(np.ascontiguousarray(scenario.sensor.matrix), q_xy, q_t, walk2) if est.enabled else None,
        efficiency=1.0 - float(act.slip),
        wheel_std=float(act.wheel_speed_noise),
    )


def profile_knots(profiles: Sequence[PiecewiseProfile]) -> Knots:
    """The knots of progress profiles, one row each, padded to the longest (see :class:`Knots`)."""
    if len(profiles) == 1:
        return profiles[0].knots
    width = max(p.n_knots for p in profiles)
    kn = Knots(*(np.zeros((len(profiles), width)) for _ in range(5)), np.zeros(len(profiles), dtype=np.int64))
    for g, p in enumerate(profiles):
        p.write_knots(kn, g)
    return kn


def _set_row(kn: Knots, g: int, profile: PiecewiseProfile) -> Knots:
    """The knots ``kn`` (G rows, owned by the caller) with row g set to ``profile``'s; when it does
    not fit, new arrays wider by half at least (the other rows kept). Re-planning one lane of many
    rewrites one row instead of all of them."""
    m = profile.n_knots
    width = kn.t.shape[1]
    if m > width:
        w = max(m, width * 3 // 2)
        grown = [np.zeros((kn.t.shape[0], w)) for _ in range(5)]
        for dst, src in zip(grown, kn[:5]):
            dst[:, :width] = src
        kn = Knots(*grown, kn.n)
    profile.write_knots(kn, g)
    return kn


def sample_index(t: float, t0: float, ts: float) -> int:
    """First sample index k with t0 + k Ts ≥ t."""
    return max(int(math.ceil((t - t0) / ts - 1e-9)), 0)


def last_index(progress: PiecewiseProfile, nominal: NominalPlan, t0: float, ts: float, n_cap: int, open_ended: bool) -> int:
    """The last sample of a run whose reference is ``progress``: ``n_cap`` for a run with a horizon
    or a reference that has not completed; else when it has and the plan's end time has come."""
    from mecanum.kernel.replan import last_index as compiled  # numba is loaded on first use, not on import

    return int(compiled(progress.rows, nominal.path.length, nominal.end_time, t0, ts, n_cap, open_ended))


class _Lane:
    """Runs that share one reference: same obstacles and, without geometric obstacles, same events.

    The lane owns its reference's progress profile, its obstacle monitor and its events; all its runs
    stand at the same sample ``k`` between kernel calls.
    """

    def __init__(
        self, index: int, obstacles: tuple[Obstacle, ...], scenario: Scenario, nominal: NominalPlan,
        supervisor: Lookout | None = None, last_sample: int | None = None, arrays=None,  # type: ignore[no-untyped-def]
    ) -> None:
        ts, t0 = scenario.controller.sample_time, scenario.global_mission.start_time
        self.index = index
        self.runs: list[int] = []
        self.monitor = ObstacleMonitor(obstacles, scenario.sonar, nominal.path)
        self.supervisor = Supervisor(nominal, self.monitor, scenario.policy, scenario.limits, arrays) if supervisor is None else supervisor
        transitions = {sample_index(t, t0, ts) for b in self.monitor.blockages for t in (b.start, b.end)}
        self.transitions = sorted(transitions | set(self.supervisor.transitions))
        self.windows = [(sample_index(c.appear, t0, ts), sample_index(c.disappear, t0, ts)) for c in self.monitor.circles]
        self.failure: str | None = None
        self.footprint = scenario.geometry.footprint_radius
        self.min_clearance = math.inf
        self.contacts: dict[str, list[float]] = {}  # name -> [first contact time (s), deepest overlap (m)]
        self.open_ended = scenario.horizon is None
        if last_sample is not None:  # decided by the caller (a fleet robot: the deciding pass's end)
            self.n_cap = max(int(last_sample), 1)
        else:
            if scenario.horizon is not None:
                cap_time = scenario.horizon
            else:
                span = nominal.end_time - t0
                blocked = sum(o.duration if isinstance(o, Blockage) else o.disappear - o.appear for o in obstacles)
                cap_time = span + blocked + max(60.0, 0.5 * span)
            self.n_cap = max(sample_index(t0 + cap_time, t0, ts), 1)
        # the sample budget bounds every run (memory, time): a run that would be longer is cut there
        self.n_cap = min(self.n_cap, scenario.budget.max_samples - 1)
        self.k = 0
        self.next_check = 0
        self.n_end = self._last_index(nominal, t0, ts)

    def _last_index(self, nominal: NominalPlan, t0: float, ts: float) -> int:
        return last_index(self.progress, nominal, t0, ts, self.n_cap, self.open_ended)

    @property
    def live(self) -> bool:
        return self.failure is None and self.k <= self.n_end

    @property
    def progress(self) -> PiecewiseProfile:
        """The lane's reference progress profile (m along the path)."""
        return self.supervisor.progress

    @property
    def events(self) -> list[tuple[int, str, tuple[str, ...]]]:
        """(sample index, "blocked" | "clear", obstacle names), in order."""
        return self.supervisor.events

    def look(self, t: float, probe: np.ndarray | None, nominal: NominalPlan, scenario: Scenario) -> bool:
        """Act on the way ahead at sample ``self.k`` (time t, s) seen from ``probe`` (the true
        position of the lane's first run, m; None for a lane without geometric obstacles); returns
        whether the reference changed. A re-plan the limits cannot satisfy fails the lane (its
        runs stop here, the others go on)."""
        if self.windows:
            self._touch(t, probe)
        try:
            changed = self.supervisor.look(self.k, t, probe)
        except ProfileError as exc:
            self.failure = f"at t = {t:.6g} s: {exc}"
            return False
        if changed:
            ts, t0 = scenario.controller.sample_time, scenario.global_mission.start_time
            self.n_end = self._last_index(nominal, t0, ts)
        return changed

    def decide_ahead(self, nominal: NominalPlan, scenario: Scenario) -> None:
        """Every event of a lane without geometric obstacles, before any of its samples is simulated.

        Its way ahead depends on time only (scripted blockages, a fleet's decided references), not
        on where its robots are, so its reference — stops and re-plans included — is known in
        advance: the looks at each transition are made in order here, and the lane then advances
        to its end in one kernel call. A look at t changes the reference from t on only, so the
        kernel sees the reference it would see with the looks between calls — to rounding at the
        look's own time, which the command of the sample before it reads (decided ahead: the new
        reference's start there; between calls: the old one's value there). A
        trapezoid reference with its own supervisor is decided in one compiled call
        (:func:`mecanum.kernel.replan.decide_lane`): the supervisor decides each look from the
        blockages alone, the compiled code stops and re-plans."""
        sup = self.supervisor
        # compiled re-plans (reference and plan trapezoids) and compiled stops (the robot's own limits)
        if isinstance(sup, Supervisor) and compiled(sup.progress, nominal) and not sup.limits.jerk_limited:
            self._decide_compiled(sup, nominal, scenario)
        else:
            self.decide_by_looks(nominal, scenario)

    def decide_by_looks(self, nominal: NominalPlan, scenario: Scenario) -> None:
        """:meth:`decide_ahead` one look at a time, through the supervisor's own :meth:`~Supervisor.look`."""
        ts, t0 = scenario.controller.sample_time, scenario.global_mission.start_time
        while self.live:
            self.look(t0 + ts * self.k, None, nominal, scenario)
            if self.failure is not None:
                break  # the lane's runs go up to here
            self.schedule()
            self.k = self.next_check
        if self.failure is None:
            self.k = 0

    def _decide_compiled(self, sup: Supervisor, nominal: NominalPlan, scenario: Scenario) -> None:
        from mecanum.kernel.replan import capacity, decide_lane  # numba is loaded on first use, not on import
        from mecanum.reconfig.policies import POLICY_CODE, profile_from_knots, replan_error

        ts, t0 = scenario.controller.sample_time, scenario.global_mission.start_time
        looks = sorted({0, *self.transitions})
        actions = []
        for k in looks:  # the supervisor's decisions: they depend on the blockages only
            names = self.monitor.scheduled(t0 + ts * k)
            action = sup.decide(names)
            sup.commit(k, names, action)
            actions.append(action)
        cur = sup.progress
        ms = sup.compiled_plan()
        changes = sum(1 for a in actions if a)
        width = capacity(cur.rows.shape[1], ms.nominal.shape[1], ms.missions.shape[1]) * (changes + 1)
        bufs = np.empty((2, 6, width))
        info = np.zeros(8)
        which, m, looked, n_end, code = decide_lane(
            np.array(looks, dtype=np.int64), np.array(actions, dtype=np.int64), POLICY_CODE[sup.policy],
            cur.rows, np.array(cur.durations, dtype=float), ms, sup.limits.d_max, t0, ts, nominal.path.length,
            nominal.end_time, self.n_cap, self.open_ended, bufs[0], bufs[1], info)
        done = looks[looked - 1] if looked else -1
        sup.events[:] = [e for e in sup.events if e[0] < done or (e[0] == done and code == 0)]
        sup.progress = profile_from_knots(bufs[which], m)  # on a failure: the reference before it
        if code < 0:
            error = replan_error(code, info, t0 + ts * done)
            if not isinstance(error, ProfileError):  # a discontinuity: as the supervisor's own look, raised
                raise error
            self.k = done
            self.failure = f"at t = {t0 + ts * done:.6g} s: {error}"
            return
        self.n_end = n_end
        self.k = 0
        self.next_check = n_end + 1

    def _touch(self, t: float, xy: np.ndarray) -> None:
        """Clearance to the geometric obstacles present at ``t`` (s) from the position ``xy`` (m)."""
        x, y = float(xy[0]), float(xy[1])
        for c in self.monitor.circles:
            if not (c.appear <= t < c.disappear):
                continue
            d = math.hypot(x - c.center[0], y - c.center[1]) - c.radius
            self.min_clearance = min(self.min_clearance, d)
            if d < self.footprint:
                hit = self.contacts.setdefault(c.name, [t, 0.0])
                hit[1] = max(hit[1], self.footprint - d)

    def schedule(self) -> None:
        """The next sample at which this lane must look at the way ahead again."""
        k = self.k
        if any(lo <= k < hi for lo, hi in self.windows):
            self.next_check = k + 1
        else:
            self.next_check = min(
                [self.n_end + 1] + [lo for lo, _ in self.windows if lo > k] + [j for j in self.transitions if j > k]
            )


@dataclass(frozen=True, slots=True)
class LaneOutput:
    """What the engine hands back: the runs' state and figures, the lanes, and the traces."""

    nominal: NominalPlan
    pa: PlanArrays
    specs: tuple[Scenario, ...]
    lanes: tuple[_Lane, ...]
    lane_of: np.ndarray
    state: RunState
    stats: LaneStats
    trace: Trace | None


#: The trace fields a ``record="pose"`` run keeps: true pose, reference progress and pose, δ.
POSE_FIELDS = frozenset({"state", "progress", "ref", "delay"})


def _unkept(runs: int, n: int, shape: tuple[int, ...]) -> np.ndarray:
    """A writable (runs, n, *shape) array whose samples all share one row of memory (stride 0 along
    the samples): the kernel may write every sample, nothing is kept."""
    base = np.empty((runs, 1) + shape)
    return np.lib.stride_tricks.as_strided(base, (runs, n) + shape, (base.strides[0], 0) + base.strides[2:],
                                           writeable=True)


def _new_trace(runs: int, n: int, record: str = "all") -> Trace:
    shapes = {"state": (3,), "meas": (3,), "est": (3,), "wheels": (4,), "sat": (), "progress": (), "speed": (),
              "ref": (3,), "ref_vel": (3,), "delay": ()}

    def f(name: str) -> np.ndarray:
        if record == "pose" and name not in POSE_FIELDS:
            return _unkept(runs, n, shapes[name])
        return np.empty((runs, n) + shapes[name])  # every sample a run reaches is written

    return Trace(**{name: f(name) for name in shapes})


def _grow(trace: Trace, n: int) -> Trace:
    """The trace with room for at least n samples (grown by half at least), its samples kept."""
    n = max(n, trace.state.shape[1] * 3 // 2)
    out = []
    for name, arr in zip(Trace._fields, trace):
        if arr.strides[1] == 0:  # not kept
            out.append(_unkept(arr.shape[0], n, arr.shape[2:]))
            continue
        new = np.empty((arr.shape[0], n) + arr.shape[2:])
        new[:, : arr.shape[1]] = arr
        out.append(new)
    return Trace(*out)


def run_lanes(
    specs: Sequence[Scenario], nominal: NominalPlan, store: bool,
    supervisor: Lookout | None = None, last_sample: int | None = None, record: str = "all",
) -> LaneOutput:
    """Simulate resolved runs (all of one scenario, differing in seed and obstacles) in the calling
    thread; the compiled loop runs without the GIL, so several calls run in parallel threads.

    A ``supervisor`` given (one run only) acts on the way ahead instead of the lane's own — the
    fleet engine replays a robot's decided references this way, at the sample indices listed in its
    ``transitions``; ``last_sample`` (its own sample index) is then the run's cap, as the caller
    decided it (the fleet's deciding pass), instead of the horizon or the open-ended bound;
    ``record="pose"`` stores only :data:`POSE_FIELDS` of the trace."""
    scenario = specs[0]
    ts = scenario.controller.sample_time
    t0 = scenario.global_mission.start_time
    prm = loop_params(scenario)
    pa = plan_arrays(nominal, ts, scenario.goal_tolerance)
    runs = len(specs)
    # the plan as the compiled re-planning reads it, once for every lane of a trapezoid reference
    arrays = replan_arrays(nominal) if supervisor is None and compiled(nominal.progress, nominal) else None

    lanes: list[_Lane] = []
    by_obstacles: dict[tuple[Obstacle, ...], _Lane] = {}
    lane_of = np.empty(runs, dtype=np.int64)
    for r, spec in enumerate(specs):
        obs = spec.obstacles
        shared = not any(isinstance(o, CircleObstacle) for o in obs)
        lane = by_obstacles.get(obs) if shared else None
        if lane is None:
            lane = _Lane(len(lanes), obs, scenario, nominal, supervisor, last_sample, arrays)
            lanes.append(lane)
            if shared:
                by_obstacles[obs] = lane
        lane.runs.append(r)
        lane_of[r] = lane.index
    for lane in lanes:
        if not lane.windows:
            lane.decide_ahead(nominal, scenario)

    start = nominal.path.pose(0.0)
    start[2] = wrap_angle(start[2])
    xh0, p0 = ekf_initial(start, scenario.estimator)
    acc = np.zeros(runs, dtype=ACC_DTYPE)
    acc["min_saturation"] = 1.0
    state = RunState(
        k=np.zeros(runs, dtype=np.int64),
        lane=lane_of,
        pose=np.repeat(start[None], runs, axis=0),
        xhat=np.repeat(xh0[None], runs, axis=0),
        pcov=np.repeat(p0[None], runs, axis=0),
        rng=pcg64_states_from([spec.seed for spec in specs]),
        wheel_rng=pcg64_states_from([[spec.seed, 2] for spec in specs]) if prm.wheel_std > 0 else None,
        acc=acc,
        arrival=np.full((runs, len(nominal.missions)), np.nan),
    )
    rec = np.zeros(len(lanes), dtype=LANE_DTYPE)
    rec["max_delay"] = -np.inf
    rec["leader"] = [lane.runs[0] for lane in lanes]
    stats = LaneStats(rec, np.full((len(lanes), len(nominal.missions)), np.nan))
    trace = _new_trace(runs, max(lane.n_end for lane in lanes) + 1, record) if store else None
    ref = profile_knots([lane.progress for lane in lanes])

    while True:
        changed: list[int] = []
        for lane in lanes:
            if lane.live and lane.k == lane.next_check:
                if lane.look(t0 + ts * lane.k, state.pose[lane.runs[0], :2], nominal, scenario):
                    changed.append(lane.index)
                if lane.live:
                    lane.schedule()
            # a lane that has ended or failed stops where it is (a lane decided ahead: at its failure)
            rec[lane.index]["stop"] = min(lane.next_check, lane.n_end + 1) if lane.live else lane.k
        if not (rec["k"] < rec["stop"]).any():
            break
        if len(lanes) == 1 and changed:
            ref = lanes[0].progress.knots
        for g in changed if len(lanes) > 1 else ():  # rows of the lanes' own copy (not the profiles')
            ref = _set_row(ref, g, lanes[g].progress)
        if trace is not None:  # room for the samples of this call (a stopped lane's end is open)
            need = int(rec["stop"].max())
            if need > trace.state.shape[1]:
                trace = _grow(trace, need)
        advance(prm, pa, ref, state, stats, trace)
        for lane in lanes:
            lane.k = int(rec[lane.index]["stop"])
    return LaneOutput(nominal, pa, tuple(specs), tuple(lanes), lane_of, state, stats, trace)


def lane_outcomes(out: LaneOutput) -> dict[str, np.ndarray]:
    """Per-run figures from the kernel's accumulators and the lanes' pass (arrays over runs)."""
    nominal_ends = np.array([pm.nominal_end for pm in out.nominal.missions])
    acc, rec = out.state.acc, out.stats.rec[out.lane_of]
    arrival = out.stats.arrival[out.lane_of]
    n = acc["samples"]
    ts = out.specs[0].controller.sample_time
    t_end = out.specs[0].global_mission.start_time + ts * (n - 1)
    done = np.isfinite(arrival[:, -1])
    late = np.where(done, arrival[:, -1] - nominal_ends[-1], np.maximum(t_end - nominal_ends[-1], 0.0))
    mean, std = moments_from_sums(n, acc["sum_abs"], acc["sum_sq"])
    met = np.array([len({nm for _, kind, names in lane.events if kind == "blocked" for nm in names})
                    for lane in out.lanes], dtype=np.int64)
    clear = np.array([lane.min_clearance for lane in out.lanes])
    return {
        "mean_abs": mean,
        "std_abs": std,
        "max_abs": acc["max_abs"].copy(),
        "arrival_times": arrival,
        "delays_at_arrival": arrival - nominal_ends,
        "robot_arrival_times": out.state.arrival.copy(),
        "lateness": late,
        "final_delay": rec["delay"].copy(),
        "max_delay": rec["max_delay"].copy(),
        "peak_speed": rec["peak_speed"].copy(),
        "effort": acc["effort"] - acc["last_effort"],
        "saturated_fraction": acc["saturated"] / np.maximum(n, 1),
        "obstacles_met": met[out.lane_of],
        "samples": n.astype(np.int64),
        "min_clearance": clear[out.lane_of],
        "contact": np.array([bool(lane.contacts) for lane in out.lanes], dtype=bool)[out.lane_of],
    }


def _run_outcome(out: LaneOutput, figs: dict[str, np.ndarray], r: int) -> RunOutcome:
    """Row r of :func:`lane_outcomes` as one run's :class:`RunOutcome`."""
    acc = out.state.acc[r]
    lane = out.lanes[int(out.lane_of[r])]
    return RunOutcome(
        tracking=TrackingStatistics(
            tuple(float(v) for v in figs["mean_abs"][r]), tuple(float(v) for v in figs["std_abs"][r]),
            tuple(float(v) for v in figs["max_abs"][r]), int(figs["samples"][r]),
        ),
        arrival_times=tuple(float(a) for a in figs["arrival_times"][r]),
        robot_arrival_times=tuple(float(a) for a in figs["robot_arrival_times"][r]),
        nominal_ends=tuple(pm.nominal_end for pm in out.nominal.missions),
        lateness=float(figs["lateness"][r]),
        final_delay=float(figs["final_delay"][r]),
        max_delay=float(figs["max_delay"][r]),
        peak_speed=float(figs["peak_speed"][r]),
        effort=float(figs["effort"][r]),
        max_wheel_speed=float(acc["max_wheel"]),
        saturated_fraction=float(figs["saturated_fraction"][r]),
        obstacles_met=int(figs["obstacles_met"][r]),
        samples=int(figs["samples"][r]),
        min_clearance=float(figs["min_clearance"][r]),
        contacts=tuple(Contact(name, t, depth) for name, (t, depth) in lane.contacts.items()),
    )


def lane_result(out: LaneOutput, figs: dict[str, np.ndarray], r: int) -> SimulationResult:
    spec, nominal = out.specs[r], out.nominal
    lane = out.lanes[int(out.lane_of[r])]
    tr = out.trace
    assert tr is not None
    n = int(out.state.acc[r]["samples"])
    # one run: the result holds views of the trace (no second copy of every sample); many: copies,
    # so that a kept run does not hold the whole block's trace alive
    copy: Callable[[np.ndarray], np.ndarray] = (lambda a: a) if tr.state.shape[0] == 1 else np.copy

    def own(name: str, row: int = r) -> np.ndarray:  # a field the run did not keep reads NaN (read-only)
        a = getattr(tr, name)
        return np.broadcast_to(np.nan, (n,) + a.shape[2:]) if a.strides[1] == 0 else copy(a[row, :n])

    time = spec.global_mission.start_time + spec.controller.sample_time * np.arange(n)
    progress = own("progress")
    delays = own("delay", lane.runs[0])  # written by the lane's leader
    state = own("state")
    return SimulationResult(
        scenario=spec,
        plan=nominal,
        policy=spec.policy,
        reference=Reference(nominal.path, lane.progress),
        time=time,
        progress=progress,
        reference_pose=own("ref"),
        reference_velocity=own("ref_vel"),
        extras=TraceExtras(functools.partial(_extras, out.pa, progress, state)),
        state=state,
        measurement=own("meas"),
        wheel_speeds=own("wheels"),
        saturation=own("sat"),
        estimate=own("est") if spec.estimator.enabled else None,  # without a filter: Y
        delay=delays,
        clearance=lane.monitor.clearance(time, state[:, :2]),
        events=tuple(
            Event(float(time[k]), kind, names, float(progress[k]), _clean(float(delays[k])))
            for k, kind, names in lane.events
        ),
        outcome=_run_outcome(out, figs, r),
    )


def _extras(pa: PlanArrays, progress: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A stored run's nominal pose (m, m, rad) and its robot's own δ (s) (:func:`~mecanum.kernel.loop.trace_extras`)."""
    nominal, robot_delay = np.empty((progress.size, 3)), np.empty(progress.size)
    trace_extras(pa, np.ascontiguousarray(progress), np.ascontiguousarray(state), nominal, robot_delay)
    return nominal, robot_delay


def _clean(delay: float) -> float:
    """δ (s) with the round-off of the inversion (|δ| < 1 ns, e.g. −1.4e-14) shown as 0."""
    return 0.0 if abs(delay) < 1e-9 else delay
