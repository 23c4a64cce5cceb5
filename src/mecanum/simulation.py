"""Closed-loop simulation (the whole of Fig. 3): the simulator owns time.

Each sample k (t_k = t0 + k Ts): measure ``Y_k = X_k + e_k`` (``e_k ~ N(0, W)`` from the run's seeded
generator), compute the wheel speeds with the controller from ``Y_k`` and the reference at t_k and
t_{k+1}, hold them over the sample, and move the true state exactly (constant body twist, closed-form
SE(2) exponential). The tracking loop is written over a leading batch axis of runs so that batch
simulation shares it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .control import FeedbackLinearizingController
from .kinematics import body_jacobian, se2_exp_step, wrap_angle
from .metrics import (
    ObstacleDelay,
    TrackingStatistics,
    control_effort,
    obstacle_delays,
    tracking_errors,
    tracking_statistics,
)
from .missions import NominalPlan, plan
from .reconfig import POLICIES, Policy, delay, replan, stop
from .reference import Reference
from .scenario import Scenario
from .sensors import ObstacleMonitor

__all__ = ["Event", "SimulationResult", "simulate", "track"]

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
        """How late the global mission ended against its nominal end (s); at the horizon if unfinished."""
        last = self.arrival_times()[-1]
        end = self.plan.missions[-1].nominal_end
        return (last if last is not None else float(self.time[-1])) - end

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


def track(
    controller: FeedbackLinearizingController,
    reference_poses: Array,
    initial_state: Array,
    noise: Array,
) -> tuple[Array, Array, Array, Array, Array]:
    """Run the tracking loop for R runs at once over n samples.

    Parameters
    ----------
    controller : FeedbackLinearizingController
    reference_poses : ndarray, shape (n+1, 3) or (R, n+1, 3)
        Y_ref at t_0 … t_n (m, m, rad), shared by all runs or one row per run.
    initial_state : ndarray, shape (R, 3)
        X at t_0.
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
    runs, samples = noise.shape[0], noise.shape[1]
    ts = controller.params.sample_time
    jt = body_jacobian(controller.geometry).T
    ref = np.asarray(reference_poses, dtype=float)
    state = np.empty((runs, samples, 3))
    meas = np.empty((runs, samples, 3))
    wheels = np.empty((runs, samples, 4))
    sat = np.empty((runs, samples))
    x = np.array(initial_state, dtype=float)
    for k in range(samples):
        y = x + noise[:, k]
        cmd = controller.command(y, ref[..., k, :], ref[..., k + 1, :])
        state[:, k] = x
        meas[:, k] = y
        wheels[:, k] = cmd.wheel_speeds
        sat[:, k] = cmd.saturation
        x = se2_exp_step(x, cmd.wheel_speeds @ jt, ts)
    return state, meas, wheels, sat, x


def _index(t: float, t0: float, ts: float) -> int:
    """First sample index k with t0 + k Ts ≥ t."""
    return max(int(math.ceil((t - t0) / ts - 1e-9)), 0)


def simulate(scenario: Scenario, *, seed: int | None = None, policy: Policy | None = None) -> SimulationResult:
    """Simulate the scenario's global mission, with its obstacles and reconfiguration policy.

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Overrides ``scenario.seed`` for the measurement noise.
    policy : {"catch-up", "deadline", "none"}, optional
        Overrides ``scenario.policy``.

    Returns
    -------
    SimulationResult
        Samples every Ts from the global mission's start. With ``scenario.horizon`` set, up to the
        horizon; otherwise until the reference has completed the global mission and the plan's end
        time has come (at most the plan's span plus every obstacle's duration plus a margin).
    """
    policy = scenario.policy if policy is None else policy
    if policy not in POLICIES:
        raise ValueError(f"policy: must be one of {', '.join(POLICIES)}, got {policy!r}")
    nominal = plan(scenario.global_mission, scenario.limits)
    path, limits = nominal.path, scenario.limits
    monitor = ObstacleMonitor(scenario.obstacles, scenario.sonar, path)
    ts = scenario.controller.sample_time
    t0 = scenario.global_mission.start_time
    span = nominal.end_time - t0
    if scenario.horizon is not None:
        cap_time, open_ended = scenario.horizon, False
    else:
        blocked = sum(b.duration for b in monitor.blockages) + sum(c.disappear - c.appear for c in monitor.circles)
        cap_time, open_ended = span + blocked + max(60.0, 0.5 * span), True
    n_cap = max(_index(t0 + cap_time, t0, ts), 1)
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    noise = scenario.sensor.draw(rng, n_cap + 1)
    times = t0 + ts * np.arange(n_cap + 2)
    controller = FeedbackLinearizingController(scenario.geometry, scenario.controller)

    transitions = sorted({_index(t, t0, ts) for b in monitor.blockages for t in (b.start, b.end)})
    windows = [(_index(c.appear, t0, ts), _index(c.disappear, t0, ts)) for c in monitor.circles]

    progress = nominal.progress
    ref_s, ref_v, _ = progress.sample(times)
    ref_pose = path.pose(ref_s)

    def resample(k: int) -> None:
        ref_s[k:], ref_v[k:], _ = progress.sample(times[k:])
        ref_pose[k:] = path.pose(ref_s[k:])

    def last_index() -> int:
        if not open_ended:
            return n_cap
        if progress.p_end < path.length - 1e-9:
            return n_cap
        done = max(float(progress.time_at(path.length)[0]), nominal.end_time)
        return min(_index(done, t0, ts), n_cap)

    state = np.empty((n_cap + 1, 3))
    meas = np.empty((n_cap + 1, 3))
    wheels = np.empty((n_cap + 1, 4))
    sat = np.empty(n_cap + 1)
    x = ref_pose[:1].copy()
    x[:, 2] = wrap_angle(x[:, 2])
    events: list[tuple[int, str, tuple[str, ...]]] = []
    stopped = False
    active: set[str] = set()
    n_end = last_index()
    k = 0
    while k <= n_end:
        names = monitor.blocking(float(times[k]), x[0, :2], float(ref_s[k]))
        changed = False
        if names and not stopped:
            progress = stop(progress, float(times[k]), limits)
            stopped = changed = True
            events.append((k, "blocked", names))
        elif names and not set(names) <= active:  # another obstacle while already stopping
            events.append((k, "blocked", names))
        elif not names and stopped:
            progress = replan(policy, progress, float(times[k]), nominal, limits)
            stopped, changed = False, True
            events.append((k, "clear", names))
        active = set(names)
        if changed:
            resample(k)
            n_end = last_index()
        k_next = n_end + 1
        if any(lo <= k < hi for lo, hi in windows):
            k_next = k + 1
        else:
            k_next = min([k_next] + [lo for lo, _ in windows if lo > k] + [j for j in transitions if j > k])
        st, me, wh, sa, x = track(controller, ref_pose[k : k_next + 1], x, noise[None, k:k_next])
        state[k:k_next], meas[k:k_next], wheels[k:k_next], sat[k:k_next] = st[0], me[0], wh[0], sa[0]
        k = k_next

    n = n_end + 1
    time = times[:n]
    delays = delay(nominal.progress, time, ref_s[:n])
    robot_delays = delay(nominal.progress, time, path.project(state[:n, :2]))
    done = np.nonzero(ref_s[:n] >= path.length - 1e-9)[0]
    if done.size:  # the global mission is over: its delay is the arrival's, frozen
        delays[done[0] :] = delays[done[0]]
        robot_delays[done[0] :] = robot_delays[done[0]]
    return SimulationResult(
        scenario=scenario,
        plan=nominal,
        policy=policy,
        reference=Reference(path, progress),
        time=time,
        progress=ref_s[:n].copy(),
        reference_pose=ref_pose[:n].copy(),
        reference_velocity=path.tangent(ref_s[:n]) * ref_v[:n, None],
        nominal_pose=path.pose(nominal.progress.sample(time)[0]),
        state=state[:n],
        measurement=meas[:n],
        wheel_speeds=wheels[:n],
        saturation=sat[:n],
        delay=delays,
        robot_delay=robot_delays,
        clearance=monitor.clearance(time, state[:n, :2]),
        events=tuple(
            Event(float(time[k]), kind, names, float(ref_s[k]), float(delays[k])) for k, kind, names in events
        ),
    )
