"""The scenario: the frozen typed object the library runs, and the checks that guard it.

A scenario file (see ``docs/scenarios.md`` and the built-in ``scenarios/paper.toml``) is validated
with pydantic at the file boundary (:mod:`mecanum.scenario.schema`) and turned into a frozen
:class:`Scenario`; every problem found is reported at once in a
:class:`~mecanum.scenario.problems.ScenarioError`, one line per problem naming the field path.

The same checks guard a :class:`Scenario` built in Python: its ``__post_init__`` checks every value
against the agreed ranges (:data:`~mecanum.scenario.problems.RANGES`), the cross-section rules and the resource :class:`Budget`,
so ``with_changes`` and ``dataclasses.replace`` re-check too. Messages name the file's fields
(``robot.v_max`` for ``limits.v_max``, ``missions[0].goal`` for ``global_mission.missions[0].goal``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from mecanum.model.control import ControllerParams
from mecanum.model.estimation import EstimatorParams
from mecanum.model.kinematics import ActuationModel, MecanumGeometry
from mecanum.model.missions import GOAL_TOLERANCE, GlobalMission, Mission
from mecanum.model.profiles import MotionLimits
from mecanum.model.sensors import Blockage, CircleObstacle, Obstacle, PoseSensor, RandomBlockages, Sonar
from mecanum.reconfig.policies import Policy, policy_problem
from mecanum.scenario.problems import RANGES, TEXT_MAX, ScenarioError, _num, _point, _ranged, check_text, echo

__all__ = [
    "Scenario",
    "Budget",
    "RunEstimate",
    "estimate_run",
    "scenario_warnings",
]


@dataclass(frozen=True, slots=True)
class Budget:
    """Resources a run may take, checked before anything runs (a ``[budget]`` table in files).

    Attributes
    ----------
    max_samples : int
        Samples per run: the run's longest span (s) divided by the sample time (s).
    max_obstacles : int
        Obstacles per run: scripted ones plus a bound on the random ones (mean + 6 sigma).
    max_frames : int
        Frames of an animation (GIF); ``mecanum animate`` refuses more (its ``--max-frames`` overrides it).
    max_fleet_samples : int
        Samples of a fleet run, over all its robots (each robot's from its own start): a fleet holds
        every robot's run at once (≈ 100 bytes a sample; the default ≈ 2 GB).
    """

    max_samples: int = 2_000_000
    max_obstacles: int = 10_000
    max_frames: int = 3_000
    max_fleet_samples: int = 20_000_000


@dataclass(frozen=True, slots=True)
class Scenario:
    """Everything a simulation needs, frozen; checked on construction (raises :class:`ScenarioError`).

    Attributes
    ----------
    name, description : str
    geometry : MecanumGeometry
    limits : MotionLimits
        a_max, d_max (m/s²) and v_max (m/s) along the path.
    controller : ControllerParams
    sensor : PoseSensor
        Measurement noise W.
    global_mission : GlobalMission
    obstacles : tuple of Blockage or CircleObstacle
    sonar : Sonar
    seed : int
        Seed of the run's ``numpy.random.Generator``, in [0, 2**63 - 1].
    horizon : float or None
        Simulated time span (s) from the global mission's start; ``None``: until the global mission
        is completed and its nominal end time has come.
    description : str
    policy : {"catch-up", "deadline", "none"}
        Reconfiguration policy after an obstacle.
    random_obstacles : RandomBlockages or None
        Blockages drawn per run from its seed (Poisson arrivals per mission), added to ``obstacles``.
    estimator : EstimatorParams
        What the controller uses: the raw measurement (default) or a Kalman estimate.
    actuation : ActuationModel
        How the simulated wheels deviate from the commands (ideal by default).
    budget : Budget
        Resources a run may take (samples, obstacles, frames).
    on_time_basis : {"reference", "robot"}
        What "arrived" means for on time: the reference reaching the goal (default), or the robot
        itself within ``goal_tolerance`` of it.
    goal_tolerance : float
        Distance (m) from a goal within which the robot itself has arrived, in [1e-4, 10].
    """

    name: str
    geometry: MecanumGeometry
    limits: MotionLimits
    controller: ControllerParams
    sensor: PoseSensor
    global_mission: GlobalMission
    obstacles: tuple[Obstacle, ...] = ()
    sonar: Sonar = field(default_factory=Sonar)
    seed: int = 0
    horizon: float | None = None
    description: str = ""
    policy: Policy = "catch-up"
    random_obstacles: RandomBlockages | None = None
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    actuation: ActuationModel = field(default_factory=ActuationModel)
    budget: Budget = field(default_factory=Budget)
    on_time_basis: str = "reference"
    goal_tolerance: float = GOAL_TOLERANCE

    def __post_init__(self) -> None:
        problems = _scenario_problems(self)
        if problems:
            raise ScenarioError(problems)

    def with_changes(self, **changes: object) -> Scenario:
        """A copy with some fields replaced, like ``dataclasses.replace`` (which checks everything
        again): here only the replaced fields and the cross-section rules are checked, as the
        others were when this scenario was made. Raises :class:`ScenarioError`."""
        unknown = [k for k in changes if k not in _CHECKS]
        if unknown:
            raise TypeError(f"with_changes: unknown field(s) {', '.join(unknown)}")
        new = object.__new__(Scenario)
        for name in _CHECKS:
            object.__setattr__(new, name, changes[name] if name in changes else getattr(self, name))
        problems = _scenario_problems(new, [k for k, v in changes.items() if v is not getattr(self, k)])
        if problems:
            raise ScenarioError(problems)
        return new


# --- checks shared by files and Python-built scenarios -----------------------------------------


def _mission_problems(i: int, m: Mission) -> list[str]:
    """Range problems of the built mission ``i`` (its coordinates, length, duration, heading)."""
    p: list[str] = []
    where = f"missions[{i}]"
    check_text(p, f"{where}.name", m.name, TEXT_MAX["label"])
    _point(p, f"{where}.start", m.start)
    _point(p, f"{where}.goal", m.goal)
    _ranged(p, f"{where}.duration", "duration", m.duration)
    if m.final_heading is not None:
        _ranged(p, f"{where}.final_heading_rad", "angle_rad", m.final_heading)
    if not p:
        lo, hi = RANGES["distance"].lo, RANGES["distance"].hi
        if m.distance < lo:
            p.append(f"{where}.goal: must be at least {lo:g} m from its start {m.start}, got {m.distance:g} m")
        elif m.distance > hi:
            p.append(f"{where}.goal: must be at most {hi:g} m from its start {m.start}, got {m.distance:g} m")
    return p


def _obstacle_problems(i: int, o: object) -> list[str]:
    p: list[str] = []
    where = f"obstacles[{i}]"
    if isinstance(o, Blockage):
        _ranged(p, f"{where}.start", "blockage_start", o.start)
        _ranged(p, f"{where}.duration", "blockage_duration", o.duration)
    elif isinstance(o, CircleObstacle):
        _point(p, f"{where}.center", o.center)
        _ranged(p, f"{where}.radius", "radius", o.radius)
        _ranged(p, f"{where}.appear", "presence", o.appear)
        _ranged(p, f"{where}.disappear", "presence", o.disappear)
    else:
        return [f"{where}: must be a Blockage or a CircleObstacle, got {echo(o)}"]
    check_text(p, f"{where}.name", o.name, TEXT_MAX["label"])
    return p


def _check_name(sc: Scenario, p: list[str]) -> None:
    check_text(p, "name", sc.name, TEXT_MAX["name"])


def _check_description(sc: Scenario, p: list[str]) -> None:
    check_text(p, "description", sc.description, TEXT_MAX["description"], "\t\n")


def _check_seed(sc: Scenario, p: list[str]) -> None:
    _ranged(p, "seed", "seed", sc.seed)


def _check_horizon(sc: Scenario, p: list[str]) -> None:
    if sc.horizon is not None:
        _ranged(p, "horizon", "horizon", sc.horizon)


def _check_policy(sc: Scenario, p: list[str]) -> None:
    if (problem := policy_problem(sc.policy)) is not None:
        p.append(f"policy: {problem}, got {echo(sc.policy)}")


#: What "arrived" means for on time.
ON_TIME_BASES = ("reference", "robot")


def _check_on_time_basis(sc: Scenario, p: list[str]) -> None:
    if sc.on_time_basis not in ON_TIME_BASES:
        p.append(f"on_time: must be one of {', '.join(ON_TIME_BASES)}, got {echo(sc.on_time_basis)}")


def _check_goal_tolerance(sc: Scenario, p: list[str]) -> None:
    _ranged(p, "goal_tolerance", "goal_tolerance", sc.goal_tolerance)


def _check_geometry(sc: Scenario, p: list[str]) -> None:
    g = sc.geometry
    _ranged(p, "robot.wheel_radius", "length", g.wheel_radius)
    _ranged(p, "robot.lx", "length", g.lx)
    _ranged(p, "robot.ly", "length", g.ly)
    if g.max_wheel_speed is not None:
        _ranged(p, "robot.max_wheel_speed", "wheel_speed", g.max_wheel_speed)
    _ranged(p, "robot.planning_headroom", "headroom", g.planning_headroom)


def _check_limits(sc: Scenario, p: list[str]) -> None:
    lim = sc.limits
    _ranged(p, "robot.a_max", "acceleration", lim.a_max)
    _ranged(p, "robot.d_max", "acceleration", lim.d_max)
    _ranged(p, "robot.v_max", "speed", lim.v_max)
    if lim.j_max is not None:
        _ranged(p, "robot.j_max", "jerk", lim.j_max)


def _check_controller(sc: Scenario, p: list[str]) -> None:
    _ranged(p, "controller.sample_time", "sample_time", sc.controller.sample_time)
    for i, pole in enumerate(sc.controller.poles):
        _ranged(p, f"controller.poles[{i}]", "pole", pole)


def _check_sensor(sc: Scenario, p: list[str]) -> None:
    for i, row in enumerate(sc.sensor.covariance):
        for j, v in enumerate(row):
            _ranged(p, f"noise.covariance[{i}][{j}]", "covariance", v)


def _check_global_mission(sc: Scenario, p: list[str]) -> None:
    gm = sc.global_mission
    _ranged(p, "initial_heading_rad", "angle_rad", gm.initial_heading)
    for i, m in enumerate(gm.missions):
        p += _mission_problems(i, m)


def _check_obstacles(sc: Scenario, p: list[str]) -> None:
    if not isinstance(sc.obstacles, tuple):
        p.append(f"obstacles: must be a tuple, got {echo(sc.obstacles)}")
        return
    for i, o in enumerate(sc.obstacles):
        p += _obstacle_problems(i, o)


def _check_sonar(sc: Scenario, p: list[str]) -> None:
    _ranged(p, "sonar.range", "sonar_range", sc.sonar.range)
    _ranged(p, "sonar.safety_distance", "safety_distance", sc.sonar.safety_distance)


def _check_random_obstacles(sc: Scenario, p: list[str]) -> None:
    ro = sc.random_obstacles
    if ro is None:
        return
    if not isinstance(ro, RandomBlockages):
        p.append(f"random_obstacles: must be a RandomBlockages or None, got {echo(ro)}")
        return
    for i, r in enumerate(ro.rates):
        _ranged(p, f"random_obstacles.rates[{i}]", "rate", r)
    for key in ("mean", "low", "high"):
        _ranged(p, f"random_obstacles.{key}", "random_time", getattr(ro, key))
    _ranged(p, "random_obstacles.sigma", "sigma", ro.sigma)


def _check_estimator(sc: Scenario, p: list[str]) -> None:
    est = sc.estimator
    _ranged(p, "kalman.wheel_speed_std", "filter_wheel_std", est.wheel_speed_std)
    for key in ("slip_std", "slip_walk", "initial_position_std", "initial_heading_std"):
        _ranged(p, f"kalman.{key}", "std", getattr(est, key))


def _check_actuation(sc: Scenario, p: list[str]) -> None:
    _ranged(p, "actuation.wheel_speed_noise", "wheel_noise", sc.actuation.wheel_speed_noise)


def _check_budget(sc: Scenario, p: list[str]) -> None:
    for key in ("max_samples", "max_obstacles", "max_frames", "max_fleet_samples"):
        _ranged(p, f"budget.{key}", key, getattr(sc.budget, key))


#: Per attribute of :class:`Scenario`: the type it must have (or None) and its range checks.
_CHECKS: dict[str, tuple[type | None, Any]] = {
    "name": (None, _check_name),
    "geometry": (MecanumGeometry, _check_geometry),
    "limits": (MotionLimits, _check_limits),
    "controller": (ControllerParams, _check_controller),
    "sensor": (PoseSensor, _check_sensor),
    "global_mission": (GlobalMission, _check_global_mission),
    "obstacles": (None, _check_obstacles),
    "sonar": (Sonar, _check_sonar),
    "seed": (None, _check_seed),
    "horizon": (None, _check_horizon),
    "description": (None, _check_description),
    "policy": (None, _check_policy),
    "random_obstacles": (None, _check_random_obstacles),
    "estimator": (EstimatorParams, _check_estimator),
    "actuation": (ActuationModel, _check_actuation),
    "budget": (Budget, _check_budget),
    "on_time_basis": (None, _check_on_time_basis),
    "goal_tolerance": (None, _check_goal_tolerance),
}


#: The attributes the cross-section rules read.
_CROSS_FIELDS = frozenset(
    ("geometry", "limits", "controller", "sonar", "global_mission", "obstacles", "random_obstacles", "horizon", "budget")
)


def _scenario_problems(sc: Scenario, changed: Iterable[str] | None = None) -> list[str]:
    """Every problem of a built :class:`Scenario`, named by the file's fields (cheap: scalar checks).

    ``changed``: only these attributes' own checks (the others are known good), then the
    cross-section rules.
    """
    names = _CHECKS if changed is None else changed
    p: list[str] = []
    for name in names:
        kind = _CHECKS[name][0]
        if kind is not None and not isinstance(getattr(sc, name), kind):
            p.append(f"{name}: must be a {kind.__name__}, got {echo(getattr(sc, name))}")
    if p:
        return p
    for name in names:
        _CHECKS[name][1](sc, p)
    if p or (changed is not None and not _CROSS_FIELDS.intersection(names)):
        return p
    return _cross(
        _Parts(
            sc.geometry, sc.limits, sc.controller, sc.sonar, sc.global_mission, list(enumerate(sc.obstacles)),
            True, sc.random_obstacles, sc.horizon, sc.budget,
        )
    )


_UNKNOWN: Any = object()  # a piece of a document that did not validate


@dataclass(slots=True)
class _Parts:
    """The pieces the cross-section checks use; None (or _UNKNOWN where None is a value) when unknown."""

    geometry: MecanumGeometry | None
    limits: MotionLimits | None
    controller: ControllerParams | None
    sonar: Sonar | None
    global_mission: GlobalMission | None
    obstacles: list[tuple[int, Obstacle]]  # (index in the file, obstacle): the ones known
    complete: bool  # whether ``obstacles`` holds every obstacle
    random: Any  # RandomBlockages, None or _UNKNOWN
    horizon: Any  # float, None or _UNKNOWN
    budget: Budget | None


@dataclass(frozen=True, slots=True)
class RunEstimate:
    """An upper estimate of what one run takes, for the :class:`Budget`.

    Attributes
    ----------
    span : float
        Simulated time (s): the horizon, or the plan (each mission its duration, or its t_min
        when longer) plus the time obstacles may block the way (the blockages' durations, the
        circles' presence, the random ones' bound times their mean duration).
    samples : float
        ``span / sample_time``.
    obstacles : int
        Scripted obstacles plus a bound on the random ones (expected count + 6 sigma, Poisson).
    samples_driver, obstacles_driver : str
        The field that contributes most to each figure.
    """

    span: float
    samples: float
    obstacles: int
    samples_driver: str
    obstacles_driver: str


#: Sample time (s) the message compares against to tell a too-fine sample time from a too-long run.
_TYPICAL_TS = 0.01
#: Standard deviations above the mean of the random obstacle count the budget allows for.
_SIGMAS = 6.0


def _t_min(distance: float, limits: MotionLimits, geometry: MecanumGeometry) -> float:
    """Shortest time (s) of a rest-to-rest trapezoid over ``distance`` (m) (a lower bound with jerk)."""
    a, d, v = limits.a_max, limits.d_max, limits.v_max
    if geometry.max_wheel_speed is not None:  # the slowest direction (a diagonal) bounds the speed
        v = min(v, geometry.wheel_radius * geometry.max_wheel_speed / math.sqrt(2.0))
    if distance >= v * v / (2 * a) + v * v / (2 * d):
        return distance / v + v / (2 * a) + v / (2 * d)
    peak = math.sqrt(2 * a * d * distance / (a + d))
    return peak / a + peak / d


def _random_bound(random: RandomBlockages | None, gm: GlobalMission) -> tuple[float, int, float]:
    """(expected count, bound on the count, mean duration (s)) of a run's random obstacles."""
    if random is None or len(random.rates) != len(gm.missions):
        return 0.0, 0, 0.0
    lam = sum(r * m.duration for r, m in zip(random.rates, gm.missions))
    bound = math.ceil(lam + _SIGMAS * math.sqrt(lam)) if lam > 0 else 0
    mean = (random.low + random.high) / 2 if random.distribution == "uniform" else random.mean
    return lam, bound, mean


def _estimate(p: _Parts) -> RunEstimate:
    gm, limits, geometry, controller = p.global_mission, p.limits, p.geometry, p.controller
    assert gm is not None and limits is not None and geometry is not None and controller is not None
    lam, bound, mean = _random_bound(p.random, gm)
    if p.horizon is not None:
        span, parts = float(p.horizon), [("horizon", float(p.horizon))]
    else:
        parts = []
        for i, m in enumerate(gm.missions):
            t_min = _t_min(m.distance, limits, geometry)
            parts.append((f"missions[{i}].duration" if m.duration >= t_min else f"missions[{i}].goal", max(m.duration, t_min)))
        for i, o in p.obstacles:
            if isinstance(o, Blockage):
                parts.append((f"obstacles[{i}].duration", o.duration))
            else:
                parts.append((f"obstacles[{i}].disappear", o.disappear - o.appear))
        if bound:
            parts.append(("random_obstacles.mean", bound * mean))
        span = sum(t for _, t in parts)
    samples = span / controller.sample_time
    budget = p.budget or Budget()
    if span / _TYPICAL_TS <= budget.max_samples:
        samples_driver = "controller.sample_time"
    else:
        samples_driver = max(parts, key=lambda kv: kv[1])[0]
    scripted = len(p.obstacles)
    if bound > scripted and p.random is not None:
        rates = p.random.rates
        if len(set(rates)) == 1:
            obstacles_driver = "random_obstacles.rate"
        else:
            k = max(range(len(rates)), key=lambda j: rates[j] * gm.missions[j].duration)
            obstacles_driver = f"random_obstacles.rates[{k}]"
    else:
        obstacles_driver = "obstacles"
    return RunEstimate(span, samples, scripted + bound, samples_driver, obstacles_driver)


def estimate_run(scenario: Scenario) -> RunEstimate:
    """The figures the :class:`Budget` is checked against (see :class:`RunEstimate`)."""
    sc = scenario
    return _estimate(
        _Parts(
            sc.geometry, sc.limits, sc.controller, sc.sonar, sc.global_mission, list(enumerate(sc.obstacles)),
            True, sc.random_obstacles, sc.horizon, sc.budget,
        )
    )


def _raise_to(key: str, figure: float) -> str:
    need = math.ceil(figure)
    if need > RANGES[key].hi:
        return f"more than [budget] {key} can allow ({_num(RANGES[key].hi)}): shorten it"
    return f"to allow it: [budget] {key} = {need}"


def _cross(p: _Parts) -> list[str]:
    """The checks that span sections, each run when the pieces it needs are known."""
    out: list[str] = []
    limits, controller, sonar, gm = p.limits, p.controller, p.sonar, p.global_mission
    circles = [o for _, o in p.obstacles if isinstance(o, CircleObstacle)]
    if circles and limits is not None and controller is not None and sonar is not None:
        v, d = limits.v_max, limits.d_max  # within their ranges: v*v <= 1e6, no overflow
        needed = v * v / (2 * d) + sonar.safety_distance + v * controller.sample_time
        ramp = ""
        if limits.jerk_limited:  # braking needs d_max/j_max to build up: at most v_max d_max / j_max more
            assert limits.j_max is not None
            needed += v * d / limits.j_max
            ramp = " + v_max d_max / j_max"
        if sonar.range < needed:
            out.append(
                f"sonar.range: must be at least {needed:.3f} m with circle obstacles (stopping distance "
                f"v_max²/(2 d_max){ramp} + safety_distance + v_max Ts), got {sonar.range:g}"
            )
    horizon = p.horizon
    if horizon is not _UNKNOWN and horizon is not None and controller is not None and controller.sample_time > horizon:
        out.append(
            f"controller.sample_time: must not exceed horizon ({horizon:g} s), got {controller.sample_time:g}"
        )
    random = p.random
    if gm is not None and isinstance(random, RandomBlockages) and len(random.rates) != len(gm.missions):
        out.append(
            f"random_obstacles.rates: need one rate per mission ({len(gm.missions)}), got {len(random.rates)}"
        )
    if (
        gm is not None and limits is not None and controller is not None and p.geometry is not None
        and p.budget is not None and p.complete and horizon is not _UNKNOWN and random is not _UNKNOWN
    ):
        est = _estimate(p)
        b = p.budget
        if est.samples > b.max_samples:
            how = "the horizon" if horizon is not None else "the missions + the time obstacles may block"
            out.append(
                f"{est.samples_driver}: a run may take {est.samples:.4g} samples ({est.span:.4g} s, {how}, at "
                f"sample_time {controller.sample_time:g} s), over the budget of {b.max_samples} samples per run; "
                + _raise_to("max_samples", est.samples)
            )
        if est.obstacles > b.max_obstacles:
            out.append(
                f"{est.obstacles_driver}: a run may meet up to {est.obstacles} obstacles ({len(p.obstacles)} "
                f"scripted + the random ones' mean + {_SIGMAS:g} sigma), over the budget of {b.max_obstacles} "
                "obstacles per run; " + _raise_to("max_obstacles", est.obstacles)
            )
    return out


def _outside_run(p: _Parts) -> list[str]:
    """Scripted obstacles that start after the run (a file rule: a run's drawn random obstacles may
    fall after a horizon, and :func:`mecanum.sim.simulate.resolve` makes them explicit)."""
    gm, horizon = p.global_mission, p.horizon
    if gm is None or horizon is _UNKNOWN or (horizon is None and not p.complete):
        return []
    out = []
    end = gm.nominal_ends[-1] - gm.start_time
    blocked = sum(o.duration for _, o in p.obstacles if isinstance(o, Blockage))
    last = horizon if horizon is not None else end + blocked
    label = f"horizon {last:g} s" if horizon is not None else f"the run (nominal end {end:g} s + blockages)"
    for i, o in p.obstacles:
        first = o.start if isinstance(o, Blockage) else o.appear
        key = "start" if isinstance(o, Blockage) else "appear"
        if first >= gm.start_time + last:
            out.append(f"obstacles[{i}].{key}: {first:g} s is outside {label}")
    return out


#: A mission whose mean speed is below this fraction of v_max over more than
#: :data:`SLOW_MISSION_SPAN` s likely has its duration in another unit (ms for s).
SLOW_MISSION_FRACTION = 0.01
SLOW_MISSION_SPAN = 600.0


def infeasible_missions(scenario: Scenario) -> list[str]:
    """Each mission shorter than its t_min (s), one line naming its ``missions[j].duration``: the
    plan stretches it, so the robot is that much late (``plan`` marks it INFEASIBLE; ``validate``
    and ``plan`` with ``--strict`` refuse it)."""
    from mecanum.model.missions import plan

    return infeasible_lines(plan(scenario.global_mission, scenario.limits, scenario.geometry))


def infeasible_lines(nominal, who: str = "") -> list[str]:  # type: ignore[no-untyped-def]
    """:func:`infeasible_missions` of a nominal plan already made (``who``: the robot's name)."""
    return [f"missions[{j}].duration: {pm.mission.duration:g} s is below its t_min {pm.t_min:.3f} s: "
            f"{who or pm.mission.name or f'Mission {j + 1}'} will be {pm.t_min - pm.mission.duration:.3f} s late"
            for j, pm in enumerate(nominal.missions) if not pm.feasible]


def unit_warnings(scenario: Scenario) -> list[str]:
    """Values whose magnitude suggests another unit, one line each naming the field: a heading of
    more than a turn in rad (degrees meant?), a mission so long that its mean speed is below 1 % of
    v_max for over 10 minutes (milliseconds meant?)."""
    gm = scenario.global_mission
    out: list[str] = []
    if abs(gm.initial_heading) > 2.0 * math.pi + 1e-9:
        out.append(f"initial_heading: {gm.initial_heading:g} rad is more than a turn ({math.degrees(gm.initial_heading):g}°): "
                   "degrees meant? (initial_heading_deg)")
    for j, m in enumerate(gm.missions):
        if m.final_heading is not None and abs(m.final_heading) > 2.0 * math.pi + 1e-9:
            out.append(f"missions[{j}].final_heading: {m.final_heading:g} rad is more than a turn "
                       f"({math.degrees(m.final_heading):g}°): degrees meant? (final_heading_deg)")
        if m.distance > 0 and m.duration > SLOW_MISSION_SPAN and m.distance / m.duration < SLOW_MISSION_FRACTION * scenario.limits.v_max:
            out.append(f"missions[{j}].duration: {m.duration:g} s for {m.distance:g} m is a mean speed of "
                       f"{1e3 * m.distance / m.duration:.3g} mm/s ({scenario.limits.v_max:g} m/s allowed): milliseconds "
                       "meant? (durations are in s)")
    return out


def scenario_warnings(scenario: Scenario) -> list[str]:
    """Legal but suspicious settings, one line each naming the field.

    Missions shorter than their t_min (:func:`infeasible_missions`), values that look like another
    unit (:func:`unit_warnings`); a disc obstacle present when a mission starts and covering its
    start point (the robot, with its footprint radius √(lx² + ly²) m, overlaps it there at that
    nominal time, s), or covering a mission's goal while the mission may still be under way.
    """
    sc = scenario
    gm = sc.global_mission
    reach = sc.geometry.footprint_radius
    starts, ends = gm.nominal_starts, gm.nominal_ends
    out: list[str] = infeasible_missions(sc) + unit_warnings(sc)
    for i, o in enumerate(sc.obstacles):
        if not isinstance(o, CircleObstacle):
            continue
        for k, m in enumerate(gm.missions):
            t0 = float(starts[k])
            if o.appear <= t0 < o.disappear and math.dist(m.start, o.center) < o.radius + reach:
                out.append(f"obstacles[{i}]: disc covers the start of {m.name or f'Mission {k + 1}'} at t = {t0:g} s")
            if o.disappear > t0 and math.dist(m.goal, o.center) < o.radius + reach:
                out.append(
                    f"obstacles[{i}]: disc covers the goal of {m.name or f'Mission {k + 1}'} "
                    f"(present {o.appear:g}–{o.disappear:g} s, mission nominally {t0:g}–{float(ends[k]):g} s)"
                )
    return out


# --- file schema (pydantic) -------------------------------------------------------------------
#
# Types are strict (a bool or a string is never a number; an int is fine where a float is expected)
# and every number is checked against its agreed range where it is read, item by item, so the
# problems of one section do not hide each other. Each section then checks its own meaning in an
# "after" validator (by building the library object); checks that span sections run in _cross, on
# whatever sections are valid.


