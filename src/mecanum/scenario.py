"""Scenarios: the TOML file format, its validation, and the frozen typed objects the library uses.

A scenario file (see ``docs/scenarios.md`` and the built-in ``scenarios/paper.toml``) is validated
with pydantic at the file boundary and turned into a frozen :class:`Scenario`. Every problem found is
reported at once in a :class:`ScenarioError`, one line per problem naming the field path.

The same checks guard a :class:`Scenario` built in Python: its ``__post_init__`` checks every value
against the agreed ranges (:data:`RANGES`), the cross-section rules and the resource :class:`Budget`,
so ``with_changes`` and ``dataclasses.replace`` re-check too. Messages name the file's fields
(``robot.v_max`` for ``limits.v_max``, ``missions[0].goal`` for ``global_mission.missions[0].goal``).
"""

from __future__ import annotations

import difflib
import json
import math
import numbers
import re
import tomllib
import unicodedata
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from collections.abc import Iterable
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    model_validator,
)

from .control import ControllerParams
from .estimation import EstimatorParams
from .kinematics import ActuationModel, MecanumGeometry
from .missions import GlobalMission, Mission, MissionError
from .profiles import MotionLimits
from .reconfig import POLICIES, Policy
from .sensors import Blockage, CircleObstacle, Obstacle, PoseSensor, RandomBlockages, Sonar

__all__ = [
    "ScenarioError",
    "Scenario",
    "Budget",
    "Range",
    "RANGES",
    "RunEstimate",
    "SEED_MAX",
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "builtin_scenarios",
    "is_fleet_document",
    "read_document",
    "estimate_run",
    "load_scenario",
    "parse_scenario",
    "dump_scenario",
    "scenario_warnings",
    "seed_problems",
]

#: Largest seed (a non-negative signed 64-bit integer); a batch needs seed + runs - 1 <= SEED_MAX.
SEED_MAX = 2**63 - 1
#: Deepest nesting of arrays and tables a document may have (the schema needs 4).
MAX_DEPTH = 16
#: Largest scenario file (bytes) :func:`load_scenario` reads (10,000 obstacles take about 1.5 MB).
MAX_FILE_BYTES = 4 * 2**20
#: Characters of a user value an error message repeats at most.
ECHO_CHARS = 60


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; ``problems`` lists one message per offending field."""

    def __init__(self, problems: list[str], source: str = "") -> None:
        self.problems = list(problems)
        self.source = source
        head = f"{source}: " if source else ""
        super().__init__(head + "; ".join(self.problems))


def _echo(value: object) -> str:
    """A user value for an error message: numbers as ``%g``, others ``repr``, at most ~60 characters."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, numbers.Integral):
        text = str(int(value)) if abs(int(value)) < 10**ECHO_CHARS else f"an integer of {len(str(abs(int(value))))} digits"
        return text
    if isinstance(value, str):
        if len(value) > ECHO_CHARS:
            return repr(value[:ECHO_CHARS]) + f"… ({len(value)} characters)"
        return repr(value)
    if isinstance(value, (list, tuple, dict)) and len(value) > 8:
        return f"{'a table' if isinstance(value, dict) else 'an array'} of {len(value)} items"
    try:
        text = repr(value)
    except RecursionError:  # pragma: no cover - depth is checked before
        text = f"a nested {type(value).__name__}"
    return text if len(text) <= ECHO_CHARS else text[:ECHO_CHARS] + "…"


def _num(v: float | int) -> str:
    """A bound or figure in a message: integers exactly, floats ``%g``."""
    return str(v) if isinstance(v, int) else f"{v:g}"


@dataclass(frozen=True, slots=True)
class Range:
    """An agreed range of a field: ``[lo, hi]`` (``(lo, hi]`` when ``lo_open``) in ``unit``.

    ``integer`` ranges take integers only; the others take any real number (an int where a float is
    expected is fine; a bool never is).
    """

    lo: float | int
    hi: float | int
    unit: str = ""
    lo_open: bool = False
    integer: bool = False

    @property
    def text(self) -> str:
        """``[lo, hi] unit``."""
        return f"{'(' if self.lo_open else '['}{_num(self.lo)}, {_num(self.hi)}]" + (f" {self.unit}" if self.unit else "")

    def problem(self, value: object) -> str | None:
        """Why ``value`` is not in the range (a message without the field name), or None."""
        kind = type(value)
        if (kind is int or (kind is float and not self.integer)) and (
            (self.lo < value if self.lo_open else self.lo <= value) and value <= self.hi  # type: ignore[operator]
        ):
            return None  # the common case, fast (nan fails the comparisons)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"must be {'an integer' if self.integer else 'a number'}, got {_echo(value)}"
        if self.integer:
            if not isinstance(value, numbers.Integral):
                return f"must be an integer, got {_echo(value)}"
            v: float | int = int(value)
        else:
            try:
                v = float(value)
            except OverflowError:
                return f"must be a finite number, got {_echo(value)}"
            if not math.isfinite(v):
                return f"must be a finite number, got {_echo(value)}"
        if v < self.lo or (self.lo_open and v <= self.lo):
            op = ">" if self.lo_open else ">="
            return f"must be {op} {_num(self.lo)}, got {_echo(value)}: below the minimum of {self.text}"
        if v > self.hi:
            return f"must be <= {_num(self.hi)}, got {_echo(value)}: above the maximum of {self.text}"
        return None

    def check(self, value: Any) -> Any:
        """Pydantic validator: ``value`` unchanged, or ValueError with :meth:`problem`."""
        p = self.problem(value)
        if p is not None:
            raise ValueError(p)
        return value


_DEG = math.pi / 180.0
#: The agreed ranges, by kind of field (see the table in docs/scenarios.md).
RANGES: dict[str, Range] = {
    "length": Range(1e-3, 100.0, "m"),  # wheel_radius, lx, ly
    "acceleration": Range(1e-4, 1e3, "m/s²"),  # a_max, d_max
    "speed": Range(1e-4, 1e3, "m/s"),  # v_max
    "jerk": Range(1e-3, 1e5, "m/s³"),  # j_max
    "wheel_speed": Range(1e-3, 1e5, "rad/s"),  # max_wheel_speed
    "headroom": Range(0.05, 1.0),
    "goal_tolerance": Range(1e-4, 10.0, "m"),  # robot.planning_headroom: the fraction of max_wheel_speed the plan may use
    "coordinate": Range(-1e6, 1e6, "m"),  # start, goal, circle centres
    "distance": Range(1e-6, 1e6, "m"),  # a mission's length
    "duration": Range(1e-3, 1e7, "s"),  # a mission's duration
    "angle_deg": Range(-1e6, 1e6, "deg"),
    "angle_rad": Range(-1e6 * _DEG, 1e6 * _DEG, "rad"),
    "sample_time": Range(1e-4, 1.0, "s"),
    "pole": Range(-1e4, -1e-4, "rad/s"),
    "covariance": Range(-1e4, 1e4, "m², rad²"),
    "filter_wheel_std": Range(0.0, 1e3, "rad/s", lo_open=True),  # kalman.wheel_speed_std
    "std": Range(0.0, 1e3),  # the other kalman std fields, slip_walk (m, rad or 1)
    "wheel_noise": Range(0.0, 1e3, "rad/s"),  # actuation.wheel_speed_noise
    "horizon": Range(1e-3, 1e7, "s"),
    "blockage_start": Range(0.0, 1e7, "s"),
    "blockage_duration": Range(1e-6, 1e7, "s"),
    "radius": Range(1e-3, 1e4, "m"),
    "presence": Range(0.0, 1e7, "s"),  # a circle's appear and disappear
    "sonar_range": Range(1e-3, 1e4, "m"),
    "safety_distance": Range(0.0, 1e4, "m"),
    "fov_deg": Range(0.0, 360.0, "deg", lo_open=True),
    "fov_rad": Range(0.0, 2 * math.pi, "rad", lo_open=True),
    "rate": Range(0.0, 100.0, "1/s"),
    "random_time": Range(1e-6, 1e7, "s"),  # random_obstacles mean, low, high
    "sigma": Range(0.0, 10.0),
    "seed": Range(0, SEED_MAX, integer=True),
    "max_samples": Range(1, 10**10, "samples", integer=True),
    "max_obstacles": Range(0, 10**7, "obstacles", integer=True),
    "max_frames": Range(1, 10**6, "frames", integer=True),
}
#: Longest texts (characters).
TEXT_MAX = {"name": 200, "description": 2000, "label": 200}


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
    """

    max_samples: int = 2_000_000
    max_obstacles: int = 10_000
    max_frames: int = 3_000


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
    goal_tolerance: float = 0.05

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


def _ranged(p: list[str], path: str, kind: str, value: object) -> None:
    msg = RANGES[kind].problem(value)
    if msg is not None:
        p.append(f"{path}: {msg}")


def _control(text: str, allowed: str = "\t") -> str | None:
    """The first control or format character of ``text`` (escape sequences, carriage returns, a
    bidi override…: they would act on a terminal), as ``U+XXXX``, or None; ``allowed`` are fine."""
    for ch in text:
        if ch not in allowed and unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp"):
            return f"U+{ord(ch):04X}"
    return None


def _text(p: list[str], path: str, value: object, limit: int, allowed: str = "\t") -> None:
    if not isinstance(value, str):
        p.append(f"{path}: must be a string, got {_echo(value)}")
    elif len(value) > limit:
        p.append(f"{path}: must be at most {limit} characters long, got {len(value)} characters")
    elif (bad := _control(value, allowed)) is not None:
        p.append(f"{path}: must not hold control characters (line breaks, escape sequences), got {bad}")


def _point(p: list[str], path: str, value: object) -> None:
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        p.append(f"{path}: needs 2 values (x, y), got {_echo(value)}")
        return
    for j, v in enumerate(value):
        _ranged(p, f"{path}[{j}]", "coordinate", v)


def _mission_problems(i: int, m: Mission) -> list[str]:
    """Range problems of the built mission ``i`` (its coordinates, length, duration, heading)."""
    p: list[str] = []
    where = f"missions[{i}]"
    _text(p, f"{where}.name", m.name, TEXT_MAX["label"])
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
        return [f"{where}: must be a Blockage or a CircleObstacle, got {_echo(o)}"]
    _text(p, f"{where}.name", o.name, TEXT_MAX["label"])
    return p


def _check_name(sc: Scenario, p: list[str]) -> None:
    _text(p, "name", sc.name, TEXT_MAX["name"])


def _check_description(sc: Scenario, p: list[str]) -> None:
    _text(p, "description", sc.description, TEXT_MAX["description"], "\t\n")


def _check_seed(sc: Scenario, p: list[str]) -> None:
    _ranged(p, "seed", "seed", sc.seed)


def _check_horizon(sc: Scenario, p: list[str]) -> None:
    if sc.horizon is not None:
        _ranged(p, "horizon", "horizon", sc.horizon)


def _check_policy(sc: Scenario, p: list[str]) -> None:
    if sc.policy not in POLICIES:
        p.append(f"policy: must be one of {', '.join(POLICIES)}, got {_echo(sc.policy)}")


#: What "arrived" means for on time.
ON_TIME_BASES = ("reference", "robot")


def _check_on_time_basis(sc: Scenario, p: list[str]) -> None:
    if sc.on_time_basis not in ON_TIME_BASES:
        p.append(f"on_time: must be one of {', '.join(ON_TIME_BASES)}, got {_echo(sc.on_time_basis)}")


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
        p.append(f"obstacles: must be a tuple, got {_echo(sc.obstacles)}")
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
        p.append(f"random_obstacles: must be a RandomBlockages or None, got {_echo(ro)}")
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
    for key in ("max_samples", "max_obstacles", "max_frames"):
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
            p.append(f"{name}: must be a {kind.__name__}, got {_echo(getattr(sc, name))}")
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
    fall after a horizon, and :func:`mecanum.simulation.resolve` makes them explicit)."""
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


def seed_problems(seed: object, runs: object = 1, names: tuple[str, str] = ("seed", "runs")) -> list[str]:
    """Problems of a seed and a batch of ``runs`` seeds ``seed … seed + runs - 1`` (empty when fine).

    Seeds are integers in [0, :data:`SEED_MAX`] (2**63 - 1); ``names`` are the field (or option)
    names the messages use, e.g. ``("--seed", "--runs")``.
    """
    out: list[str] = []
    msg = RANGES["seed"].problem(seed)
    if msg is not None:
        out.append(f"{names[0]}: {msg}")
    if isinstance(runs, bool) or not isinstance(runs, numbers.Integral) or runs < 1:
        out.append(f"{names[1]}: must be an integer >= 1, got {_echo(runs)}")
    elif msg is None and int(seed) + int(runs) - 1 > SEED_MAX:  # type: ignore[call-overload]
        n = int(runs)  # type: ignore[call-overload]
        out.append(
            f"{names[0]}: with {names[1]} = {n} the last seed would be {int(seed) + n - 1}, over the largest "  # type: ignore[call-overload]
            f"seed 2**63 - 1 = {SEED_MAX}; use {names[0]} <= {SEED_MAX - n + 1}"
        )
    return out


def scenario_warnings(scenario: Scenario) -> list[str]:
    """Legal but suspicious settings, one line each naming the field.

    A disc obstacle present when a mission starts and covering its start point (the robot, with
    its footprint radius √(lx² + ly²) m, overlaps it there at that nominal time, s), or covering a
    mission's goal while the mission may still be under way.
    """
    sc = scenario
    gm = sc.global_mission
    reach = sc.geometry.footprint_radius
    starts, ends = gm.nominal_starts, gm.nominal_ends
    out: list[str] = []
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


def _ranged_type(kind: str) -> Any:
    return Annotated[float, Field(strict=True, allow_inf_nan=False), AfterValidator(RANGES[kind].check)]


def _count(n: int, what: str) -> Any:
    """Before validating the items: a list of exactly ``n`` (cheap on a huge list)."""

    def check(value: Any) -> Any:
        if isinstance(value, (list, tuple)) and len(value) != n:
            raise ValueError(f"needs {n} values ({what}), got {len(value) if len(value) < 10**6 else 'more than a million'}")
        return value

    return BeforeValidator(check)


def _pole(value: float, info: ValidationInfo) -> float:
    """A pole in its range, then stable for the section's sample time (when that is valid)."""
    RANGES["pole"].check(value)
    ts = info.data.get("sample_time")
    if ts is not None and abs(1.0 + value * ts) >= 1.0:
        raise ValueError(
            f"{value:g} rad/s is unstable with sample_time {ts:g} s "
            f"(|1 + p Ts| = {abs(1.0 + value * ts):.3g} >= 1; need p > {-2.0 / ts:g})"
        )
    return value


Length = _ranged_type("length")
Acceleration = _ranged_type("acceleration")
Speed = _ranged_type("speed")
Jerk = _ranged_type("jerk")
WheelSpeed = _ranged_type("wheel_speed")
Headroom = _ranged_type("headroom")
Coordinate = _ranged_type("coordinate")
Distance = _ranged_type("distance")
Duration = _ranged_type("duration")
AngleDeg = _ranged_type("angle_deg")
AngleRad = _ranged_type("angle_rad")
SampleTime = _ranged_type("sample_time")
CovEntry = _ranged_type("covariance")
Horizon = _ranged_type("horizon")
GoalTolerance = _ranged_type("goal_tolerance")
BlockStart = _ranged_type("blockage_start")
BlockDuration = _ranged_type("blockage_duration")
Radius = _ranged_type("radius")
Presence = _ranged_type("presence")
SonarRange = _ranged_type("sonar_range")
Safety = _ranged_type("safety_distance")
FovDeg = _ranged_type("fov_deg")
FovRad = _ranged_type("fov_rad")
Rate = _ranged_type("rate")
RandomTime = _ranged_type("random_time")
Sigma = _ranged_type("sigma")
FilterStd = _ranged_type("filter_wheel_std")
Std = _ranged_type("std")
WheelNoise = _ranged_type("wheel_noise")
Pole = Annotated[float, Field(strict=True, allow_inf_nan=False), AfterValidator(_pole)]
Point = Annotated[list[Coordinate], _count(2, "x, y")]
Poles = Annotated[list[Pole], _count(3, "x, y, θ")]
Covariance = Annotated[list[Annotated[list[CovEntry], _count(3, "a row of W")]], _count(3, "3 rows of W")]
Seed = Annotated[int, Field(strict=True), AfterValidator(RANGES["seed"].check)]
def _plain_text(allowed: str) -> AfterValidator:
    """Pydantic validator: a text without control characters (see :func:`_control`)."""

    def check(value: str) -> str:
        bad = _control(value, allowed)
        if bad is not None:
            raise ValueError(f"must not hold control characters (line breaks, escape sequences), got {bad}")
        return value

    return AfterValidator(check)


Label = Annotated[str, Field(strict=True, max_length=TEXT_MAX["label"]), _plain_text("\t")]


def _angle(doc: BaseModel, name: str, default: float | None) -> float | None:
    """An angle given as ``name_deg`` or ``name_rad`` (not both), in rad."""
    deg, rad = getattr(doc, f"{name}_deg"), getattr(doc, f"{name}_rad")
    if deg is not None and rad is not None:
        raise ValueError(f"{name}_deg: give {name}_deg or {name}_rad, not both")
    if rad is not None:
        return float(rad)
    if deg is not None:
        return math.radians(deg)
    return default


class _Model(BaseModel):
    # defer_build: the validators are built on the first parse, not when this module is imported
    # (``import mecanum.simulation`` needs the Scenario dataclass, not the file schema)
    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


class _Robot(_Model):
    wheel_radius: Length
    lx: Length
    ly: Length
    max_wheel_speed: WheelSpeed | None = None
    planning_headroom: Headroom = 1.0
    a_max: Acceleration
    d_max: Acceleration
    v_max: Speed
    j_max: Jerk | None = None

    def geometry(self) -> MecanumGeometry:
        return MecanumGeometry(self.wheel_radius, self.lx, self.ly, self.max_wheel_speed, self.planning_headroom)

    def limits(self, jerk_limited: bool = False) -> MotionLimits:
        return MotionLimits(self.a_max, self.d_max, self.v_max, self.j_max if jerk_limited else None)


class _Controller(_Model):
    sample_time: SampleTime = 0.01  # before poles: each pole's stability check reads it
    poles: Poles = [-2.5, -2.5, -2.5]
    discretization: Literal["exact", "paper"] = "exact"

    @model_validator(mode="after")
    def _check(self) -> _Controller:
        self.params()
        return self

    def params(self) -> ControllerParams:
        return ControllerParams(tuple(self.poles), self.sample_time, self.discretization)  # type: ignore[arg-type]


class _Noise(_Model):
    covariance: Covariance
    _sensor: PoseSensor | None = PrivateAttr(default=None)  # built once by the check (eigenvalues)

    @model_validator(mode="after")
    def _check(self) -> _Noise:
        self._sensor = PoseSensor(np.array(self.covariance, dtype=float))
        return self

    def sensor(self) -> PoseSensor:
        return self._sensor if self._sensor is not None else PoseSensor(np.array(self.covariance, dtype=float))


class _Mission(_Model):
    name: Label = ""
    start: Point | None = None
    goal: Point | None = None
    direction_deg: AngleDeg | None = None
    direction_rad: AngleRad | None = None
    distance: Distance | None = None
    duration: Duration
    final_heading_deg: AngleDeg | None = None
    final_heading_rad: AngleRad | None = None

    @model_validator(mode="after")
    def _check(self) -> _Mission:
        direction = _angle(self, "direction", None)
        _angle(self, "final_heading", None)
        if self.goal is not None:
            if direction is not None or self.distance is not None:
                raise ValueError("goal: give either goal or direction_deg and distance, not both")
            lo = RANGES["distance"].lo
            if self.start is not None and math.dist(self.goal, self.start) < lo:
                raise ValueError(
                    f"goal: must differ from start {tuple(self.start)} by at least {lo:g} m (zero-length mission)"
                )
        elif direction is None or self.distance is None:
            raise ValueError("goal: needs goal, or direction_deg (or direction_rad) and distance")
        return self

    def mission(self, start: tuple[float, float], index: int) -> Mission:
        heading = _angle(self, "final_heading", None)
        name = self.name or f"Mission {index + 1}"
        if self.goal is not None:
            return Mission(start, tuple(self.goal), self.duration, heading, name)  # type: ignore[arg-type]
        direction = _angle(self, "direction", None)
        assert direction is not None and self.distance is not None  # checked above
        return Mission.along(start, direction, self.distance, self.duration, final_heading=heading, name=name)


class _Blockage(_Model):
    kind: Literal["blockage"]
    name: Label = ""
    start: BlockStart
    duration: BlockDuration

    def obstacle(self, index: int) -> Blockage:
        return Blockage(self.start, self.duration, self.name or f"Obstacle {index + 1}")


class _Circle(_Model):
    kind: Literal["circle"]
    name: Label = ""
    center: Point
    radius: Radius
    appear: Presence = 0.0
    disappear: Presence

    @model_validator(mode="after")
    def _check(self) -> _Circle:
        self.obstacle(0)
        return self

    def obstacle(self, index: int) -> CircleObstacle:
        return CircleObstacle(
            tuple(self.center), self.radius, self.appear, self.disappear, self.name or f"Obstacle {index + 1}"  # type: ignore[arg-type]
        )


_ObstacleDoc = Annotated[_Blockage | _Circle, Field(discriminator="kind")]
_KINDS = ("blockage", "circle")


class _Sonar(_Model):
    range: SonarRange = 5.0
    field_of_view_deg: FovDeg | None = None
    field_of_view_rad: FovRad | None = None
    safety_distance: Safety = 0.5

    @model_validator(mode="after")
    def _check(self) -> _Sonar:
        self.sonar()
        return self

    def sonar(self) -> Sonar:
        fov = _angle(self, "field_of_view", math.radians(60.0))
        assert fov is not None
        return Sonar(self.range, fov, self.safety_distance)


class _Random(_Model):
    rate: Rate | None = None
    rates: list[Rate] | None = None
    distribution: Literal["exponential", "uniform", "lognormal", "fixed"] = "exponential"
    mean: RandomTime = 5.0
    low: RandomTime = 1.0
    high: RandomTime = 10.0
    sigma: Sigma = 0.5

    @model_validator(mode="after")
    def _check(self) -> _Random:
        if (self.rate is None) == (self.rates is None):
            raise ValueError("rate: give rate (every mission) or rates (one per mission), not both or neither")
        self.model(1 if self.rates is None else len(self.rates))
        return self

    def model(self, missions: int) -> RandomBlockages:
        rates = [self.rate] * missions if self.rates is None else self.rates
        return RandomBlockages(tuple(rates), self.distribution, self.mean, self.low, self.high, self.sigma)  # type: ignore[arg-type]


class _Kalman(_Model):
    wheel_speed_std: FilterStd = 0.05
    slip_std: Std = 0.0
    slip_walk: Std = 1e-6
    initial_position_std: Std = 0.001
    initial_heading_std: Std = 0.001


class _Actuation(_Model):
    wheel_speed_noise: WheelNoise = 0.0
    slip: Annotated[float, Field(strict=True, ge=0, lt=1, allow_inf_nan=False)] = 0.0


class _Budget(_Model):
    max_samples: Annotated[int, Field(strict=True), AfterValidator(RANGES["max_samples"].check)] = 2_000_000
    max_obstacles: Annotated[int, Field(strict=True), AfterValidator(RANGES["max_obstacles"].check)] = 10_000
    max_frames: Annotated[int, Field(strict=True), AfterValidator(RANGES["max_frames"].check)] = 3_000

    def budget(self) -> Budget:
        return Budget(self.max_samples, self.max_obstacles, self.max_frames)


class _Scenario(_Model):
    name: Annotated[str, Field(strict=True, max_length=TEXT_MAX["name"]), _plain_text("\t")] = "scenario"
    description: Annotated[str, Field(strict=True, max_length=TEXT_MAX["description"]), _plain_text("\t\n")] = ""
    seed: Seed = 0
    horizon: Horizon | None = None
    policy: Literal["catch-up", "deadline", "none"] = "catch-up"
    on_time: Literal["reference", "robot"] = "reference"
    goal_tolerance: GoalTolerance = 0.05
    profile: Literal["trapezoid", "jerk-limited"] = "trapezoid"
    initial_heading_deg: AngleDeg | None = None
    initial_heading_rad: AngleRad | None = None
    robot: _Robot
    controller: _Controller = Field(default_factory=_Controller)
    noise: _Noise
    sonar: _Sonar = Field(default_factory=_Sonar)
    missions: Annotated[list[_Mission], Field(min_length=1)]
    obstacles: list[_ObstacleDoc] = []
    random_obstacles: _Random | None = None
    estimator: Literal["none", "kalman"] = "none"
    kalman: _Kalman = Field(default_factory=_Kalman)
    actuation: _Actuation = Field(default_factory=_Actuation)
    budget: _Budget = Field(default_factory=_Budget)

    @model_validator(mode="after")
    def _check(self) -> _Scenario:
        _angle(self, "initial_heading", 0.0)
        return self


#: The keys each table of a scenario file accepts, for "did you mean" suggestions.
_KEYS: dict[str, tuple[str, ...]] = {
    "": tuple(_Scenario.model_fields),
    "robot": tuple(_Robot.model_fields),
    "controller": tuple(_Controller.model_fields),
    "noise": tuple(_Noise.model_fields),
    "sonar": tuple(_Sonar.model_fields),
    "missions": tuple(_Mission.model_fields),
    "blockage": tuple(_Blockage.model_fields),
    "circle": tuple(_Circle.model_fields),
    "random_obstacles": tuple(_Random.model_fields),
    "kalman": tuple(_Kalman.model_fields),
    "actuation": tuple(_Actuation.model_fields),
    "budget": tuple(_Budget.model_fields),
}


def _key(part: object) -> str:
    """A key of the user's document in a field path: bare when TOML allows it, else quoted (verbatim)."""
    text = str(part)
    if len(text) > ECHO_CHARS:
        text = text[:ECHO_CHARS] + f"… ({len(str(part))} characters)"
    return text if _BARE.fullmatch(text) else f'"{text}"'


_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _loc(loc: tuple[object, ...]) -> str:
    out = ""
    for i, part in enumerate(loc):
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in _KINDS and i > 0 and isinstance(loc[i - 1], int):  # discriminator tags pydantic adds
            continue
        else:
            out += ("." if out else "") + _key(part)
    return out


def _suggest(loc: tuple[object, ...]) -> str:
    """``, did you mean 'x'?`` for an unknown key, when a known key of that table is close; a hint
    when a top-level key landed in a table (in TOML a key after ``[table]`` belongs to that table)."""
    key = str(loc[-1])
    if len(key) > ECHO_CHARS:
        return ""
    parents = [p for p in loc[:-1] if isinstance(p, str)]
    table = parents[-1] if parents else ""
    if table == "obstacles":
        table = "blockage"
    candidates = _KEYS.get(table, ())
    if table and key in _KEYS[""]:
        return (
            f", but '{key}' is a top-level key: in TOML every key after a [table] header belongs to that "
            "table, so put top-level keys before the first [table]"
        )
    close = difflib.get_close_matches(key, candidates, n=1, cutoff=0.6)
    return f", did you mean '{close[0]}'?" if close else ""


def _join(path: str, text: str) -> str:
    """``path.field: msg`` when ``text`` starts with a field name, else ``path: text``."""
    head = text.split(" ", 1)[0]
    if head.endswith(":") and head[:-1].replace("_", "").replace(".", "").replace("θ", "").isalnum():
        return f"{path}.{text}" if path else text
    return f"{path}: {text}" if path else text


#: Plain wording for the commonest pydantic errors.
_MESSAGES = {
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
    "less_than_equal": "must be <= {le}",
    "finite_number": "must be a finite number",
    "float_parsing": "must be a number",
    "float_type": "must be a number",
    "int_parsing": "must be an integer",
    "int_type": "must be an integer",
    "int_from_float": "must be an integer",
    "string_type": "must be a string",
    "string_too_long": "must be at most {max_length} characters long",
    "bool_type": "must be true or false",
    "tuple_type": "must be an array",
    "list_type": "must be an array",
    "too_short": "must have at least {min_length} item(s)",
    "too_long": "must have at most {max_length} item(s)",
    "literal_error": "must be one of {expected}",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "dict_type": "must be a table",
}


def _numeric(text: str) -> bool:
    """Whether ``text`` is a finite number written as a string (then the hint "without quotes"
    helps; "inf" or "nan" would be refused unquoted too)."""
    try:
        value = float(text[:ECHO_CHARS])
    except ValueError:
        return False
    return len(text) <= ECHO_CHARS and math.isfinite(value)


def _pydantic_problems(err: ValidationError) -> list[str]:
    problems = []
    for e in err.errors():
        loc = tuple(e["loc"])
        path = _loc(loc)
        given = e.get("input")
        if e["type"] == "value_error":
            problems.append(_join(path, str(e["ctx"]["error"])))
            continue
        if e["type"] in ("union_tag_invalid", "union_tag_not_found"):
            kinds = ", ".join(repr(k) for k in _KINDS)
            if e["type"] == "union_tag_invalid" and isinstance(given, dict):
                problems.append(f"{path}.kind: must be one of {kinds}, got {_echo(given.get('kind'))}")
            else:
                problems.append(f"{path}.kind: required key is missing (one of {kinds})")
            continue
        ctx = {k: (f"{v:g}" if isinstance(v, (int, float)) else v) for k, v in e.get("ctx", {}).items()}
        got = f", got {_echo(given)}" if "input" in e else ""
        if e["type"] == "extra_forbidden":
            msg = "unknown key" + _suggest(loc)
        elif e["type"] == "missing":
            msg = "required key is missing"
        elif e["type"] == "float_type" and isinstance(given, int) and not isinstance(given, bool):
            msg = f"must be a finite number, got {_echo(given)}"
        elif e["type"] in ("float_type", "int_type") and isinstance(given, str) and _numeric(given):
            msg = _MESSAGES[e["type"]] + f", got {_echo(given)} (a string: write the number without quotes)"
        elif e["type"] == "string_too_long":
            msg = _MESSAGES["string_too_long"].format(**ctx) + f", got {len(given)} characters"
        elif e["type"] in _MESSAGES:
            msg = _MESSAGES[e["type"]].format(**ctx) + got
        else:
            msg = e["msg"] + got
        problems.append(f"{path or '(document)'}: {msg}")
    return problems


def _shape_problems(document: object) -> list[str]:
    """Before the schema: a table, nested at most :data:`MAX_DEPTH` deep (walked without recursion)."""
    if not isinstance(document, dict):
        return [f"(document): must be a table, got {_echo(document)}"]
    stack: list[tuple[object, int, tuple[object, ...]]] = [(document, 0, ())]
    while stack:
        node, depth, loc = stack.pop()
        if depth > MAX_DEPTH:
            return [
                f"{_loc(loc[:MAX_DEPTH + 1]) or '(document)'}: nested more than {MAX_DEPTH} levels deep "
                "(arrays or tables); a scenario needs at most 4"
            ]
        if isinstance(node, dict):
            stack.extend((v, depth + 1, loc + (k,)) for k, v in node.items() if isinstance(v, (dict, list)))
        elif isinstance(node, list):
            stack.extend((v, depth + 1, loc + (i,)) for i, v in enumerate(node) if isinstance(v, (dict, list)))
    return []


def _document_budget(document: dict[str, object]) -> Budget:
    raw = document.get("budget")
    try:
        return _Budget.model_validate(raw).budget() if isinstance(raw, dict) else Budget()
    except ValidationError:
        return Budget()


def _assemble(
    robot: _Robot | None,
    profile: str | None,
    controller: _Controller | None,
    sonar: _Sonar | None,
    missions: list[_Mission] | None,
    heading: float | None,
    obstacles: list[tuple[int, _Blockage | _Circle]],
    complete: bool,
    random: Any,
    horizon: Any,
    budget: _Budget | None,
) -> tuple[_Parts, list[str]]:
    """The library objects of the valid sections, and the problems found building them."""
    problems: list[str] = []
    limits = None
    if robot is not None and profile is not None:
        if profile == "jerk-limited" and robot.j_max is None:
            problems.append("robot.j_max: required with profile = 'jerk-limited' (m/s³)")
        else:
            limits = robot.limits(profile == "jerk-limited")
    global_mission = None
    if missions is not None:
        built: list[Mission] = []
        cursor: tuple[float, float] | None = None
        for i, m in enumerate(missions):
            where = f"missions[{i}]"
            start = tuple(m.start) if m.start is not None else cursor
            if start is None:
                problems.append(f"{where}.start: required for the first mission")
                break
            try:
                mission = m.mission(start, i)  # type: ignore[arg-type]
            except ValueError as exc:
                problems.append(_join(where, str(exc)))
                break
            found = _mission_problems(i, mission)
            if found:
                problems += found
                break
            built.append(mission)
            cursor = mission.goal
        if len(built) == len(missions) and heading is not None:
            try:
                global_mission = GlobalMission(tuple(built), heading)
            except MissionError as exc:
                problems.append(str(exc))
    if isinstance(random, _Random):
        n = len(missions) if missions is not None else 1
        random = random.model(n if random.rates is None else len(random.rates))
    parts = _Parts(
        robot.geometry() if robot is not None else None,
        limits,
        controller.params() if controller is not None else None,
        sonar.sonar() if sonar is not None else None,
        global_mission,
        [(i, o.obstacle(i)) for i, o in obstacles],
        complete,
        random,
        horizon,
        budget.budget() if budget is not None else None,
    )
    return parts, problems


def _build(doc: _Scenario) -> Scenario:
    """Cross-section checks and the frozen :class:`Scenario` (sections are valid on their own)."""
    parts, problems = _assemble(
        doc.robot, doc.profile, doc.controller, doc.sonar, doc.missions, _angle(doc, "initial_heading", 0.0),
        list(enumerate(doc.obstacles)), True, doc.random_obstacles, doc.horizon, doc.budget,
    )
    problems += _outside_run(parts)
    problems += _cross(parts)
    if problems:
        raise ScenarioError(problems)
    assert parts.global_mission is not None and parts.limits is not None
    # Every field was checked against its range above, with the same Range objects; the
    # cross-section rules too: build it without checking again (the file boundary stays cheap).
    return _unchecked(
        name=doc.name,
        description=doc.description,
        geometry=parts.geometry,
        limits=parts.limits,
        controller=parts.controller,
        sensor=doc.noise.sensor(),
        global_mission=parts.global_mission,
        obstacles=tuple(o for _, o in parts.obstacles),
        sonar=parts.sonar,
        seed=doc.seed,
        horizon=doc.horizon,
        policy=doc.policy,
        random_obstacles=parts.random,
        estimator=EstimatorParams(
            doc.estimator,
            doc.kalman.wheel_speed_std,
            doc.kalman.slip_std,
            doc.kalman.slip_walk,
            doc.kalman.initial_position_std,
            doc.kalman.initial_heading_std,
        ),
        actuation=ActuationModel(doc.actuation.wheel_speed_noise, doc.actuation.slip),
        budget=doc.budget.budget(),
        on_time_basis=doc.on_time,
        goal_tolerance=doc.goal_tolerance,
    )


def _unchecked(**values: Any) -> Scenario:
    """A :class:`Scenario` of values already checked (every field given)."""
    sc = object.__new__(Scenario)
    for name in _CHECKS:
        object.__setattr__(sc, name, values[name])
    return sc


def _partial(document: dict[str, Any], err: ValidationError) -> list[str]:
    """The cross-section problems among the sections that are valid on their own (so a document
    with problems in several places reports all of them in one round)."""
    locs = [tuple(e["loc"]) for e in err.errors()]
    if any(not loc for loc in locs):  # a document-level problem: nothing more to say
        return []
    failed = {loc[0] for loc in locs}
    bad_obstacles = {loc[1] for loc in locs if loc[0] == "obstacles" and len(loc) > 1}

    def section(key: str, model: type[_Model], default: object = None) -> Any:
        if key in failed:
            return None
        raw = document.get(key, default)
        return None if raw is None else model.model_validate(raw)

    try:
        robot = section("robot", _Robot)
        controller = section("controller", _Controller, {})
        sonar = section("sonar", _Sonar, {})
        budget = section("budget", _Budget, {})
        profile = None if "profile" in failed else document.get("profile", "trapezoid")
        missions = None if "missions" in failed else [_Mission.model_validate(m) for m in document["missions"]]
        heading: float | None = None
        if not ({"initial_heading_deg", "initial_heading_rad"} & failed):
            deg, rad = document.get("initial_heading_deg"), document.get("initial_heading_rad")
            if deg is None or rad is None:
                heading = float(rad) if rad is not None else math.radians(deg) if deg is not None else 0.0
        raw_obstacles = document.get("obstacles", [])
        obstacles: list[tuple[int, _Blockage | _Circle]] = []
        complete = "obstacles" not in failed
        if isinstance(raw_obstacles, list) and not any(loc == ("obstacles",) for loc in locs):
            adapter: TypeAdapter[Any] = TypeAdapter(_ObstacleDoc)
            obstacles = [(i, adapter.validate_python(o)) for i, o in enumerate(raw_obstacles) if i not in bad_obstacles]
        random = _UNKNOWN if "random_obstacles" in failed else section("random_obstacles", _Random)
        horizon = _UNKNOWN if "horizon" in failed else document.get("horizon")
        parts, problems = _assemble(
            robot, profile, controller, sonar, missions, heading, obstacles, complete, random, horizon, budget
        )
    except (ValidationError, ScenarioError, ValueError, KeyError, TypeError):  # pragma: no cover - defensive
        return []
    return problems + _outside_run(parts) + _cross(parts)


def parse_scenario(document: dict[str, object], source: str = "") -> Scenario:
    """Validate a scenario document (the parsed TOML, as a dict) and build the :class:`Scenario`.

    Raises :class:`ScenarioError` listing every problem, one line each starting with the field path.
    """
    problems = _shape_problems(document)
    if problems:
        raise ScenarioError(problems, source)
    assert isinstance(document, dict)
    if is_fleet_document(document):
        raise ScenarioError(
            ["(document): a fleet scenario ([[robots]] or [fleet]), not a single-robot one: load it with "
             "mecanum.fleet_scenario.load_fleet (or load_any)"],
            source,
        )
    raw = document.get("obstacles")
    if isinstance(raw, list) and len(raw) > Budget().max_obstacles:  # refused before validating each
        limit = _document_budget(document).max_obstacles
        if len(raw) > limit:
            problems.append(
                f"obstacles: {len(raw)} obstacles, over the budget of {limit} obstacles per run; "
                + _raise_to("max_obstacles", len(raw))
            )
            document = {**document, "obstacles": []}
    try:
        doc = _Scenario.model_validate(document)
    except ValidationError as err:
        problems += _pydantic_problems(err)
        problems += [p for p in _partial(document, err) if p not in problems]
        raise ScenarioError(problems, source) from None
    try:
        sc = _build(doc)
    except ScenarioError as err:
        raise ScenarioError(problems + err.problems, source) from None
    if problems:
        raise ScenarioError(problems, source)
    return sc


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _table(header: str, items: dict[str, object]) -> list[str]:
    lines = [header] if header else []
    lines += [f"{k} = {_toml_value(v)}" for k, v in items.items() if v is not None]
    return lines + [""]


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as a TOML document in canonical form (explicit start and goal for every mission,
    angles in radians); :func:`parse_scenario` of it gives back an equal :class:`Scenario`."""
    sc = scenario
    gm = sc.global_mission
    if gm.start_time != 0.0:
        raise ValueError("start_time: scenario files start at t = 0")
    out = _table(
        "",
        {
            "name": sc.name,
            "description": sc.description,
            "seed": sc.seed,
            "horizon": sc.horizon,
            "policy": sc.policy,
            "on_time": None if sc.on_time_basis == "reference" else sc.on_time_basis,
            "goal_tolerance": None if sc.goal_tolerance == 0.05 else sc.goal_tolerance,
            "profile": "jerk-limited" if sc.limits.jerk_limited else "trapezoid",
            "estimator": sc.estimator.kind,
            "initial_heading_rad": gm.initial_heading,
        },
    )
    out += _table(
        "[robot]",
        {
            "wheel_radius": sc.geometry.wheel_radius,
            "lx": sc.geometry.lx,
            "ly": sc.geometry.ly,
            "max_wheel_speed": sc.geometry.max_wheel_speed,
            "planning_headroom": None if sc.geometry.planning_headroom == 1.0 else sc.geometry.planning_headroom,
            "a_max": sc.limits.a_max,
            "d_max": sc.limits.d_max,
            "v_max": sc.limits.v_max,
            "j_max": sc.limits.j_max,
        },
    )
    out += _table(
        "[controller]",
        {
            "sample_time": sc.controller.sample_time,
            "poles": list(sc.controller.poles),
            "discretization": sc.controller.discretization,
        },
    )
    out += _table("[noise]", {"covariance": [list(r) for r in sc.sensor.covariance]})
    est = sc.estimator
    out += _table(
        "[kalman]",
        {
            "wheel_speed_std": est.wheel_speed_std,
            "slip_std": est.slip_std,
            "slip_walk": est.slip_walk,
            "initial_position_std": est.initial_position_std,
            "initial_heading_std": est.initial_heading_std,
        },
    )
    out += _table(
        "[actuation]", {"wheel_speed_noise": sc.actuation.wheel_speed_noise, "slip": sc.actuation.slip}
    )
    out += _table(
        "[sonar]",
        {
            "range": sc.sonar.range,
            "field_of_view_rad": sc.sonar.field_of_view,
            "safety_distance": sc.sonar.safety_distance,
        },
    )
    for m in gm.missions:
        out += _table(
            "[[missions]]",
            {
                "name": m.name,
                "start": list(m.start),
                "goal": list(m.goal),
                "duration": m.duration,
                "final_heading_rad": m.final_heading,
            },
        )
    for o in sc.obstacles:
        if isinstance(o, Blockage):
            items: dict[str, object] = {"kind": "blockage", "name": o.name, "start": o.start, "duration": o.duration}
        else:
            items = {
                "kind": "circle",
                "name": o.name,
                "center": list(o.center),
                "radius": o.radius,
                "appear": o.appear,
                "disappear": o.disappear,
            }
        out += _table("[[obstacles]]", items)
    ro = sc.random_obstacles
    if ro is not None:
        out += _table(
            "[random_obstacles]",
            {
                "rates": list(ro.rates),
                "distribution": ro.distribution,
                "mean": ro.mean,
                "low": ro.low,
                "high": ro.high,
                "sigma": ro.sigma,
            },
        )
    if sc.budget != Budget():
        b = sc.budget
        out += _table(
            "[budget]", {"max_samples": b.max_samples, "max_obstacles": b.max_obstacles, "max_frames": b.max_frames}
        )
    return "\n".join(out)


#: A bare dotted key (or table header) of more than MAX_DEPTH parts at the start of a line.
_DOTTED = re.compile(r"^[ \t]*\[*[ \t]*(?:[A-Za-z0-9_-]+[ \t]*\.[ \t]*){%d,}" % MAX_DEPTH, re.MULTILINE)


#: Top-level keys that make a document a fleet scenario (see :mod:`mecanum.fleet_scenario`).
FLEET_KEYS = ("robots", "fleet")


def is_fleet_document(document: object) -> bool:
    """Whether a parsed document is a fleet scenario (it has ``[[robots]]`` or a ``[fleet]`` table)."""
    return isinstance(document, dict) and any(k in document for k in FLEET_KEYS)


def builtin_scenarios(kind: Literal["single", "fleet", "all"] = "single") -> dict[str, str]:
    """Built-in scenario names mapped to their descriptions: the single-robot ones (default), the
    fleet ones (``kind="fleet"``, files with ``[[robots]]``) or both (``kind="all"``)."""
    out = {}
    for entry in sorted(resources.files("mecanum").joinpath("scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            doc = tomllib.loads(entry.read_text(encoding="utf-8"))
            fleet = is_fleet_document(doc)
            if kind == "all" or (kind == "fleet") == fleet:
                out[entry.name[: -len(".toml")]] = str(doc.get("description", ""))
    return out


def load_scenario(source: str | Path = "paper") -> Scenario:
    """Load a scenario from a TOML file path or a built-in name (see :func:`builtin_scenarios`).

    Raises :class:`ScenarioError` on a missing file, a file over :data:`MAX_FILE_BYTES`, unreadable or
    malformed TOML, or invalid content. A UTF-8 byte order mark at the start is ignored. A fleet
    file (``[[robots]]``) is refused: load it with :func:`mecanum.fleet_scenario.load_fleet`.
    """
    document, label = read_document(source)
    return parse_scenario(document, label)


def read_document(source: str | Path, kind: Literal["single", "fleet", "all"] = "single") -> tuple[dict[str, Any], str]:
    """The parsed TOML document of a file path or a built-in name, and its label for messages.

    The file rules of :func:`load_scenario` (size, UTF-8, byte order mark, regular files, nesting);
    ``kind`` selects the built-ins a "no such file" message lists. Raises :class:`ScenarioError`.
    """
    path = Path(source)
    label = str(source)
    if path.is_file():
        try:
            size = path.stat().st_size
            if size > MAX_FILE_BYTES:
                raise ScenarioError(
                    [f"(file): {size / 2**20:.1f} MiB, larger than a scenario file may be ({MAX_FILE_BYTES // 2**20} MiB)"],
                    label,
                )
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ScenarioError([f"not UTF-8 text ({exc.reason} at byte {exc.start})"], label) from None
        except OSError as exc:
            raise ScenarioError([f"cannot read the file: {exc.strerror}"], label) from None
    else:
        resource = resources.files("mecanum").joinpath("scenarios").joinpath(f"{source}.toml")
        if isinstance(source, str) and "/" not in source and resource.is_file():
            text = resource.read_text(encoding="utf-8")
        elif path.exists():  # a folder, a device, a pipe
            raise ScenarioError(["not a regular file (a scenario is a TOML file or a built-in name)"], label)
        else:
            names = ", ".join(builtin_scenarios(kind))
            raise ScenarioError([f"no such file, and not a built-in scenario (built-ins: {names})"], label)
    if text.startswith("\ufeff"):  # a UTF-8 byte order mark, as some editors write
        text = text[1:]
    deep = _DOTTED.search(text)
    if deep is not None:  # tomllib takes time quadratic in the parts of a dotted key
        line = text.count("\n", 0, deep.start()) + 1
        raise ScenarioError(
            [f"(document): a dotted key at line {line} has more than {MAX_DEPTH} parts; a scenario needs at most 4"],
            label,
        )
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"malformed TOML: {exc}"], label) from None
    except RecursionError:
        raise ScenarioError(
            ["(document): nested too deeply (arrays or inline tables); a scenario needs at most 4 levels"], label
        ) from None
    return document, label
