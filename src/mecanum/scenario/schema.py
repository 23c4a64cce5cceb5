"""The scenario file's schema (pydantic) and its translation into a :class:`~mecanum.scenario.spec.Scenario`.

:func:`parse_scenario` validates a TOML document (a dict) at the file boundary: types are strict,
ranges are :data:`~mecanum.scenario.problems.RANGES`, every problem is reported at once in a
:class:`~mecanum.scenario.problems.ScenarioError`, one line per problem naming the field path
(``robot.v_max``, ``missions[0].goal``), with a suggestion for a misspelt key.
"""

from __future__ import annotations

import difflib
import math
import re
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

from mecanum.model.control import ControllerParams, pole_problem
from mecanum.model.estimation import EstimatorParams
from mecanum.model.kinematics import PLANNING_HEADROOM, ActuationModel, MecanumGeometry
from mecanum.model.missions import GOAL_TOLERANCE, GlobalMission, Mission, MissionError, chain_problem
from mecanum.model.profiles import MotionLimits
from mecanum.model.sensors import Blockage, CircleObstacle, PoseSensor, RandomBlockages, Sonar
from mecanum.reconfig.policies import Policy
from mecanum.scenario.problems import ECHO_CHARS, RANGES, TEXT_MAX, Range, ScenarioError, _control, echo
from mecanum.scenario.spec import (
    _CHECKS,
    _UNKNOWN,
    Budget,
    Scenario,
    _cross,
    _mission_problems,
    _outside_run,
    _Parts,
    _raise_to,
)

__all__ = [
    "field_unit",
    "pydantic_problems",
    "ranged",
    "MAX_DEPTH",
    "FLEET_KEYS",
    "is_fleet_document",
    "parse_scenario",
]


def ranged(rng: Range) -> Any:
    """The pydantic type of a number in the range ``rng`` (strict: a bool or a string is not a number)."""
    return Annotated[float, Field(strict=True, allow_inf_nan=False), AfterValidator(rng.check)]


def _ranged_type(kind: str) -> Any:
    return ranged(RANGES[kind])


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
    if ts is not None and (problem := pole_problem(value, ts)) is not None:
        raise ValueError(problem)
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
    # (``import mecanum.sim.simulate`` needs the Scenario dataclass, not the file schema)
    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


class _Robot(_Model):
    wheel_radius: Length
    lx: Length
    ly: Length
    max_wheel_speed: WheelSpeed | None = None
    planning_headroom: Headroom = PLANNING_HEADROOM
    a_max: Acceleration
    d_max: Acceleration
    v_max: Speed
    j_max: Jerk | None = None

    def geometry(self) -> MecanumGeometry:
        return MecanumGeometry(self.wheel_radius, self.lx, self.ly, self.max_wheel_speed, self.planning_headroom)

    def limits(self, jerk_limited: bool = False) -> MotionLimits:
        return MotionLimits(self.a_max, self.d_max, self.v_max, self.j_max if jerk_limited else None)


#: The sample time (s) of a scenario that does not set ``controller.sample_time``.
DEFAULT_SAMPLE_TIME = 0.01


class _Controller(_Model):
    sample_time: SampleTime = DEFAULT_SAMPLE_TIME  # before poles: each pole's stability check reads it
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
    max_fleet_samples: Annotated[int, Field(strict=True), AfterValidator(RANGES["max_fleet_samples"].check)] = 20_000_000

    def budget(self) -> Budget:
        return Budget(self.max_samples, self.max_obstacles, self.max_frames, self.max_fleet_samples)


class _Scenario(_Model):
    name: Annotated[str, Field(strict=True, max_length=TEXT_MAX["name"]), _plain_text("\t")] = "scenario"
    description: Annotated[str, Field(strict=True, max_length=TEXT_MAX["description"]), _plain_text("\t\n")] = ""
    seed: Seed = 0
    horizon: Horizon | None = None
    policy: Policy = "catch-up"
    on_time: Literal["reference", "robot"] = "reference"
    goal_tolerance: GoalTolerance = GOAL_TOLERANCE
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


def _suggest(loc: tuple[object, ...], keys: dict[str, tuple[str, ...]]) -> str:
    """``, did you mean 'x'?`` for an unknown key, when a known key of that table is close; a hint
    when a top-level key landed in a table (in TOML a key after ``[table]`` belongs to that table)."""
    key = str(loc[-1])
    if len(key) > ECHO_CHARS:
        return ""
    parents = [p for p in loc[:-1] if isinstance(p, str)]
    table = parents[-1] if parents else ""
    if table == "obstacles":
        table = "blockage"
    candidates = keys.get(table, ())
    if table and key in keys.get("", ()):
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


def pydantic_problems(err: ValidationError, prefix: tuple[object, ...] = (),
                      keys: dict[str, tuple[str, ...]] | None = None) -> list[str]:
    """A pydantic error as our problems, one line each naming the field path (``prefix`` + the
    error's location): plain wording, the value echoed, ``did you mean`` for an unknown key among
    ``keys`` (table name → its keys, ``""`` the top level; default the scenario file's)."""
    keys = _KEYS if keys is None else keys
    problems = []
    for e in err.errors():
        loc = tuple(prefix) + tuple(e["loc"])
        path = _loc(loc)
        given = e.get("input")
        if e["type"] == "value_error":
            problems.append(_join(path, str(e["ctx"]["error"])))
            continue
        if e["type"] in ("union_tag_invalid", "union_tag_not_found"):
            kinds = ", ".join(repr(k) for k in _KINDS)
            if e["type"] == "union_tag_invalid" and isinstance(given, dict):
                problems.append(f"{path}.kind: must be one of {kinds}, got {echo(given.get('kind'))}")
            else:
                problems.append(f"{path}.kind: required key is missing (one of {kinds})")
            continue
        ctx = {k: (f"{v:g}" if isinstance(v, (int, float)) else v) for k, v in e.get("ctx", {}).items()}
        got = f", got {echo(given)}" if "input" in e else ""
        if e["type"] == "extra_forbidden":
            msg = "unknown key" + _suggest(loc, keys)
        elif e["type"] == "missing":
            msg = "required key is missing"
        elif e["type"] == "float_type" and isinstance(given, int) and not isinstance(given, bool):
            msg = f"must be a finite number, got {echo(given)}"
        elif e["type"] in ("float_type", "int_type") and isinstance(given, str) and _numeric(given):
            msg = _MESSAGES[e["type"]] + f", got {echo(given)} (a string: write the number without quotes)"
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
        return [f"(document): must be a table, got {echo(document)}"]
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
    missions: list[_Mission | None] | None,
    heading: float | None,
    obstacles: list[tuple[int, _Blockage | _Circle]],
    complete: bool,
    random: Any,
    horizon: Any,
    budget: _Budget | None,
    stood_in: set[int] = frozenset(),  # type: ignore[assignment]
) -> tuple[_Parts, list[str]]:
    """The library objects of the valid sections, and the problems found building them.

    A mission that is None (invalid) breaks the chain: the next one is checked only from a start of
    its own. The missions in ``stood_in`` carry stand-in values for their invalid fields (already
    reported): their chain is checked, the plan is not built."""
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
        broken = False
        for i, m in enumerate(missions):
            where = f"missions[{i}]"
            if m is None:
                broken, cursor = True, None
                continue
            start = tuple(m.start) if m.start is not None else cursor
            if start is None:
                if i == 0:
                    problems.append(f"{where}.start: required for the first mission")
                broken = True
                continue
            try:
                mission = m.mission(start, i)  # type: ignore[arg-type]
            except ValueError as exc:
                problems.append(_join(where, str(exc)))
                broken, cursor = True, None
                continue
            found = _mission_problems(i, mission)
            if i in stood_in:  # the stand-ins' own problems were reported as the fields'
                found = [q for q in found if not q.startswith((f"{where}.duration", f"{where}.name",
                                                                f"{where}.final_heading"))]
            gap = chain_problem(i, cursor, mission.start) if cursor is not None and i > 0 else ""
            problems += found + ([gap] if gap else [])
            broken = broken or bool(found) or bool(gap)
            built.append(mission)
            cursor = None if found else mission.goal
        if not broken and not stood_in and len(built) == len(missions) and heading is not None:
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


#: Per section model, valid stand-ins for fields the section's own cross-field check does not read
#: (a mission's chain needs its start and goal, not its duration; a circle's time window needs
#: appear and disappear, not its radius): with them a section whose only problems are there is still
#: checked for the rest, so one round reports every problem (the stand-ins never reach a plan).
_STAND_INS: dict[type[BaseModel], dict[str, object]] = {
    _Mission: {"duration": 1.0, "name": "", "final_heading_deg": None, "final_heading_rad": None},
    _Circle: {"radius": 1.0, "name": "", "center": [0.0, 0.0]},
}


def _salvage(model: type[_Model], raw: object, prefix: tuple[object, ...]) -> tuple[Any, bool, list[str]]:
    """``raw`` validated as ``model``: (the section, whether stand-ins replaced failed fields, the
    problems the stand-ins let its own check find). (None, False, []) when it cannot be salvaged."""
    try:
        return model.model_validate(raw), False, []
    except ValidationError as err:
        stand_ins = _STAND_INS.get(model, {})
        failed = {e["loc"][0] for e in err.errors() if e["loc"]}
        if not isinstance(raw, dict) or not failed or not failed <= stand_ins.keys() or len(failed) < len(err.errors()):
            return None, False, []
        retry = {**raw, **{k: stand_ins[k] for k in failed}}
        try:
            return model.model_validate(retry), True, []
        except ValidationError as again:
            return None, False, [q for q in pydantic_problems(again, prefix) if not any(
                q.startswith(_loc((*prefix, k))) for k in failed)]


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
        extra: list[str] = []
        missions: list[_Mission | None] | None = None
        stood_in: set[int] = set()
        raw_missions = document.get("missions")
        if "missions" not in failed:
            missions = [_Mission.model_validate(m) for m in document["missions"]]
        elif isinstance(raw_missions, list) and raw_missions and not any(loc == ("missions",) for loc in locs):
            missions = []
            for i, m in enumerate(raw_missions):
                section_, used, found = _salvage(_Mission, m, ("missions", i))
                missions.append(section_)
                extra += found
                if used:
                    stood_in.add(i)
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
            for i in sorted(bad_obstacles):
                o = raw_obstacles[i] if isinstance(i, int) and i < len(raw_obstacles) else None
                if isinstance(o, dict) and o.get("kind") == "circle":
                    extra += _salvage(_Circle, o, ("obstacles", i))[2]
        random = _UNKNOWN if "random_obstacles" in failed else section("random_obstacles", _Random)
        horizon = _UNKNOWN if "horizon" in failed else document.get("horizon")
        parts, problems = _assemble(
            robot, profile, controller, sonar, missions, heading, obstacles, complete, random, horizon, budget,
            stood_in,
        )
    except (ValidationError, ScenarioError, ValueError, KeyError, TypeError):  # pragma: no cover - defensive
        return []
    return extra + problems + _outside_run(parts) + _cross(parts)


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
             "mecanum.fleet.schema.load_fleet (or load_any)"],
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
        problems += pydantic_problems(err)
        problems += [p for p in _partial(document, err) if p not in problems]
        raise ScenarioError(problems, source) from None
    try:
        sc = _build(doc)
    except ScenarioError as err:
        raise ScenarioError(problems + err.problems, source) from None
    if problems:
        raise ScenarioError(problems, source)
    return sc


#: Top-level keys that make a document a fleet scenario (see :mod:`mecanum.fleet.schema`).
FLEET_KEYS = ("robots", "fleet")


def is_fleet_document(document: object) -> bool:
    """Whether a parsed document is a fleet scenario (it has ``[[robots]]`` or a ``[fleet]`` table)."""
    return isinstance(document, dict) and any(k in document for k in FLEET_KEYS)


#: Deepest nesting of arrays and tables a document may have (the schema needs 4).
MAX_DEPTH = 16


def field_unit(path: str) -> str:
    """The unit of a scenario file's numeric field given by its path as ``validate`` names it
    (``robot.v_max`` → "m/s", ``random_obstacles.rate`` → "1/s", ``controller.poles`` → "rad/s",
    ``missions[1].duration`` → "s"); "" for a field with no unit, not a number, or unknown. Read from
    the range each field is checked against, so it never disagrees with the checks."""
    import typing

    from pydantic import AfterValidator as _After

    def ranges(tp: Any, meta: list[Any]) -> list[Any]:
        found = [m.func for m in meta if isinstance(m, _After)]
        for arg in typing.get_args(tp):
            found += [m.func for m in getattr(arg, "__metadata__", ()) if isinstance(m, _After)]
            found += ranges(arg, [])
        return found

    model: Any = _Scenario
    tp: Any = None
    meta: list[Any] = []
    for part in path.split("."):
        name = re.sub(r"(\[\d+\])+$", "", part)
        fields = getattr(model, "model_fields", None)
        if not fields or name not in fields:
            return ""
        tp, meta = fields[name].annotation, list(fields[name].metadata)
        model = next((a for a in (tp, *typing.get_args(tp), *(b for a in typing.get_args(tp) for b in typing.get_args(a)))
                      if isinstance(a, type) and issubclass(a, BaseModel)), None)
    for func in ranges(tp, meta):
        owner = getattr(func, "__self__", None)
        if isinstance(owner, Range):
            return owner.unit
        if func is _pole:
            return RANGES["pole"].unit
    return ""
