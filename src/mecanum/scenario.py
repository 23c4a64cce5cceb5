"""Scenarios: the TOML file format, its validation, and the frozen typed objects the library uses.

A scenario file (see ``docs/scenarios.md`` and the built-in ``scenarios/paper.toml``) is validated
with pydantic at the file boundary and turned into a frozen :class:`Scenario`. Every problem found is
reported at once in a :class:`ScenarioError`, one line per problem naming the field path.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .control import ControllerError, ControllerParams
from .kinematics import MecanumGeometry
from .missions import GlobalMission, Mission, MissionError
from .profiles import MotionLimits
from .reconfig import Policy
from .sensors import Blockage, CircleObstacle, Obstacle, PoseSensor, SensorError, Sonar

__all__ = [
    "ScenarioError",
    "Scenario",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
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

    def with_changes(self, **changes: object) -> Scenario:
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)  # type: ignore[arg-type]


# --- file schema (pydantic) -------------------------------------------------------------------

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Point = tuple[Finite, Finite]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _Robot(_Model):
    wheel_radius: Positive
    lx: Positive
    ly: Positive
    max_wheel_speed: Positive | None = None
    a_max: Positive
    d_max: Positive
    v_max: Positive


class _Controller(_Model):
    sample_time: Positive = 0.01
    poles: tuple[Finite, Finite, Finite] = (-2.5, -2.5, -2.5)
    discretization: Literal["exact", "paper"] = "exact"


class _Noise(_Model):
    covariance: tuple[tuple[Finite, Finite, Finite], tuple[Finite, Finite, Finite], tuple[Finite, Finite, Finite]]


class _Mission(_Model):
    name: str = ""
    start: Point | None = None
    goal: Point | None = None
    direction_deg: Finite | None = None
    distance: Positive | None = None
    duration: Positive
    final_heading_deg: Finite | None = None


class _Blockage(_Model):
    kind: Literal["blockage"]
    name: str = ""
    start: NonNegative
    duration: Positive


class _Circle(_Model):
    kind: Literal["circle"]
    name: str = ""
    center: Point
    radius: Positive
    appear: NonNegative = 0.0
    disappear: Positive


class _Sonar(_Model):
    range: Positive = 5.0
    field_of_view_deg: Annotated[float, Field(gt=0, le=360, allow_inf_nan=False)] = 60.0
    safety_distance: NonNegative = 0.5


class _Scenario(_Model):
    name: str = "scenario"
    description: str = ""
    seed: Annotated[int, Field(ge=0)] = 0
    horizon: Positive | None = None
    policy: Literal["catch-up", "deadline", "none"] = "catch-up"
    initial_heading_deg: Finite = 0.0
    robot: _Robot
    controller: _Controller = _Controller()
    noise: _Noise
    sonar: _Sonar = _Sonar()
    missions: Annotated[list[_Mission], Field(min_length=1)]
    obstacles: list[Annotated[_Blockage | _Circle, Field(discriminator="kind")]] = []


def _loc(loc: tuple[object, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("blockage", "circle"):  # discriminator tags pydantic adds to the path
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(document)"


def _pydantic_problems(err: ValidationError) -> list[str]:
    problems = []
    for e in err.errors():
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        elif e["type"] == "missing":
            msg = "required key is missing"
        got = f", got {e['input']!r}" if e["type"] not in ("missing", "extra_forbidden") and "input" in e else ""
        problems.append(f"{_loc(e['loc'])}: {msg}{got}")
    return problems


def _build(doc: _Scenario) -> Scenario:
    problems: list[str] = []

    def guard(path: str, make):  # type: ignore[no-untyped-def]
        try:
            return make()
        except (MissionError, ControllerError, SensorError, ValueError) as exc:
            text = str(exc)
            problems.append(f"{path}.{text}" if ":" in text.split(" ")[0] else f"{path}: {text}")
            return None

    geometry = guard(
        "robot",
        lambda: MecanumGeometry(doc.robot.wheel_radius, doc.robot.lx, doc.robot.ly, doc.robot.max_wheel_speed),
    )
    limits = guard("robot", lambda: MotionLimits(doc.robot.a_max, doc.robot.d_max, doc.robot.v_max))
    controller = guard(
        "controller",
        lambda: ControllerParams(tuple(doc.controller.poles), doc.controller.sample_time, doc.controller.discretization),
    )
    sensor = guard("noise", lambda: PoseSensor(np.array(doc.noise.covariance, dtype=float)))
    sonar = guard(
        "sonar",
        lambda: Sonar(doc.sonar.range, math.radians(doc.sonar.field_of_view_deg), doc.sonar.safety_distance),
    )

    missions: list[Mission] = []
    cursor: tuple[float, float] | None = None
    for i, m in enumerate(doc.missions):
        where = f"missions[{i}]"
        start = m.start if m.start is not None else cursor
        if start is None:
            problems.append(f"{where}.start: required for the first mission")
            break
        heading = None if m.final_heading_deg is None else math.radians(m.final_heading_deg)
        if m.goal is not None and (m.direction_deg is not None or m.distance is not None):
            problems.append(f"{where}: give either goal or direction_deg + distance, not both")
            break
        if m.goal is not None:
            mission = guard(where, lambda: Mission(start, m.goal, m.duration, heading, m.name or f"Mission {i + 1}"))
        elif m.direction_deg is not None and m.distance is not None:
            mission = guard(
                where,
                lambda: Mission.along(
                    start, math.radians(m.direction_deg), m.distance, m.duration,
                    final_heading=heading, name=m.name or f"Mission {i + 1}",
                ),
            )
        else:
            problems.append(f"{where}: needs goal, or direction_deg and distance")
            break
        if mission is None:
            break
        missions.append(mission)
        cursor = mission.goal

    global_mission = None
    if missions and not problems:
        global_mission = guard(
            "missions", lambda: GlobalMission(tuple(missions), math.radians(doc.initial_heading_deg))
        )

    obstacles: list[Obstacle] = []
    for i, o in enumerate(doc.obstacles):
        where = f"obstacles[{i}]"
        if isinstance(o, _Blockage):
            ob = guard(where, lambda: Blockage(o.start, o.duration, o.name or f"Obstacle {i + 1}"))
        else:
            ob = guard(
                where, lambda: CircleObstacle(o.center, o.radius, o.appear, o.disappear, o.name or f"Obstacle {i + 1}")
            )
        if ob is not None:
            obstacles.append(ob)

    circles = [o for o in obstacles if isinstance(o, CircleObstacle)]
    if circles and sonar is not None and limits is not None and controller is not None:
        needed = (
            limits.v_max**2 / (2 * limits.d_max) + sonar.safety_distance + limits.v_max * controller.sample_time
        )
        if sonar.range < needed:
            problems.append(
                f"sonar.range: must be at least {needed:.3f} m with circle obstacles (stopping distance "
                f"v_max²/(2 d_max) + safety_distance + v_max Ts), got {sonar.range:g}"
            )
    if controller is not None and doc.horizon is not None and controller.sample_time > doc.horizon:
        problems.append(
            f"controller.sample_time: must not exceed horizon ({doc.horizon:g} s), got {controller.sample_time:g}"
        )
    if problems:
        raise ScenarioError(problems)
    return Scenario(
        name=doc.name,
        description=doc.description,
        geometry=geometry,
        limits=limits,
        controller=controller,
        sensor=sensor,
        global_mission=global_mission,
        obstacles=tuple(obstacles),
        sonar=sonar,
        seed=doc.seed,
        horizon=doc.horizon,
        policy=doc.policy,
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
