"""Scenarios: the TOML file format, its validation, and the frozen typed objects the library uses.

A scenario file (see ``docs/scenarios.md`` and the built-in ``scenarios/paper.toml``) is validated
with pydantic at the file boundary and turned into a frozen :class:`Scenario`. Every problem found is
reported at once in a :class:`ScenarioError`, one line per problem naming the field path.
"""

from __future__ import annotations

import difflib
import json
import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .control import ControllerParams
from .estimation import EstimatorParams
from .kinematics import ActuationModel, MecanumGeometry
from .missions import GlobalMission, Mission, MissionError
from .profiles import MotionLimits
from .reconfig import Policy
from .sensors import Blockage, CircleObstacle, Obstacle, PoseSensor, RandomBlockages, Sonar

__all__ = [
    "ScenarioError",
    "Scenario",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
    "dump_scenario",
]


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; ``problems`` lists one message per offending field."""

    def __init__(self, problems: list[str], source: str = "") -> None:
        self.problems = list(problems)
        self.source = source
        head = f"{source}: " if source else ""
        super().__init__(head + "; ".join(self.problems))


@dataclass(frozen=True, slots=True)
class Scenario:
    """Everything a simulation needs, frozen.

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
        Seed of the run's ``numpy.random.Generator``.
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

    def with_changes(self, **changes: object) -> Scenario:
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)  # type: ignore[arg-type]


# --- file schema (pydantic) -------------------------------------------------------------------
#
# Each section checks its own meaning in an "after" validator (by building the library object), so a
# document with problems in several sections reports all of them at once. Checks that span sections
# (the mission chain, the sonar range against the limits, times against the horizon) run in _build.

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Point = tuple[Finite, Finite]
Row = tuple[Finite, Finite, Finite]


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
    wheel_radius: Positive
    lx: Positive
    ly: Positive
    max_wheel_speed: Positive | None = None
    a_max: Positive
    d_max: Positive
    v_max: Positive
    j_max: Positive | None = None

    def geometry(self) -> MecanumGeometry:
        return MecanumGeometry(self.wheel_radius, self.lx, self.ly, self.max_wheel_speed)

    def limits(self, jerk_limited: bool = False) -> MotionLimits:
        return MotionLimits(self.a_max, self.d_max, self.v_max, self.j_max if jerk_limited else None)


class _Controller(_Model):
    sample_time: Positive = 0.01
    poles: Row = (-2.5, -2.5, -2.5)
    discretization: Literal["exact", "paper"] = "exact"

    @model_validator(mode="after")
    def _check(self) -> _Controller:
        self.params()
        return self

    def params(self) -> ControllerParams:
        return ControllerParams(tuple(self.poles), self.sample_time, self.discretization)


class _Noise(_Model):
    covariance: tuple[Row, Row, Row]

    @model_validator(mode="after")
    def _check(self) -> _Noise:
        self.sensor()
        return self

    def sensor(self) -> PoseSensor:
        return PoseSensor(np.array(self.covariance, dtype=float))


class _Mission(_Model):
    name: str = ""
    start: Point | None = None
    goal: Point | None = None
    direction_deg: Finite | None = None
    direction_rad: Finite | None = None
    distance: Positive | None = None
    duration: Positive
    final_heading_deg: Finite | None = None
    final_heading_rad: Finite | None = None

    @model_validator(mode="after")
    def _check(self) -> _Mission:
        direction = _angle(self, "direction", None)
        _angle(self, "final_heading", None)
        if self.goal is not None:
            if direction is not None or self.distance is not None:
                raise ValueError("goal: give either goal or direction_deg and distance, not both")
            if self.start is not None and tuple(self.goal) == tuple(self.start):
                raise ValueError(f"goal: must differ from start {tuple(self.start)} (zero-length mission)")
        elif direction is None or self.distance is None:
            raise ValueError("goal: needs goal, or direction_deg (or direction_rad) and distance")
        return self

    def mission(self, start: tuple[float, float], index: int) -> Mission:
        heading = _angle(self, "final_heading", None)
        name = self.name or f"Mission {index + 1}"
        if self.goal is not None:
            return Mission(start, self.goal, self.duration, heading, name)
        direction = _angle(self, "direction", None)
        assert direction is not None and self.distance is not None  # checked above
        return Mission.along(start, direction, self.distance, self.duration, final_heading=heading, name=name)


class _Blockage(_Model):
    kind: Literal["blockage"]
    name: str = ""
    start: NonNegative
    duration: Positive

    def obstacle(self, index: int) -> Blockage:
        return Blockage(self.start, self.duration, self.name or f"Obstacle {index + 1}")


class _Circle(_Model):
    kind: Literal["circle"]
    name: str = ""
    center: Point
    radius: Positive
    appear: NonNegative = 0.0
    disappear: Positive

    @model_validator(mode="after")
    def _check(self) -> _Circle:
        self.obstacle(0)
        return self

    def obstacle(self, index: int) -> CircleObstacle:
        return CircleObstacle(self.center, self.radius, self.appear, self.disappear, self.name or f"Obstacle {index + 1}")


class _Sonar(_Model):
    range: Positive = 5.0
    field_of_view_deg: Annotated[float, Field(gt=0, le=360, allow_inf_nan=False)] | None = None
    field_of_view_rad: Annotated[float, Field(gt=0, le=2 * math.pi, allow_inf_nan=False)] | None = None
    safety_distance: NonNegative = 0.5

    @model_validator(mode="after")
    def _check(self) -> _Sonar:
        self.sonar()
        return self

    def sonar(self) -> Sonar:
        fov = _angle(self, "field_of_view", math.radians(60.0))
        assert fov is not None
        return Sonar(self.range, fov, self.safety_distance)


class _Random(_Model):
    rate: NonNegative | None = None
    rates: list[NonNegative] | None = None
    distribution: Literal["exponential", "uniform", "lognormal", "fixed"] = "exponential"
    mean: Positive = 5.0
    low: Positive = 1.0
    high: Positive = 10.0
    sigma: NonNegative = 0.5

    @model_validator(mode="after")
    def _check(self) -> _Random:
        if (self.rate is None) == (self.rates is None):
            raise ValueError("rate: give rate (every mission) or rates (one per mission), not both or neither")
        self.model(1 if self.rates is None else len(self.rates))
        return self

    def model(self, missions: int) -> RandomBlockages:
        rates = [self.rate] * missions if self.rates is None else self.rates
        return RandomBlockages(tuple(rates), self.distribution, self.mean, self.low, self.high, self.sigma)


class _Kalman(_Model):
    wheel_speed_std: Positive = 0.05
    slip_std: NonNegative = 0.0
    slip_walk: NonNegative = 1e-6
    initial_position_std: NonNegative = 0.001
    initial_heading_std: NonNegative = 0.001


class _Actuation(_Model):
    wheel_speed_noise: NonNegative = 0.0
    slip: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 0.0


class _Scenario(_Model):
    name: str = "scenario"
    description: str = ""
    seed: Annotated[int, Field(ge=0)] = 0
    horizon: Positive | None = None
    policy: Literal["catch-up", "deadline", "none"] = "catch-up"
    profile: Literal["trapezoid", "jerk-limited"] = "trapezoid"
    initial_heading_deg: Finite | None = None
    initial_heading_rad: Finite | None = None
    robot: _Robot
    controller: _Controller = Field(default_factory=_Controller)
    noise: _Noise
    sonar: _Sonar = Field(default_factory=_Sonar)
    missions: Annotated[list[_Mission], Field(min_length=1)]
    obstacles: list[Annotated[_Blockage | _Circle, Field(discriminator="kind")]] = []
    random_obstacles: _Random | None = None
    estimator: Literal["none", "kalman"] = "none"
    kalman: _Kalman = Field(default_factory=_Kalman)
    actuation: _Actuation = Field(default_factory=_Actuation)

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
}


def _loc(loc: tuple[object, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("blockage", "circle"):  # discriminator tags pydantic adds to the path
            continue
        else:
            out += ("." if out else "") + str(part)
    return out


def _suggest(loc: tuple[object, ...]) -> str:
    """``, did you mean 'x'?`` for an unknown key, when a known key of that table is close."""
    key = str(loc[-1])
    parents = [p for p in loc[:-1] if isinstance(p, str)]
    table = parents[-1] if parents else ""
    if table == "obstacles":
        table = "blockage"
    candidates = _KEYS.get(table, ())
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
    "bool_type": "must be true or false",
    "tuple_type": "must be an array",
    "list_type": "must be an array",
    "too_short": "must have at least {min_length} item(s)",
    "too_long": "must have at most {max_length} item(s)",
    "literal_error": "must be one of {expected}",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "union_tag_invalid": "kind must be one of {expected_tags}",
    "union_tag_not_found": "needs a kind ('blockage' or 'circle')",
}


def _pydantic_problems(err: ValidationError) -> list[str]:
    problems = []
    for e in err.errors():
        loc = tuple(e["loc"])
        path = _loc(loc)
        if e["type"] == "value_error":
            problems.append(_join(path, str(e["ctx"]["error"])))
            continue
        ctx = {k: (f"{v:g}" if isinstance(v, (int, float)) else v) for k, v in e.get("ctx", {}).items()}
        got = f", got {e['input']!r}" if "input" in e else ""
        if e["type"] == "extra_forbidden":
            msg = "unknown key" + _suggest(loc)
        elif e["type"] == "missing":
            msg = "required key is missing"
        elif e["type"] in _MESSAGES:
            msg = _MESSAGES[e["type"]].format(**ctx) + got
        else:
            msg = e["msg"] + got
        problems.append(f"{path or '(document)'}: {msg}")
    return problems


def _build(doc: _Scenario) -> Scenario:
    """Cross-section checks and the frozen :class:`Scenario` (sections are valid on their own)."""
    problems: list[str] = []
    if doc.profile == "jerk-limited" and doc.robot.j_max is None:
        raise ScenarioError(["robot.j_max: required with profile = 'jerk-limited' (m/s³)"])
    limits = doc.robot.limits(doc.profile == "jerk-limited")
    controller = doc.controller.params()
    sonar = doc.sonar.sonar()

    missions: list[Mission] = []
    cursor: tuple[float, float] | None = None
    for i, m in enumerate(doc.missions):
        where = f"missions[{i}]"
        start = m.start if m.start is not None else cursor
        if start is None:
            problems.append(f"{where}.start: required for the first mission")
            break
        try:
            mission = m.mission(tuple(start), i)
        except ValueError as exc:
            problems.append(_join(where, str(exc)))
            break
        missions.append(mission)
        cursor = mission.goal

    global_mission = None
    if len(missions) == len(doc.missions):
        try:
            global_mission = GlobalMission(tuple(missions), _angle(doc, "initial_heading", 0.0) or 0.0)
        except MissionError as exc:
            problems.append(str(exc))

    obstacles: list[Obstacle] = [o.obstacle(i) for i, o in enumerate(doc.obstacles)]
    circles = [o for o in obstacles if isinstance(o, CircleObstacle)]
    needed = limits.v_max**2 / (2 * limits.d_max) + sonar.safety_distance + limits.v_max * controller.sample_time
    ramp = ""
    if limits.jerk_limited:  # braking needs d_max/j_max to build up: at most v_max d_max / j_max more
        needed += limits.v_max * limits.d_max / limits.j_max
        ramp = " + v_max d_max / j_max"
    if circles and sonar.range < needed:
        problems.append(
            f"sonar.range: must be at least {needed:.3f} m with circle obstacles (stopping distance "
            f"v_max²/(2 d_max){ramp} + safety_distance + v_max Ts), got {sonar.range:g}"
        )
    if doc.horizon is not None and controller.sample_time > doc.horizon:
        problems.append(
            f"controller.sample_time: must not exceed horizon ({doc.horizon:g} s), got {controller.sample_time:g}"
        )
    if global_mission is not None:
        end = global_mission.nominal_ends[-1] - global_mission.start_time
        blocked = sum(o.duration for o in obstacles if isinstance(o, Blockage))
        last = doc.horizon if doc.horizon is not None else end + blocked
        label = f"horizon {last:g} s" if doc.horizon is not None else f"the run (nominal end {end:g} s + blockages)"
        for i, o in enumerate(obstacles):
            first = o.start if isinstance(o, Blockage) else o.appear
            key = "start" if isinstance(o, Blockage) else "appear"
            if first >= global_mission.start_time + last:
                problems.append(f"obstacles[{i}].{key}: {first:g} s is outside {label}")
    random = None
    if doc.random_obstacles is not None:
        n = len(doc.missions)
        if doc.random_obstacles.rates is not None and len(doc.random_obstacles.rates) != n:
            problems.append(
                f"random_obstacles.rates: need one rate per mission ({n}), got {len(doc.random_obstacles.rates)}"
            )
        else:
            random = doc.random_obstacles.model(n)
    if problems:
        raise ScenarioError(problems)
    assert global_mission is not None
    return Scenario(
        name=doc.name,
        description=doc.description,
        geometry=doc.robot.geometry(),
        limits=limits,
        controller=controller,
        sensor=doc.noise.sensor(),
        global_mission=global_mission,
        obstacles=tuple(obstacles),
        sonar=sonar,
        seed=doc.seed,
        horizon=doc.horizon,
        policy=doc.policy,
        random_obstacles=random,
        estimator=EstimatorParams(
            doc.estimator,
            doc.kalman.wheel_speed_std,
            doc.kalman.slip_std,
            doc.kalman.slip_walk,
            doc.kalman.initial_position_std,
            doc.kalman.initial_heading_std,
        ),
        actuation=ActuationModel(doc.actuation.wheel_speed_noise, doc.actuation.slip),
    )


def parse_scenario(document: dict[str, object], source: str = "") -> Scenario:
    """Validate a scenario document (the parsed TOML, as a dict) and build the :class:`Scenario`."""
    try:
        doc = _Scenario.model_validate(document)
    except ValidationError as err:
        raise ScenarioError(_pydantic_problems(err), source) from None
    try:
        return _build(doc)
    except ScenarioError as err:
        raise ScenarioError(err.problems, source) from None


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
    return "\n".join(out)


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names mapped to their descriptions."""
    out = {}
    for entry in sorted(resources.files("mecanum").joinpath("scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            doc = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[: -len(".toml")]] = str(doc.get("description", ""))
    return out


def load_scenario(source: str | Path = "paper") -> Scenario:
    """Load a scenario from a TOML file path or a built-in name (see :func:`builtin_scenarios`).

    Raises :class:`ScenarioError` on a missing file, unreadable or malformed TOML, or invalid content.
    """
    path = Path(source)
    label = str(source)
    if path.is_file():
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ScenarioError([f"not UTF-8 text ({exc.reason} at byte {exc.start})"], label) from None
        except OSError as exc:
            raise ScenarioError([f"cannot read the file: {exc.strerror}"], label) from None
    else:
        resource = resources.files("mecanum").joinpath("scenarios").joinpath(f"{source}.toml")
        if isinstance(source, str) and "/" not in source and resource.is_file():
            text = resource.read_text(encoding="utf-8")
        else:
            names = ", ".join(builtin_scenarios())
            raise ScenarioError([f"no such file, and not a built-in scenario (built-ins: {names})"], label)
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"malformed TOML: {exc}"], label) from None
    return parse_scenario(document, label)
