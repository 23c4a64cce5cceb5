"""Missions and the nominal plan (the *missions* block of the paper's Fig. 3).

An elementary :class:`Mission` is a straight segment from a start point to a goal point (m) to be
travelled in a given duration (s), optionally turning the robot to a final heading (rad) on the way.
A :class:`GlobalMission` chains elementary missions end to start; its nominal schedule starts each
mission when the previous one is due to end. :func:`plan` turns a global mission and the motion
limits into a :class:`NominalPlan`: per mission t_min, fitted cruise speed and times, and one
progress profile s(t) along the whole :class:`GlobalPath`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum.model.kinematics import MecanumGeometry, max_path_speed, wrap_angle
from mecanum.model.profiles import MotionLimits, PiecewiseProfile, cruise_speed, plan_rest_to_rest, plan_t_min

__all__ = [
    "GOAL_TOLERANCE",
    "schedule_profile",
    "plan_arrays",
    "MissionError",
    "Mission",
    "GlobalMission",
    "GlobalPath",
    "PlannedMission",
    "NominalPlan",
    "plan",
]

#: Distance (m) from a goal within which the robot itself has arrived there (default).
GOAL_TOLERANCE = 0.05

Array = NDArray[np.float64]

#: Largest gap (m) tolerated between a mission's goal and the next mission's start.
_CHAIN_TOL = 1e-9


class MissionError(ValueError):
    """An invalid mission or global mission."""


def _finite_point(name: str, value: ArrayLike) -> tuple[float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise MissionError(f"{name}: must be two finite numbers (x, y) in m, got {value!r}")
    return float(arr[0]), float(arr[1])


@dataclass(frozen=True, slots=True)
class Mission:
    """A straight elementary mission.

    Parameters
    ----------
    start, goal : tuple of float
        End points (x, y) in m; distinct.
    duration : float
        Time allotted to the mission (s), > 0.
    final_heading : float or None
        Heading θ (rad) to reach at the goal, or ``None`` to keep the heading the robot has.
    name : str
        Label used in tables and figures.
    """

    start: tuple[float, float]
    goal: tuple[float, float]
    duration: float
    final_heading: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _finite_point("start", self.start))
        object.__setattr__(self, "goal", _finite_point("goal", self.goal))
        if isinstance(self.duration, (bool, np.bool_)) or not isinstance(self.duration, numbers.Real) or not (
            math.isfinite(self.duration) and self.duration > 0
        ):
            raise MissionError(f"duration: must be a finite number > 0 (s), got {self.duration!r}")
        object.__setattr__(self, "duration", float(self.duration))
        if self.final_heading is not None and (
            isinstance(self.final_heading, bool) or not math.isfinite(self.final_heading)
        ):
            raise MissionError(f"final_heading: must be finite, got {self.final_heading!r}")
        if self.distance <= 0:
            raise MissionError(f"goal: must differ from start {self.start}, got {self.goal}")

    @classmethod
    def along(
        cls,
        start: ArrayLike,
        direction: float,
        distance: float,
        duration: float,
        *,
        final_heading: float | None = None,
        name: str = "",
    ) -> Mission:
        """Mission of ``distance`` (m, > 0) from ``start`` (m) in ``direction`` φ (rad, from the x axis)."""
        if not (math.isfinite(distance) and distance > 0):
            raise MissionError(f"distance: must be a finite number > 0, got {distance!r}")
        if not math.isfinite(direction):
            raise MissionError(f"direction: must be finite, got {direction!r}")
        x0, y0 = _finite_point("start", start)
        goal = (x0 + distance * math.cos(direction), y0 + distance * math.sin(direction))
        return cls((x0, y0), goal, duration, final_heading, name)

    @property
    def distance(self) -> float:
        """Length of the segment (m)."""
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])

    @property
    def direction(self) -> float:
        """Direction of travel φ (rad) from the x axis (not the body heading)."""
        return math.atan2(self.goal[1] - self.start[1], self.goal[0] - self.start[0])


@dataclass(frozen=True, slots=True)
class GlobalMission:
    """Elementary missions done one after the other.

    Parameters
    ----------
    missions : tuple of Mission
        At least one; each starts where the previous one ends.
    initial_heading : float
        Heading θ (rad) at the start of the first mission.
    start_time : float
        Nominal start time of the first mission (s).
    """

    missions: tuple[Mission, ...]
    initial_heading: float = 0.0
    start_time: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "missions", tuple(self.missions))
        if not self.missions:
            raise MissionError("missions: at least one mission is needed")
        for i in range(1, len(self.missions)):
            gap = chain_problem(i, self.missions[i - 1].goal, self.missions[i].start)
            if gap:
                raise MissionError(gap)
        for name in ("initial_heading", "start_time"):
            if not math.isfinite(getattr(self, name)):
                raise MissionError(f"{name}: must be finite, got {getattr(self, name)!r}")

    @property
    def nominal_starts(self) -> Array:
        """Nominal start time of each mission (s): the previous mission's nominal end."""
        durations = np.array([m.duration for m in self.missions])
        return self.start_time + np.concatenate(([0.0], np.cumsum(durations)[:-1]))

    @property
    def nominal_ends(self) -> Array:
        """Nominal end time of each mission (s)."""
        return self.nominal_starts + np.array([m.duration for m in self.missions])

    @property
    def path(self) -> GlobalPath:
        """The geometric path of the whole global mission."""
        return GlobalPath.from_missions(self)


def chain_problem(i: int, previous_goal: tuple[float, float], start: tuple[float, float]) -> str:
    """The problem of mission ``i`` starting at ``start`` (m) after a mission that ends at
    ``previous_goal`` (m): "" when they are the same point (within 1e-9 m), the rule of
    :class:`GlobalMission`."""
    if math.hypot(start[0] - previous_goal[0], start[1] - previous_goal[1]) > _CHAIN_TOL:
        return f"missions[{i}].start: must equal missions[{i - 1}].goal {previous_goal}, got {start}"
    return ""


@dataclass(frozen=True, slots=True)
class GlobalPath:
    """The chain of straight segments of a global mission, parameterised by arc length s (m).

    The heading θ varies linearly with s inside a segment (from the heading at the segment start to
    its ``final_heading``, the shorter way round), so that a rotation is synchronised with the
    translation profile.

    Parameters
    ----------
    points : ndarray, shape (n + 1, 2)
        Segment end points (m).
    headings : ndarray, shape (n + 1,)
        Heading at each end point (rad, unwrapped: consecutive values differ by the rotation done).
    """

    points: Array
    headings: Array
    breaks: Array = field(init=False, repr=False, compare=False)
    _dirs: Array = field(init=False, repr=False, compare=False)
    _dtheta_ds: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        hd = np.asarray(self.headings, dtype=float)
        seg = np.diff(pts, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        if np.any(lengths <= 0):
            raise MissionError("points: consecutive path points must differ")
        pts.setflags(write=False)
        hd.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "headings", hd)
        breaks = np.concatenate(([0.0], np.cumsum(lengths)))
        breaks.setflags(write=False)
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "_dirs", seg / lengths[:, None])
        object.__setattr__(self, "_dtheta_ds", np.diff(hd) / lengths)

    @classmethod
    def from_missions(cls, global_mission: GlobalMission) -> GlobalPath:
        """Path through the missions' start and goal points, headings resolved in order."""
        ms = global_mission.missions
        points = [ms[0].start] + [m.goal for m in ms]
        headings = [global_mission.initial_heading]
        for m in ms:
            th = headings[-1]
            if m.final_heading is not None:
                th = th + float(wrap_angle(m.final_heading - th))
            headings.append(th)
        return cls(np.array(points, dtype=float), np.array(headings, dtype=float))

    @property
    def length(self) -> float:
        """Total arc length (m)."""
        return float(self.breaks[-1])

    def segment(self, s: ArrayLike) -> NDArray[np.intp]:
        """Index of the segment that holds progress ``s`` (m); a break point belongs to the next one."""
        k = np.searchsorted(self.breaks, np.asarray(s, dtype=float), side="right") - 1
        return np.clip(k, 0, self.breaks.size - 2)

    def pose(self, s: ArrayLike) -> Array:
        """Pose (x, y, θ) in (m, m, rad) at progress ``s`` (m), shape ``s.shape + (3,)``; θ unwrapped."""
        ss = np.asarray(s, dtype=float)
        k = self.segment(ss)
        ds = ss - self.breaks[k]
        out = np.empty(ss.shape + (3,))
        out[..., 0] = self.points[k, 0] + ds * self._dirs[k, 0]
        out[..., 1] = self.points[k, 1] + ds * self._dirs[k, 1]
        out[..., 2] = self.headings[k] + ds * self._dtheta_ds[k]
        return out

    def tangent(self, s: ArrayLike) -> Array:
        """d(pose)/ds at progress ``s`` (m): (cos φ, sin φ, dθ/ds) in (1, 1, rad/m), shape ``s.shape + (3,)``."""
        k = self.segment(s)
        out = np.empty(k.shape + (3,))
        out[..., :2] = self._dirs[k]
        out[..., 2] = self._dtheta_ds[k]
        return out

    def project(self, xy: ArrayLike) -> Array:
        """Progress s (m) of the point of the path nearest to each point ``xy`` (m), shape ``xy.shape[:-1]``."""
        q = np.asarray(xy, dtype=float)[..., None, :]  # (..., 1, 2)
        a = self.points[:-1]
        rel = q - a  # (..., n, 2)
        lengths = np.diff(self.breaks)
        along = np.clip(np.einsum("...ij,ij->...i", rel, self._dirs), 0.0, lengths)
        foot = a + along[..., None] * self._dirs
        dist2 = np.sum((q - foot) ** 2, axis=-1)
        k = np.argmin(dist2, axis=-1)
        return self.breaks[k] + np.take_along_axis(along, k[..., None], axis=-1)[..., 0]


@dataclass(frozen=True, slots=True)
class PlannedMission:
    """One mission of the nominal plan.

    Attributes
    ----------
    index : int
        Position in the global mission (0-based).
    mission : Mission
        The mission.
    t_min : float
        Shortest rest-to-rest time for its distance (s).
    cruise_speed : float
        Cruise (peak) speed of its planned profile (m/s).
    nominal_start, nominal_end : float
        Times of the schedule (s).
    planned_start, planned_end : float
        Times the plan actually starts and ends the mission (s): later than the schedule when an
        earlier mission, or this one, is shorter than its t_min.
    s_start, s_end : float
        Progress along the global path at its start and goal (m).
    limits : MotionLimits
        The limits this mission is planned and re-planned with: the robot's, with v_max lowered to
        what the wheel-speed limit allows for its direction and rotation.
    """

    index: int
    mission: Mission
    t_min: float
    cruise_speed: float
    nominal_start: float
    nominal_end: float
    planned_start: float
    planned_end: float
    s_start: float
    s_end: float
    limits: MotionLimits

    @property
    def feasible(self) -> bool:
        """Whether the mission's duration is at least its t_min."""
        return self.mission.duration >= self.t_min * (1 - 1e-12)

    @property
    def slack(self) -> float:
        """duration − t_min (s); negative for an infeasible mission."""
        return self.mission.duration - self.t_min

    @property
    def planned_delay(self) -> float:
        """How late the plan itself ends the mission (s): planned_end − nominal_end, ≥ 0."""
        return max(self.planned_end - self.nominal_end, 0.0)


@dataclass(frozen=True, slots=True)
class NominalPlan:
    """The nominal plan of a global mission.

    Attributes
    ----------
    global_mission : GlobalMission
    limits : MotionLimits
    path : GlobalPath
    missions : tuple of PlannedMission
    progress : PiecewiseProfile
        Planned progress s(t) along ``path`` (m), every mission rest to rest.
    """

    global_mission: GlobalMission
    limits: MotionLimits
    path: GlobalPath
    missions: tuple[PlannedMission, ...]
    progress: PiecewiseProfile

    @property
    def end_time(self) -> float:
        """Time the plan ends the global mission (s)."""
        return self.missions[-1].planned_end


def plan(
    global_mission: GlobalMission, limits: MotionLimits, geometry: MecanumGeometry | None = None
) -> NominalPlan:
    """Plan every mission with a trapezoid fitted to its duration.

    With a ``geometry`` that has a wheel-speed limit, each mission's v_max is the smaller of
    ``limits.v_max`` and :func:`~mecanum.model.kinematics.max_path_speed` for its direction and rotation,
    times the geometry's ``planning_headroom`` (the fraction of ω_max the plan may use).

    With ``limits.j_max`` the profiles are jerk-limited (Ruckig, fitted with ``minimum_duration``).
    A mission whose duration is below its t_min cannot be done on time: it is planned at t_min
    (by the paper's logic) and the excess becomes delay. A mission never starts before its nominal
    start time, nor before the previous mission has ended; one that starts late is fitted to end at
    its nominal end time when its t_min allows, so that a planned delay is made up as early as possible.
    """
    path = global_mission.path
    starts = global_mission.nominal_starts
    durations: list[float] = []
    accels: list[float] = []
    jerks: list[float] = []
    planned: list[PlannedMission] = []
    knots: list[tuple[int, int]] = []  # per mission, the knots of its start and end in the progress
    clock = global_mission.start_time
    for i, m in enumerate(global_mission.missions):
        lim = limits
        if geometry is not None:
            cap = geometry.planning_headroom * max_path_speed(  # linear in ω_max: headroom × the limit's speed
                geometry, m.direction, path.headings[i], path.headings[i + 1], m.distance
            )
            if cap < limits.v_max:
                lim = replace(limits, v_max=cap)
        tm = plan_t_min(m.distance, lim)
        start = max(starts[i], clock)
        run_time = max(starts[i] + m.duration - start, tm)  # a late start is made up if possible
        if start > clock:  # wait at the station for the schedule
            durations.append(start - clock)
            accels.append(0.0)
            jerks.append(0.0)
        first_knot = len(durations)
        prof = plan_rest_to_rest(m.distance, lim, run_time)
        vc = prof.peak_speed if lim.jerk_limited else cruise_speed(m.distance, run_time, lim)
        durations.extend(prof.durations)
        accels.extend(prof.accelerations)
        jerks.extend(prof.jerks or (0.0,) * len(prof.durations))
        clock = start + prof.duration
        planned.append(
            PlannedMission(
                index=i,
                mission=m,
                t_min=tm,
                cruise_speed=vc,
                nominal_start=float(starts[i]),
                nominal_end=float(starts[i] + m.duration),
                planned_start=float(start),
                planned_end=float(clock),
                s_start=float(path.breaks[i]),
                s_end=float(path.breaks[i + 1]),
                limits=lim,
            )
        )
        knots.append((first_knot, len(durations)))
    progress = PiecewiseProfile(
        global_mission.start_time, 0.0, 0.0, tuple(durations), tuple(accels), tuple(jerks) if limits.jerk_limited else None
    )
    # The progress's knot times at the missions' ends are the planned times (the profile sums its
    # phases from the global start, the schedule from each mission's start: at a clock of 1e7 s the
    # two round differently), so that the nominal at a mission's planned end is at its goal, at rest.
    # Likewise its positions and speeds there are the stations, at rest: summing the phases of a
    # jerk-limited profile ends within Ruckig's precision (~1e-8 of the distance) of its goal.
    kt, kp, kv = progress._kt, progress._kp, progress._kv
    for pm, (i0, i1) in zip(planned, knots):
        kt[i0], kt[i1] = pm.planned_start, pm.planned_end
        tol = 1e-7 * max(abs(pm.s_end), pm.mission.distance)
        for k, s_at in ((i0, pm.s_start), (i1, pm.s_end)):
            if abs(kp[k] - s_at) <= tol:
                kp[k], kv[k] = s_at, 0.0
        for k in range(i0 + 1, i1):  # no knot inside the mission passes its end (rounding)
            kt[k] = min(max(kt[k], kt[k - 1]), pm.planned_end)
    return NominalPlan(global_mission, limits, path, tuple(planned), progress)


def schedule_profile(nominal: NominalPlan) -> PiecewiseProfile:
    """The progress (m) the schedule asks for, against which δ(t) is measured: each mission's planned
    profile stretched in time onto its nominal window [nominal start, nominal end] (s).

    Where the plan keeps the schedule (every feasible mission started on time) this is the plan's own
    progress profile. A mission shorter than its t_min, or one that starts late and is fitted to end on
    time, is planned outside its window; stretched onto it, its lateness shows in δ: at its goal δ is
    the planned end − the nominal end (docs/assumptions.md, "δ is measured against the schedule").
    """
    missions = nominal.missions
    if all(pm.planned_start == pm.nominal_start and pm.planned_end == pm.nominal_end for pm in missions):
        return nominal.progress
    start = float(nominal.global_mission.start_time)
    durations: list[float] = []
    accels: list[float] = []
    jerks: list[float] = []
    clock = start
    for pm in missions:
        if pm.nominal_start > clock:  # the schedule waits at the station
            durations.append(pm.nominal_start - clock)
            accels.append(0.0)
            jerks.append(0.0)
        run = pm.planned_end - pm.planned_start
        prof = plan_rest_to_rest(pm.mission.distance, pm.limits, run)
        c = (pm.nominal_end - pm.nominal_start) / run  # time stretch: t' = c t, a' = a / c², j' = j / c³
        durations.extend(d * c for d in prof.durations)
        accels.extend(a / (c * c) for a in prof.accelerations)
        jerks.extend(j / (c * c * c) for j in (prof.jerks or (0.0,) * len(prof.durations)))
        clock = pm.nominal_end
    jerk_limited = nominal.progress.jerks is not None
    return PiecewiseProfile(start, 0.0, 0.0, tuple(durations), tuple(accels), tuple(jerks) if jerk_limited else None)


def plan_arrays(nominal: NominalPlan, sample_time: float, goal_tolerance: float = GOAL_TOLERANCE):
    """The path and nominal plan as the kernel's :class:`~mecanum.kernel.loop.PlanArrays`, sampled every
    ``sample_time`` (s) from the global mission's start; δ is measured against
    :func:`schedule_profile`; the robot has arrived at a goal within ``goal_tolerance`` (m) of it."""
    from mecanum.kernel.loop import PlanArrays  # numba is loaded on first use, not on import

    path, prog = nominal.path, schedule_profile(nominal)
    goals = np.array([m.goal for m in nominal.global_mission.missions], dtype=float).reshape(-1, 2)
    return PlanArrays(
        breaks=np.ascontiguousarray(path.breaks, dtype=float),
        px=np.ascontiguousarray(path.points[:, 0]),
        py=np.ascontiguousarray(path.points[:, 1]),
        ux=np.ascontiguousarray(path._dirs[:, 0]),
        uy=np.ascontiguousarray(path._dirs[:, 1]),
        h=np.ascontiguousarray(path.headings, dtype=float),
        dh=np.ascontiguousarray(path._dtheta_ds),
        s_end=np.array([pm.s_end for pm in nominal.missions]),
        gx=np.ascontiguousarray(goals[:, 0]),
        gy=np.ascontiguousarray(goals[:, 1]),
        goal_tol2=float(goal_tolerance) ** 2,
        nominal=prog.knots,
        rests=prog.rests_at_end,
        t0=float(nominal.global_mission.start_time),
        ts=float(sample_time),
    )
