"""The paper's Fig. 3 loop one sample at a time, for a robot that is not simulated: the live executor.

:class:`MissionExecutor` is built from a scenario (its robot, controller, missions, known obstacles
and policy). A live loop calls :meth:`MissionExecutor.step` once per sample time Ts with the robot's
measured pose; it returns the wheel speeds and body twist to hold over the sample, and exposes the
current reference, delay δ and plan::

    ex = MissionExecutor(load_scenario("paper"))
    while not ex.done:
        out = ex.step(read_pose())            # (x, y, θ) in m, m, rad
        send_wheel_speeds(out.wheel_speeds)   # rad/s, FL FR RL RR

Each step: look at the way ahead (the scenario's scripted blockages and discs, obstacles the caller
reports, a measurement fault, a robot that does not move) — stop the reference when it is blocked,
re-plan it with the policy when it is clear (:class:`Supervisor`, the same object the simulator's
lanes use) — then evaluate the reference at t and t + Ts from its knots and command through the
compiled controller step :func:`mecanum.kernel.loop.controller_step`, which the simulator's closed loop
runs too. So fed the simulator's measurements, the executor gives the simulator's commands (tested
to 1e-9).

A measurement that is not finite, or older than ``max_age``, gets a zero command and a flagged
step (``valid`` False, ``fault`` says why; ros2_control's convention) and stops the reference like
an obstacle named ``"measurement"``; when measurements are good again the policy re-plans.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.model.control import FeedbackLinearizingController
from mecanum.model.estimation import ekf_initial, process_noise
from mecanum.model.kinematics import body_twist, wrap_angle
from mecanum.model.missions import plan, plan_arrays, schedule_profile
from mecanum.model.profiles import PiecewiseProfile
from mecanum.model.sensors import ObstacleMonitor
from mecanum.reconfig.policies import Policy, delay, policy_problem
from mecanum.reconfig.supervisor import Lookout, Supervisor
from mecanum.scenario.spec import Scenario

__all__ = [
    "MEASUREMENT_FAULT",
    "STALL",
    "MissionExecutor",
    "ExecutorStep",
    "CoordinatedLookout",
    "FleetExecutor",
]

Array = NDArray[np.float64]

#: The name under which a bad or stale measurement blocks the way.
MEASUREMENT_FAULT = "measurement"
#: The name under which a robot that does not move blocks the way.
STALL = "stall"



@dataclass(frozen=True, slots=True)
class ExecutorStep:
    """What one :meth:`MissionExecutor.step` decided.

    Attributes
    ----------
    k : int
        Sample index; ``time`` = t0 + k Ts (s).
    time : float
    wheel_speeds : ndarray (4,)
        Wheel speeds to hold over the sample (rad/s, FL, FR, RL, RR); zero when not ``valid``.
    twist : ndarray (3,)
        The body twist they give, J u (m/s, m/s, rad/s).
    saturation : float
        Factor the wheel-speed limit applied (1: none; 0 when not ``valid``).
    reference : ndarray (3,)
        Reference pose at ``time`` (m, m, rad).
    progress, speed : float
        Reference progress (m) and path speed (m/s) at ``time``.
    delay : float
        δ at ``time`` (s): how far the reference is behind the schedule.
    pose_used : ndarray (3,)
        The pose the controller used: the measurement, or the filter's estimate (m, m, rad).
    blocked : tuple of str
        Obstacles blocking the way now (including ``"measurement"`` or ``"stall"``).
    replanned : bool
        Whether the reference changed at this step (a stop or a re-plan).
    valid : bool
        Whether the measurement was usable; ``fault`` says why not.
    fault : str
    done : bool
        Whether the reference has completed the global mission.
    """

    k: int
    time: float
    wheel_speeds: Array
    twist: Array
    saturation: float
    reference: Array
    progress: float
    speed: float
    delay: float
    pose_used: Array
    blocked: tuple[str, ...]
    replanned: bool
    valid: bool
    fault: str
    done: bool


class MissionExecutor:
    """The loop of Fig. 3 for one real robot, one sample per :meth:`step`.

    Parameters
    ----------
    scenario : Scenario
        Robot, controller, estimator, missions, policy; its scripted blockages and discs are obeyed
        (random obstacles are a simulation device and are not used).
    policy : {"catch-up", "deadline", "none"}, optional
        Overrides the scenario's.
    max_age : float, optional
        Oldest measurement (s, by ``stamp``) still used; default 3 Ts.
    stall_time : float, optional
        If given (s), a robot whose measured position stays within ``stall_distance`` (m) over this
        long while its reference is farther than that from it is treated as blocked (``"stall"``)
        until it has moved ``stall_distance``.
    stall_distance : float
        See ``stall_time`` (m).
    lookout : Lookout, optional
        Who decides the reference (default: a :class:`Supervisor` of the scenario's obstacles and
        policy); it must also say whether the reference is ``stopped`` and what blocks it
        (``active``). A fleet's robot takes a :class:`CoordinatedLookout`.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        policy: Policy | None = None,
        max_age: float | None = None,
        stall_time: float | None = None,
        stall_distance: float = 0.5,
        lookout: Lookout | None = None,
    ) -> None:
        policy = scenario.policy if policy is None else policy
        if (problem := policy_problem(policy)) is not None:
            raise ValueError(f"policy: {problem}, got {policy!r}")
        ts = float(scenario.controller.sample_time)
        for name, value in (("max_age", max_age), ("stall_time", stall_time)):
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a finite number > 0 (s), got {value!r}")
        if not (math.isfinite(stall_distance) and stall_distance > 0):
            raise ValueError(f"stall_distance: must be a finite number > 0 (m), got {stall_distance!r}")
        from mecanum.kernel.loop import FilterParams  # numba is loaded on first use, not on import

        self.scenario = scenario
        self.policy: Policy = policy
        self.nominal = plan(scenario.global_mission, scenario.limits, scenario.geometry)
        self.schedule = schedule_profile(self.nominal)
        self._pa = plan_arrays(self.nominal, ts, scenario.goal_tolerance)
        self._law = FeedbackLinearizingController(scenario.geometry, scenario.controller).law
        est = scenario.estimator
        if est.enabled:
            q_xy, q_t, walk2 = process_noise(est, scenario.geometry, ts)
            self._ekf = FilterParams(np.ascontiguousarray(scenario.sensor.matrix), q_xy, q_t, walk2)
        else:
            self._ekf = None
        start = self.nominal.path.pose(0.0)
        start[2] = wrap_angle(start[2])
        self._xh, self._P = ekf_initial(start, est)
        self.supervisor = lookout if lookout is not None else Supervisor(
            self.nominal, ObstacleMonitor(scenario.obstacles, scenario.sonar, self.nominal.path), policy, scenario.limits)
        self.ts, self.t0 = ts, float(scenario.global_mission.start_time)
        self.max_age = 3.0 * ts if max_age is None else float(max_age)
        self.stall_time, self.stall_distance = stall_time, float(stall_distance)
        self._history: deque[tuple[float, float, float]] = deque()
        self._stall_at: tuple[float, float] | None = None
        self.k = 0
        self._delay = 0.0
        self._done = False
        self._knots = self.supervisor.progress.knots

    @property
    def reference_profile(self) -> PiecewiseProfile:
        """The reference's current progress profile s(t) (m along the path)."""
        return self.supervisor.progress

    @property
    def events(self) -> list[tuple[float, str, tuple[str, ...]]]:
        """Events so far: (time in s, "blocked" | "clear", obstacle names)."""
        return [(self.t0 + self.ts * k, kind, names) for k, kind, names in self.supervisor.events]

    @property
    def delay(self) -> float:
        """δ at the last step (s)."""
        return self._delay

    @property
    def done(self) -> bool:
        """Whether the reference has completed the global mission and the plan's end time has come."""
        t = self.t0 + self.ts * self.k
        return self._done and t >= self.nominal.end_time and not self.supervisor.stopped

    def _reference(self, t: float) -> tuple[Array, float, float]:
        from mecanum.kernel.loop import path_pose, profile_at

        s, v, _, _ = profile_at(self._knots, 0, t, 0)
        x, y, th, _ = path_pose(self._pa, s, 0)
        return np.array([x, y, th]), s, v

    def _stalled(self, t: float, y: Array, ref: Array) -> bool:
        """Whether the robot does not move: it stayed within ``stall_distance`` of where it was
        ``stall_time`` ago while its reference is farther than that from it (a robot on its
        reference is never stalled, at a station or turning a corner); once stalled, until it has
        moved that far."""
        if self.stall_time is None:
            return False
        x, yy = float(y[0]), float(y[1])
        if self._stall_at is not None:
            if math.hypot(x - self._stall_at[0], yy - self._stall_at[1]) < self.stall_distance:
                return True
            self._stall_at = None
            self._history.clear()
        hist = self._history
        hist.append((t, x, yy))
        while len(hist) > 1 and hist[1][0] <= t - self.stall_time:
            hist.popleft()
        t_old, x_old, y_old = hist[0]
        if t - t_old < self.stall_time - 1e-9:
            return False
        still = math.hypot(x - x_old, yy - y_old) < self.stall_distance
        if still and math.hypot(float(ref[0]) - x, float(ref[1]) - yy) > self.stall_distance:
            self._stall_at = (x, yy)
            return True
        return False

    def step(
        self,
        measured_pose: ArrayLike,
        *,
        stamp: float | None = None,
        blocked: Sequence[str] = (),
        sonar_position: ArrayLike | None = None,
    ) -> ExecutorStep:
        """One sample: decide, then command (see the module notes).

        Parameters
        ----------
        measured_pose : array_like (3,)
            The robot's measured pose (x, y, θ) in m, m, rad.
        stamp : float, optional
            When it was measured (s); older than ``max_age`` before this sample's time → a fault.
        blocked : sequence of str
            Obstacles the caller's own sensors report blocking the way now.
        sonar_position : array_like (2,), optional
            Where the scenario's discs are seen from (m); default the measured position.
        """
        from mecanum.kernel.loop import controller_step

        k = self.k
        t = self.t0 + self.ts * k
        y = np.asarray(measured_pose, dtype=float).reshape(-1)
        fault = ""
        if y.shape != (3,):
            fault = f"measured_pose: need (x, y, θ), got {y.size} values"
        elif not np.all(np.isfinite(y)):
            fault = "measured_pose: not finite"
        elif stamp is not None and not (t - float(stamp) <= self.max_age):
            fault = f"measured_pose: stale ({t - float(stamp):.3g} s old, max_age {self.max_age:.3g} s)"
        reported = tuple(blocked) + ((MEASUREMENT_FAULT,) if fault else ())
        if not fault and self._stalled(t, y, self._reference(t)[0]):
            reported += (STALL,)
        probe = y[:2] if sonar_position is None and not fault else (
            np.asarray(sonar_position, dtype=float) if sonar_position is not None else self._xh[:2])
        changed = self.supervisor.look(k, t, probe, reported)
        if changed:
            self._knots = self.supervisor.progress.knots
        r0, s0, v0 = self._reference(t)
        r1, _, _ = self._reference(t + self.ts)
        if not self._done:
            self._delay = float(delay(self.schedule, t, s0))
            self._done = s0 >= self.nominal.path.length - 1e-9
        if fault:
            u = np.zeros(4)
            scale, used = 0.0, np.full(3, np.nan)
        else:
            res = controller_step(self._law, self._ekf, self._xh, self._P, y, r0, r1)
            u = np.array(res[:4])
            scale, used = float(res[4]), np.array(res[5:8])
        twist = body_twist(self.scenario.geometry, u)
        self.k = k + 1
        return ExecutorStep(
            k=k, time=t, wheel_speeds=u, twist=twist, saturation=scale, reference=r0, progress=float(s0),
            speed=float(v0), delay=self._delay, pose_used=used, blocked=tuple(sorted(self.supervisor.active)),
            replanned=changed, valid=not fault, fault=fault, done=self._done,
        )



class CoordinatedLookout:
    """A fleet robot's :class:`~mecanum.reconfig.supervisor.Lookout` in a live loop: its reference is
    the one the fleet's coordinator (:class:`~mecanum.fleet.coordinator.FleetCoordinator`, online)
    decides. At each look the obstacles the robot reports that began or ended are told to the
    coordinator (``blocked`` / ``cleared`` at that time), the coordinator decides everything up to
    now, and the robot takes its reference as it stands."""

    def __init__(self, coordinator, robot: str) -> None:  # type: ignore[no-untyped-def]
        self.coordinator = coordinator
        self.robot = robot
        self.progress: PiecewiseProfile = coordinator.reference(robot)
        self.transitions: tuple[int, ...] = ()  # looks at every sample
        self.stopped = False
        self.active: set[str] = set()
        self._reported: set[str] = set()

    @property
    def events(self) -> list:
        """The robot's events ``(k, "blocked" | "clear", names)`` as the coordinator decided them."""
        return self.coordinator.state(self.robot)[2]

    def look(self, k: int, t: float, probe: ArrayLike, reported: Sequence[str] = ()) -> bool:
        """Report what began or ended blocking the robot at time ``t`` (s), let the coordinator
        decide up to ``t``; whether the robot's reference changed."""
        now = set(reported)
        for name in sorted(now - self._reported):
            self.coordinator.blocked(self.robot, t, name)
        for name in sorted(self._reported - now):
            self.coordinator.cleared(self.robot, t, name)
        self._reported = now
        self.coordinator.advance(t)
        new = self.coordinator.reference(self.robot)
        changed = new is not self.progress
        self.progress = new
        stopped, active, _ = self.coordinator.state(self.robot)
        self.stopped, self.active = stopped, set(active)
        return changed


class FleetExecutor:
    """The live executor of a fleet: the fleet's coordinator online, and one :class:`MissionExecutor`
    per robot tracking the reference it decides (:class:`CoordinatedLookout`)::

        fx = FleetExecutor(load_fleet("fleet-handoff"))
        while not fx.done:
            for name, t in fx.due():                       # the robots whose next sample is the earliest
                out = fx.step(name, read_pose(name))       # (x, y, θ) in m, m, rad
                send_wheel_speeds(name, out.wheel_speeds)  # rad/s, FL FR RL RR

    Steps must come in time order across the robots (each robot's sample k at its own
    t0 + k Ts): the coordinator decides in time order. Fed each robot's measurements of a
    :func:`~mecanum.fleet.tracking.simulate_fleet` run, it commands what that run did (tested).

    Parameters
    ----------
    fleet : FleetScenario
    seed : int, optional
        Overrides the fleet's (robot i's scenario: :func:`~mecanum.fleet.scenario.robot_seed`).
    policy : {"none", "independent", "shared", "reorder"}, optional
        Overrides the fleet's.
    """

    def __init__(self, fleet, *, seed: int | None = None, policy: str | None = None) -> None:  # type: ignore[no-untyped-def]
        from mecanum.fleet.coordinator import FleetCoordinator

        seed = fleet.seed if seed is None else int(seed)
        policy = fleet.policy if policy is None else policy
        self.fleet = fleet
        self.coordinator = FleetCoordinator(fleet, seed, policy)  # type: ignore[arg-type]
        self.robots = {
            name: MissionExecutor(spec, policy=spec.policy, lookout=CoordinatedLookout(self.coordinator, name))
            for name, spec in zip(fleet.names, self.coordinator.specs)
        }
        #: Robots lost (no measurement any more), with the time (s) they were lost at.
        self.lost: dict[str, float] = {}
        #: Robots that rejoined after being lost, with the time (s) their "lost" blockage ended.
        self.rejoined: dict[str, float] = {}

    def lose(self, robot: str, t: float) -> None:
        """Robot ``robot`` is lost at time ``t`` (s; its process died, it went silent): its reference
        stops there (a blockage named ``"lost"``), so every gate that waits on it stays closed — the
        robots that depend on it stop at their next such gate, the others go on — and it is stepped
        no more."""
        if robot not in self.robots:
            raise ValueError(f"robot: no robot named {robot!r}")
        co = self.coordinator
        t = max(float(t), co.time_of(co.K_now))  # a robot still catching up after a rejoin: lost from now
        self.lost[robot] = t
        co.blocked(robot, t, "lost")
        co.advance(t)

    def rejoin(self, robot: str) -> float:
        """Lost robot ``robot`` is back (restarted, heard again) at the sample it was lost at: its
        "lost" blockage ends at the coordinator's time now (s, returned) — between the two it stood
        still, its reference stopped — and its policy re-plans it from there; it is stepped again
        (its samples from where it was lost on, until it has caught up with the others)."""
        if robot not in self.lost:
            raise ValueError(f"robot: {robot!r} is not lost")
        co = self.coordinator
        t = max(co.time_of(co.K_now), self.lost.pop(robot))
        co.cleared(robot, t, "lost")
        co.advance(t)
        self.rejoined[robot] = t
        return t

    def due(self) -> list[tuple[str, float]]:
        """The robots not done (nor lost) whose next sample is the earliest, with its time (s)."""
        left = [(ex.t0 + ex.ts * ex.k, name) for name, ex in self.robots.items() if not ex.done and name not in self.lost]
        if not left:
            return []
        t = min(t for t, _ in left)
        return [(name, tt) for tt, name in left if tt <= t + 1e-9]

    def held_by_lost(self) -> set[str]:
        """The robots (not done) held at a gate by a lost robot, directly or through robots held so."""
        held = set(self.lost)
        grew = True
        while grew:
            grew = False
            for name, ex in self.robots.items():
                if name not in held and not ex.done and held & set(self.coordinator.waiting_for(name)):
                    held.add(name)
                    grew = True
        return held - set(self.lost)

    @property
    def done(self) -> bool:
        """Whether every robot's executor is done (or its robot lost)."""
        return all(ex.done or name in self.lost for name, ex in self.robots.items())

    def step(self, robot: str, measured_pose: ArrayLike, **kw: object) -> ExecutorStep:
        """One sample of robot ``robot`` (:meth:`MissionExecutor.step`; ``blocked`` obstacles are
        reported to the coordinator)."""
        if robot not in self.robots:
            raise ValueError(f"robot: no robot named {robot!r}")
        return self.robots[robot].step(measured_pose, **kw)  # type: ignore[arg-type]
