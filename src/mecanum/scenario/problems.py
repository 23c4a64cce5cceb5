"""The problems of a scenario and how they are said: :class:`ScenarioError` (one message per
offending field), the agreed ranges of every kind of field (:data:`RANGES`, :class:`Range`), the
text and seed checks, and :func:`echo`, the one way a user's value is repeated in a message.

Shared by the scenario's own checks (:mod:`mecanum.scenario.spec`), its file schema
(:mod:`mecanum.scenario.schema`), fleet files (:mod:`mecanum.fleet.schema`) and the command line
(:mod:`mecanum.cli.common`): standard library only, so the command line imports it at no cost.
"""

from __future__ import annotations

import math
import numbers
import unicodedata
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ScenarioError",
    "Range",
    "RANGES",
    "TEXT_MAX",
    "SEED_MAX",
    "ECHO_CHARS",
    "echo",
    "check_text",
    "seed_problems",
]


#: Largest seed (a non-negative signed 64-bit integer); a batch needs seed + runs - 1 <= SEED_MAX.
SEED_MAX = 2**63 - 1


#: Characters of a user value an error message repeats at most.
ECHO_CHARS = 60


class ScenarioError(ValueError):
    """A scenario that cannot be loaded; ``problems`` lists one message per offending field."""

    def __init__(self, problems: list[str], source: str = "") -> None:
        self.problems = list(problems)
        self.source = source
        head = f"{source}: " if source else ""
        super().__init__(head + "; ".join(self.problems))


def echo(value: object) -> str:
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
            return f"must be {'an integer' if self.integer else 'a number'}, got {echo(value)}"
        if self.integer:
            if not isinstance(value, numbers.Integral):
                return f"must be an integer, got {echo(value)}"
            v: float | int = int(value)
        else:
            try:
                v = float(value)
            except OverflowError:
                return f"must be a finite number, got {echo(value)}"
            if not math.isfinite(v):
                return f"must be a finite number, got {echo(value)}"
        if v < self.lo or (self.lo_open and v <= self.lo):
            op = ">" if self.lo_open else ">="
            return f"must be {op} {_num(self.lo)}, got {echo(value)}: below the minimum of {self.text}"
        if v > self.hi:
            return f"must be <= {_num(self.hi)}, got {echo(value)}: above the maximum of {self.text}"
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
    "max_fleet_samples": Range(1, 10**11, "samples", integer=True),
}


#: Longest texts (characters).
TEXT_MAX = {"name": 200, "description": 2000, "label": 200}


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


def check_text(p: list[str], path: str, value: object, limit: int, allowed: str = "\t") -> None:
    if not isinstance(value, str):
        p.append(f"{path}: must be a string, got {echo(value)}")
    elif len(value) > limit:
        p.append(f"{path}: must be at most {limit} characters long, got {len(value)} characters")
    elif (bad := _control(value, allowed)) is not None:
        p.append(f"{path}: must not hold control characters (line breaks, escape sequences), got {bad}")


def _point(p: list[str], path: str, value: object) -> None:
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        p.append(f"{path}: needs 2 values (x, y), got {echo(value)}")
        return
    for j, v in enumerate(value):
        _ranged(p, f"{path}[{j}]", "coordinate", v)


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
        out.append(f"{names[1]}: must be an integer >= 1, got {echo(runs)}")
    elif msg is None and int(seed) + int(runs) - 1 > SEED_MAX:  # type: ignore[call-overload]
        n = int(runs)  # type: ignore[call-overload]
        out.append(
            f"{names[0]}: with {names[1]} = {n} the last seed would be {int(seed) + n - 1}, over the largest "  # type: ignore[call-overload]
            f"seed 2**63 - 1 = {SEED_MAX}; use {names[0]} <= {SEED_MAX - n + 1}"
        )
    return out
