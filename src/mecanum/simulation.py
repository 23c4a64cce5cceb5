"""Closed-loop simulation (the whole of Fig. 3): the simulator owns time.

Each sample k (t_k = t0 + k Ts): measure ``Y_k = X_k + e_k`` (``e_k ~ N(0, W)`` from the run's seeded
generator), compute the wheel speeds with the controller from ``Y_k`` and the reference at t_k and
t_{k+1}, hold them over the sample, and move the true state exactly (constant body twist, closed-form
SE(2) exponential). That loop is the compiled kernel of :mod:`mecanum.kernel`; this module drives it
between events (a blockage starts, the way clears), when the reference is stopped or re-planned, for
one run or a batch of runs (runs that share obstacles share their reference and events).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from .control import FeedbackLinearizingController
from .estimation import ekf_initial
from .kernel import ACC_FIELDS, track_kernel, track_kernel_serial
from .kinematics import wrap_angle
from .metrics import (
    ON_TIME_TOLERANCE,
    ObstacleDelay,
    TrackingStatistics,
    control_effort,
    obstacle_delays,
    summarize_runs,
    tracking_errors,
    tracking_statistics,
)
from .missions import NominalPlan, plan
from .reconfig import POLICIES, Policy, delay, replan, stop
from .reference import Reference
from .scenario import Scenario
from .sensors import Blockage, CircleObstacle, Obstacle, ObstacleMonitor

__all__ = ["Event", "SimulationResult", "BatchResult", "simulate", "simulate_batch", "track", "run_obstacles", "resolve"]

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Event:
    """A change of the way ahead during a run.

    Attributes
    ----------
    time : float
        Sample time (s) at which it was acted on.
    kind : {"blocked", "clear"}
        ``blocked``: the reference starts to stop; ``clear``: it is re-planned by the policy.
    obstacles : tuple of str
        Names of the obstacles blocking at that time (empty for ``clear``).
    progress : float
        Reference progress then (m).
    delay : float
        δ then (s).
    """

    time: float
    kind: str
    obstacles: tuple[str, ...]
    progress: float
    delay: float


@dataclass(frozen=True, slots=True)
class SimulationResult:
    """What a closed-loop run produced; every array has one row per sample k = 0..N.

    Attributes
    ----------
    scenario : Scenario
    plan : NominalPlan
    policy : str
        Reconfiguration policy used.
    reference : Reference
        The reference tracked, with every re-planning spliced in.
    time : ndarray, shape (N+1,)
        Sample times (s).
    progress : ndarray, shape (N+1,)
        Reference progress s along the global path (m).
    reference_pose, reference_velocity : ndarray, shape (N+1, 3)
        Y_ref (m, m, rad; θ unwrapped) and Ẏ_ref (m/s, m/s, rad/s).
    state : ndarray, shape (N+1, 3)
        True pose X (m, m, rad; θ wrapped).
    measurement : ndarray, shape (N+1, 3)
        Measured pose Y = X + e.
    wheel_speeds : ndarray, shape (N+1, 4)
        Wheel speeds held from t_k to t_{k+1} (rad/s), order FL, FR, RL, RR.
    saturation : ndarray, shape (N+1,)
        Wheel-limit scaling applied to the command (1: none).
    estimate : ndarray, shape (N+1, 3), or None
        The Kalman estimate the controller used (m, m, rad), when the scenario's estimator is on.
    nominal_pose : ndarray, shape (N+1, 3)
        The nominal (planned) reference pose, for comparison (m, m, rad).
    delay : ndarray, shape (N+1,)
        δ(t) of the reference tracked (s): t − s_nom⁻¹(s_ref(t)).
    robot_delay : ndarray, shape (N+1,)
        The same for the robot's true position projected on the path (s); noisy where the nominal
        is slow.
    clearance : ndarray, shape (N+1,)
        Distance from the robot centre to the nearest present geometric obstacle's edge (m); inf
        when none is present.
    events : tuple of Event
    """

    scenario: Scenario
    plan: NominalPlan
    policy: str
    reference: Reference
    time: Array
    progress: Array
    reference_pose: Array
    reference_velocity: Array
    state: Array
    measurement: Array
    wheel_speeds: Array
    saturation: Array
    estimate: Array | None
    nominal_pose: Array
    delay: Array
    robot_delay: Array
    clearance: Array
    events: tuple[Event, ...]

    def errors(self, against: str = "state") -> Array:
        """Tracking error ``Y_ref − X`` (``against="state"``) or ``Y_ref − Y`` (``"measurement"``), (N+1, 3)."""
        return tracking_errors(self.reference_pose, self._actual(against))

    def tracking_statistics(self, against: str = "state") -> TrackingStatistics:
        """Table-2 statistics of the run against the true state or the measurement."""
        return tracking_statistics(self.reference_pose, self._actual(against))

    def _actual(self, against: str) -> Array:
        if against == "state":
            return self.state
        if against == "measurement":
            return self.measurement
        raise ValueError(f"against: must be 'state' or 'measurement', got {against!r}")

    def arrival_times(self) -> list[float | None]:
        """Per mission, the first sample time (s) at which the reference has reached its goal, or None."""
        out: list[float | None] = []
        for pm in self.plan.missions:
            reached = np.nonzero(self.progress >= pm.s_end - 1e-9)[0]
            out.append(float(self.time[reached[0]]) if reached.size else None)
        return out

    @property
    def completed(self) -> bool:
        """Whether the reference reached the last goal within the horizon."""
        return self.arrival_times()[-1] is not None

    def delays_at_arrival(self) -> list[float | None]:
        """Per mission, arrival time − nominal end time (s), or None if it did not arrive."""
        return [
            None if a is None else a - pm.nominal_end for a, pm in zip(self.arrival_times(), self.plan.missions)
        ]

    @property
    def lateness(self) -> float:
        """How late the global mission ended against its nominal end (s).

        For a run that did not finish within its horizon this is a lower bound,
        ``max(t_end − nominal end, 0)``; see :attr:`completed`.
        """
        last = self.arrival_times()[-1]
        end = self.plan.missions[-1].nominal_end
        return last - end if last is not None else max(float(self.time[-1]) - end, 0.0)

    @property
    def final_delay(self) -> float:
        """δ at the last sample (s)."""
        return float(self.delay[-1])

    @property
    def peak_speed(self) -> float:
        """Largest path speed of the reference tracked (m/s)."""
        return float(np.max(np.abs(self.reference.speed(self.time))))

    @property
    def effort(self) -> float:
        """Control effort ∫‖u‖² dt over the applied commands (rad²/s)."""
        return control_effort(self.wheel_speeds[:-1], self.scenario.controller.sample_time)

    def obstacle_delays(self) -> list[ObstacleDelay]:
        """Per obstacle of the scenario: when it was met, the peak delay and when it was compensated."""
        met: list[tuple[str, float | None]] = []
        for ob in self.scenario.obstacles:
            times = [e.time for e in self.events if e.kind == "blocked" and ob.name in e.obstacles]
            met.append((ob.name, times[0] if times else None))
        return obstacle_delays(self.time, self.delay, met)


def _kernel_args(controller: FeedbackLinearizingController) -> tuple:
    p, g = controller.params, controller.geometry
    wmax = -1.0 if g.max_wheel_speed is None else float(g.max_wheel_speed)
    return (p.gains, float(p.sample_time), p.discretization == "exact", wmax, float(g.l), float(g.wheel_radius))


def _model_vector(scenario: Scenario) -> Array:
    """The kernel's model parameters: estimator and actuation (see kernel.track_kernel)."""
    est, act, g = scenario.estimator, scenario.actuation, scenario.geometry
    ts = scenario.controller.sample_time
    q_xy = (est.wheel_speed_std * g.wheel_radius / 2 * ts) ** 2
    q_t = (est.wheel_speed_std * g.wheel_radius / (2 * g.l) * ts) ** 2
    return np.array([1.0 if est.enabled else 0.0, q_xy, q_t, est.slip_walk**2, act.slip, act.wheel_speed_noise])


def _new_acc(runs: int) -> Array:
    acc = np.zeros((runs, len(ACC_FIELDS)))
    acc[:, ACC_FIELDS.index("min_saturation")] = 1.0
    return acc


def track(
    controller: FeedbackLinearizingController,
    reference_poses: Array,
    initial_state: Array,
    noise: Array,
) -> tuple[Array, Array, Array, Array, Array]:
    """Run the tracking loop (the compiled kernel) for R runs at once over n samples.

    Parameters
    ----------
    controller : FeedbackLinearizingController
    reference_poses : ndarray, shape (n+1, 3) or (R, n+1, 3)
        Y_ref at t_0 … t_n (m, m, rad), shared by all runs or one row per run.
    initial_state : ndarray, shape (R, 3)
        X at t_0 (m, m, rad).
    noise : ndarray, shape (R, n, 3)
        Measurement noise e_k for k = 0 … n−1.

    Returns
    -------
    state, measurement : ndarray, shape (R, n, 3)
        X_k and Y_k for k = 0 … n−1.
    wheel_speeds : ndarray, shape (R, n, 4)
    saturation : ndarray, shape (R, n)
    final_state : ndarray, shape (R, 3)
        X_n.
    """
    noise = np.ascontiguousarray(noise, dtype=float)
    runs, samples = noise.shape[0], noise.shape[1]
    ref = np.asarray(reference_poses, dtype=float)
    if ref.ndim == 2:
        ref, group = ref[None], np.zeros(runs, dtype=np.int64)
    else:
        group = np.arange(runs, dtype=np.int64)
    ref = np.ascontiguousarray(ref)
    x = np.array(initial_state, dtype=float, order="C")
    state = np.empty((runs, samples, 3))
    meas = np.empty((runs, samples, 3))
    wheels = np.empty((runs, samples, 4))
    sat = np.empty((runs, samples))
    track_kernel_serial(
        ref, group, 0, x, noise, np.eye(3), *_kernel_args(controller), True, state, meas, wheels, sat,
        _new_acc(runs), np.zeros(6), np.eye(3), np.zeros((runs, 4)), np.zeros((runs, 4, 4)),
        np.zeros((runs, 0, 4)), np.empty((runs, samples, 3)),
    )
    return state, meas, wheels, sat, x


def _index(t: float, t0: float, ts: float) -> int:
    """First sample index k with t0 + k Ts ≥ t."""
    return max(int(math.ceil((t - t0) / ts - 1e-9)), 0)


def run_obstacles(scenario: Scenario, seed: int) -> tuple[Obstacle, ...]:
    """The obstacles of one run: the scenario's, then its random ones drawn from ``seed``.

    Random obstacles use a generator of their own, ``default_rng([seed, 1])``, so they do not shift
    the measurement noise (``default_rng(seed)``).
    """
    ro = scenario.random_obstacles
    if ro is None:
        return scenario.obstacles
    gm = scenario.global_mission
    windows = list(zip(gm.nominal_starts.tolist(), gm.nominal_ends.tolist()))
    return scenario.obstacles + ro.draw(np.random.default_rng([int(seed), 1]), windows)


def resolve(scenario: Scenario, seed: int | None = None) -> Scenario:
    """The scenario of one run: seed fixed, random obstacles drawn and made explicit."""
    seed = scenario.seed if seed is None else int(seed)
    return scenario.with_changes(seed=seed, obstacles=run_obstacles(scenario, seed), random_obstacles=None)


class _Lane:
    """Runs that share one reference: same obstacles and, without geometric obstacles, same events."""

    def __init__(self, runs: list[int], obstacles: tuple[Obstacle, ...], scenario: Scenario, nominal: NominalPlan,
                 n_cap: int, open_ended: bool) -> None:
        ts, t0 = scenario.controller.sample_time, scenario.global_mission.start_time
        self.runs = runs
        self.monitor = ObstacleMonitor(obstacles, scenario.sonar, nominal.path)
        self.transitions = sorted({_index(t, t0, ts) for b in self.monitor.blockages for t in (b.start, b.end)})
        self.windows = [(_index(c.appear, t0, ts), _index(c.disappear, t0, ts)) for c in self.monitor.circles]
        self.progress = nominal.progress
        self.stopped = False
        self.active: set[str] = set()
        self.events: list[tuple[int, str, tuple[str, ...]]] = []
        self.n_cap, self.open_ended = n_cap, open_ended
        self.next_check = 0
        self.n_end = n_cap
        self.index = 0

    def last_index(self, nominal: NominalPlan, t0: float, ts: float) -> int:
        if not self.open_ended or self.progress.p_end < nominal.path.length - 1e-9:
            return self.n_cap
        done = max(float(self.progress.time_at(nominal.path.length)[0]), nominal.end_time)
        return min(_index(done, t0, ts), self.n_cap)

    def schedule(self, k: int) -> None:
        """The next sample at which this lane must look at the way ahead again."""
        if k > self.n_end:
            self.next_check = np.iinfo(np.int64).max
        elif any(lo <= k < hi for lo, hi in self.windows):
            self.next_check = k + 1
        else:
            self.next_check = min(
                [self.n_end + 1] + [lo for lo, _ in self.windows if lo > k] + [j for j in self.transitions if j > k]
            )


#: Most samples advanced per kernel call (bounds the noise buffer: runs × chunk × 3 floats).
_CHUNK = 4096


def _engine(scenario: Scenario, seeds: list[int], policy: Policy, store: bool, serial: bool = False) -> dict:
    """Simulate one run per seed; returns the raw per-run and per-lane data.

    ``serial`` selects the kernel compiled without threads (and without the GIL) for single runs.
    """
    kernel = track_kernel_serial if serial else track_kernel
    if policy not in POLICIES:
        raise ValueError(f"policy: must be one of {', '.join(POLICIES)}, got {policy!r}")
    nominal = plan(scenario.global_mission, scenario.limits, scenario.geometry)
    path, limits = nominal.path, scenario.limits
    ts = scenario.controller.sample_time
    t0 = scenario.global_mission.start_time
    span = nominal.end_time - t0
    controller = FeedbackLinearizingController(scenario.geometry, scenario.controller)
    kargs = _kernel_args(controller)
    runs = len(seeds)

    lanes: list[_Lane] = []
    by_obstacles: dict[tuple[Obstacle, ...], _Lane] = {}
    lane_of = np.empty(runs, dtype=np.int64)
    for r, seed in enumerate(seeds):
        obs = run_obstacles(scenario, seed)
        shared = not any(isinstance(o, CircleObstacle) for o in obs)
        if shared and obs in by_obstacles:
            lane = by_obstacles[obs]
            lane.runs.append(r)
        else:
            if scenario.horizon is not None:
                cap_time, open_ended = scenario.horizon, False
            else:
                blocked = sum(o.duration if isinstance(o, Blockage) else o.disappear - o.appear for o in obs)
                cap_time, open_ended = span + blocked + max(60.0, 0.5 * span), True
            lane = _Lane([r], obs, scenario, nominal, max(_index(t0 + cap_time, t0, ts), 1), open_ended)
            lane.index = len(lanes)
            lanes.append(lane)
            if shared:
                by_obstacles[obs] = lane
        lane_of[r] = lane.index
    n_max = max(lane.n_cap for lane in lanes)
    times = t0 + ts * np.arange(n_max + 2)
    base_s, base_v, _ = nominal.progress.sample(times)
    base_pose = path.pose(base_s)
    ref = np.repeat(base_pose[None], len(lanes), axis=0)
    ref_s = np.repeat(base_s[None], len(lanes), axis=0)
    ref_v = np.repeat(base_v[None], len(lanes), axis=0)

    rngs = [np.random.default_rng(int(seed)) for seed in seeds]
    wheel_std = scenario.actuation.wheel_speed_noise
    wheel_rngs = [np.random.default_rng([int(seed), 2]) for seed in seeds] if wheel_std > 0 else []
    x = np.repeat(base_pose[:1], runs, axis=0)
    x[:, 2] = wrap_angle(x[:, 2])
    acc = _new_acc(runs)
    model = _model_vector(scenario)
    cov = scenario.sensor.matrix
    xh0, p0 = ekf_initial(x[0], scenario.estimator)
    xhat = np.repeat(xh0[None], runs, axis=0)
    pcov = np.repeat(p0[None], runs, axis=0)
    if store:
        full_state = np.empty((runs, n_max + 1, 3))
        full_meas = np.empty((runs, n_max + 1, 3))
        full_wheels = np.empty((runs, n_max + 1, 4))
        full_sat = np.empty((runs, n_max + 1))
        full_est = np.empty((runs, n_max + 1, 3))
    dummy3, dummy4, dummy1 = np.empty((0, 0, 3)), np.empty((0, 0, 4)), np.empty((0, 0))
    factor = scenario.sensor.factor
    for lane in lanes:
        lane.n_end = lane.last_index(nominal, t0, ts)
    k = 0
    while True:
        live = [g for g, lane in enumerate(lanes) if k <= lane.n_end]
        if not live:
            break
        for g in live:
            lane = lanes[g]
            if lane.next_check != k:
                continue
            probe = x[lane.runs[0], :2]
            names = lane.monitor.blocking(float(times[k]), probe, float(ref_s[g, k]))
            changed = False
            if names and not lane.stopped:
                lane.progress = stop(lane.progress, float(times[k]), limits)
                lane.stopped = changed = True
                lane.events.append((k, "blocked", names))
            elif names and not set(names) <= lane.active:
                lane.events.append((k, "blocked", names))
            elif not names and lane.stopped:
                lane.progress = replan(policy, lane.progress, float(times[k]), nominal, limits)
                lane.stopped, changed = False, True
                lane.events.append((k, "clear", names))
            lane.active = set(names)
            if changed:
                ref_s[g, k:], ref_v[g, k:], _ = lane.progress.sample(times[k:])
                ref[g, k:] = path.pose(ref_s[g, k:])
                lane.n_end = lane.last_index(nominal, t0, ts)
            lane.schedule(k)
        k_next = min(min(lanes[g].next_check for g in live), k + _CHUNK)
        idx = np.concatenate([lanes[g].runs for g in live])
        idx.sort()
        n = k_next - k
        noise = np.empty((idx.size, n, 3))
        for i, r in enumerate(idx):
            rngs[r].standard_normal(out=noise[i])
        wn = np.empty((idx.size, n if wheel_std > 0 else 0, 4))
        if wheel_std > 0:
            for i, r in enumerate(idx):
                wheel_rngs[r].standard_normal(out=wn[i])
        xa = np.ascontiguousarray(x[idx])
        aa = np.ascontiguousarray(acc[idx])
        xh, pc = np.ascontiguousarray(xhat[idx]), np.ascontiguousarray(pcov[idx])
        if store:
            st, me, wh, sa = np.empty((idx.size, n, 3)), np.empty((idx.size, n, 3)), np.empty((idx.size, n, 4)), np.empty((idx.size, n))
            es = np.empty((idx.size, n, 3))
        else:
            st, me, wh, sa, es = dummy3, dummy3, dummy4, dummy1, dummy3
        kernel(
            ref, lane_of[idx], k, xa, noise, factor, *kargs, store, st, me, wh, sa, aa, model, cov, xh, pc, wn, es
        )
        x[idx], acc[idx], xhat[idx], pcov[idx] = xa, aa, xh, pc
        if store:
            full_state[idx, k:k_next], full_meas[idx, k:k_next] = st, me
            full_wheels[idx, k:k_next], full_sat[idx, k:k_next] = wh, sa
            full_est[idx, k:k_next] = es
        k = k_next
    out = dict(nominal=nominal, lanes=lanes, lane_of=lane_of, times=times, ref=ref, ref_s=ref_s, ref_v=ref_v, acc=acc)
    if store:
        out.update(state=full_state, meas=full_meas, wheels=full_wheels, sat=full_sat, est=full_est)
    return out


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Per-run figures of a batch of runs (index r = run, m = mission).

    Attributes
    ----------
    scenario : Scenario
    policy : str
    seeds : ndarray (R,) of int
    mean_abs, std_abs, max_abs : ndarray (R, 3)
        Table-2 statistics of each run against the true state (m, m, rad).
    arrival_times : ndarray (R, M)
        First sample at which the reference reached each goal (s); NaN if it did not.
    delays_at_arrival : ndarray (R, M)
        arrival − nominal end (s); NaN if it did not arrive.
    nominal_ends : ndarray (M,)
        Nominal end times (s).
    lateness, final_delay, max_delay : ndarray (R,)
        Global-mission end − nominal end (a lower bound for a run unfinished within its horizon),
        δ at the end and its maximum (s).
    peak_speed : ndarray (R,)
        Largest reference speed (m/s).
    effort : ndarray (R,)
        ∫‖u‖² dt (rad²/s).
    obstacles_met : ndarray (R,) of int
        How many obstacles blocked the way.
    samples : ndarray (R,) of int
    runs : tuple of SimulationResult or None
        The full results, when asked for.
    """

    scenario: Scenario
    policy: str
    seeds: NDArray[np.int64]
    mean_abs: Array
    std_abs: Array
    max_abs: Array
    arrival_times: Array
    delays_at_arrival: Array
    nominal_ends: Array
    lateness: Array
    final_delay: Array
    max_delay: Array
    peak_speed: Array
    effort: Array
    obstacles_met: NDArray[np.int64]
    samples: NDArray[np.int64]
    runs: tuple[SimulationResult, ...] | None = None

    def __len__(self) -> int:
        return int(self.seeds.size)

    @property
    def completed(self) -> NDArray[np.bool_]:
        """(R,) whether each run finished the global mission within its horizon."""
        return np.isfinite(self.arrival_times[:, -1])

    def on_time(self, tolerance: float) -> NDArray[np.bool_]:
        """(R,) whether each run finished the global mission at most ``tolerance`` (s) late."""
        return self.completed & (self.lateness <= tolerance)

    def summary(self, tolerance: float = ON_TIME_TOLERANCE) -> dict[str, object]:
        """Statistics across the runs (see :func:`mecanum.metrics.summarize_runs`)."""
        return summarize_runs(
            self.lateness, self.delays_at_arrival, self.mean_abs, self.std_abs, self.final_delay, tolerance
        )

    def missions_on_time(self, tolerance: float) -> NDArray[np.bool_]:
        """(R, M) whether each mission arrived at most ``tolerance`` (s) after its nominal end."""
        with np.errstate(invalid="ignore"):
            return self.delays_at_arrival <= tolerance


def simulate_batch(
    scenario: Scenario,
    seeds: Sequence[int],
    *,
    policy: Policy | None = None,
    keep_runs: bool = False,
    workers: int = 1,
    block: int = 256,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Simulate one run per seed, advancing the runs together through the compiled kernel.

    Each run is the single run ``simulate(scenario, seed=seed)`` — same noise, same random obstacles,
    same events — and its figures equal that run's. Runs with the same obstacles share one reference
    and its re-planning; geometric obstacles make events depend on the run's own motion.

    Parameters
    ----------
    scenario : Scenario
    seeds : sequence of int
        One run per seed (≥ 0).
    policy : {"catch-up", "deadline", "none"}, optional
        Overrides ``scenario.policy``.
    keep_runs : bool
        Also return every run's full :class:`SimulationResult` (memory: ~120 bytes per sample per run).
    workers : int
        Threads for the kernel (0: every core).
    block : int
        Runs simulated together at most (bounds memory).
    progress : callable, optional
        Called as ``progress(runs_done, runs_total)`` after each block.
    """
    policy = scenario.policy if policy is None else policy
    seeds = [int(s) for s in seeds]
    if any(s < 0 for s in seeds):
        raise ValueError("seeds: must be >= 0")
    cores = numba.config.NUMBA_NUM_THREADS
    workers = cores if workers <= 0 else min(workers, cores)
    previous = numba.get_num_threads()
    numba.set_num_threads(workers)
    parts: list[dict] = []
    runs: list[SimulationResult] = []
    try:
        for b in range(0, len(seeds), block):
            chunk = seeds[b : b + block]
            raw = _engine(scenario, chunk, policy, keep_runs)
            parts.append(_summaries(raw))
            if keep_runs:
                runs.extend(_result(scenario, seed, policy, raw, r) for r, seed in enumerate(chunk))
            if progress is not None:
                progress(min(b + block, len(seeds)), len(seeds))
    finally:
        numba.set_num_threads(previous)
    cat = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]} if parts else {}
    nominal = plan(scenario.global_mission, scenario.limits, scenario.geometry)
    return BatchResult(
        scenario=scenario,
        policy=policy,
        seeds=np.array(seeds, dtype=np.int64),
        nominal_ends=np.array([pm.nominal_end for pm in nominal.missions]),
        runs=tuple(runs) if keep_runs else None,
        **cat,
    )


def _summaries(raw: dict) -> dict[str, Array]:
    """Per-run figures from the kernel's accumulators and the lanes' references."""
    nominal: NominalPlan = raw["nominal"]
    lanes: list[_Lane] = raw["lanes"]
    times, ref_s, ref_v, acc = raw["times"], raw["ref_s"], raw["ref_v"], raw["acc"]
    ends = np.array([pm.s_end for pm in nominal.missions])
    nominal_ends = np.array([pm.nominal_end for pm in nominal.missions])
    per_lane = []
    for g, lane in enumerate(lanes):
        n = lane.n_end + 1
        s = ref_s[g, :n]
        arrival = np.full(ends.size, np.nan)
        for m, s_end in enumerate(ends):
            hit = np.nonzero(s >= s_end - 1e-9)[0]
            if hit.size:
                arrival[m] = times[hit[0]]
        d = _lane_delays(nominal, times[:n], s)
        if np.isfinite(arrival[-1]):
            late = arrival[-1] - nominal_ends[-1]
        else:  # unfinished within the horizon: a lower bound, as SimulationResult.lateness
            late = max(times[n - 1] - nominal_ends[-1], 0.0)
        met = {name for _, kind, names in lane.events if kind == "blocked" for name in names}
        per_lane.append((n, arrival, arrival - nominal_ends, late, float(d[-1]),
                         float(d.max()), float(np.max(np.abs(ref_v[g, :n]))), len(met)))
    lane_of = raw["lane_of"]
    n = np.array([per_lane[g][0] for g in lane_of], dtype=np.int64)
    f = {name: i for i, name in enumerate(ACC_FIELDS)}
    s1 = acc[:, [f["sum_abs_x"], f["sum_abs_y"], f["sum_abs_theta"]]]
    s2 = acc[:, [f["sum_sq_x"], f["sum_sq_y"], f["sum_sq_theta"]]]
    mean = s1 / n[:, None]
    std = np.sqrt(np.maximum(s2 - n[:, None] * mean * mean, 0.0) / np.maximum(n[:, None] - 1, 1))
    return {
        "mean_abs": mean,
        "std_abs": std,
        "max_abs": acc[:, [f["max_abs_x"], f["max_abs_y"], f["max_abs_theta"]]].copy(),
        "arrival_times": np.array([per_lane[g][1] for g in lane_of]),
        "delays_at_arrival": np.array([per_lane[g][2] for g in lane_of]),
        "lateness": np.array([per_lane[g][3] for g in lane_of]),
        "final_delay": np.array([per_lane[g][4] for g in lane_of]),
        "max_delay": np.array([per_lane[g][5] for g in lane_of]),
        "peak_speed": np.array([per_lane[g][6] for g in lane_of]),
        "effort": acc[:, f["sum_u2"]] - acc[:, f["last_u2"]],
        "obstacles_met": np.array([per_lane[g][7] for g in lane_of], dtype=np.int64),
        "samples": n,
    }


def _lane_delays(nominal: NominalPlan, time: Array, progress: Array) -> Array:
    d = delay(nominal.progress, time, progress)
    done = np.nonzero(progress >= nominal.path.length - 1e-9)[0]
    if done.size:  # the global mission is over: its delay is the arrival's, frozen
        d[done[0] :] = d[done[0]]
    return d


def simulate(scenario: Scenario, *, seed: int | None = None, policy: Policy | None = None) -> SimulationResult:
    """Simulate the scenario's global mission, with its obstacles and reconfiguration policy.

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Overrides ``scenario.seed``: the measurement noise and the random obstacles of the run.
    policy : {"catch-up", "deadline", "none"}, optional
        Overrides ``scenario.policy``.

    Returns
    -------
    SimulationResult
        Samples every Ts from the global mission's start. With ``scenario.horizon`` set, up to the
        horizon; otherwise until the reference has completed the global mission and the plan's end
        time has come (at most the plan's span plus every obstacle's duration plus a margin). Its
        ``scenario`` is the run's own: seed set and random obstacles drawn (simulating it again gives
        the same run).
    """
    policy = scenario.policy if policy is None else policy
    seed = scenario.seed if seed is None else int(seed)
    raw = _engine(scenario, [seed], policy, True, serial=True)
    return _result(scenario, seed, policy, raw, 0)


def _result(scenario: Scenario, seed: int, policy: str, raw: dict, r: int) -> SimulationResult:
    nominal: NominalPlan = raw["nominal"]
    g = int(raw["lane_of"][r])
    lane: _Lane = raw["lanes"][g]
    n = lane.n_end + 1
    time = raw["times"][:n]
    path = nominal.path
    progress = raw["ref_s"][g, :n].copy()
    state = raw["state"][r, :n]
    delays = _lane_delays(nominal, time, progress)
    robot_delays = _lane_delays(nominal, time, path.project(state[:, :2]))
    run_scenario = scenario.with_changes(seed=seed, obstacles=lane.monitor.obstacles, random_obstacles=None)
    return SimulationResult(
        scenario=run_scenario,
        plan=nominal,
        policy=policy,
        reference=Reference(path, lane.progress),
        time=time,
        progress=progress,
        reference_pose=raw["ref"][g, :n].copy(),
        reference_velocity=path.tangent(progress) * raw["ref_v"][g, :n, None],
        nominal_pose=path.pose(nominal.progress.sample(time)[0]),
        state=state.copy(),
        measurement=raw["meas"][r, :n].copy(),
        wheel_speeds=raw["wheels"][r, :n].copy(),
        saturation=raw["sat"][r, :n].copy(),
        estimate=raw["est"][r, :n].copy() if scenario.estimator.enabled else None,
        delay=delays,
        robot_delay=robot_delays,
        clearance=lane.monitor.clearance(time, state[:, :2]),
        events=tuple(
            Event(float(time[k]), kind, names, float(progress[k]), float(delays[k])) for k, kind, names in lane.events
        ),
    )
