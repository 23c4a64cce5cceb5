"""Sweep points of a single-robot scenario: the scenario with a point's values set in its document
and checked as a file is, its seeds, and its digest (the name of its resume file)."""

from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import product
from typing import Any

from mecanum.fleet.scenario import FleetScenario
from mecanum.scenario.files import dump_scenario
from mecanum.scenario.problems import ScenarioError, seed_problems
from mecanum.scenario.schema import parse_scenario
from mecanum.scenario.spec import Scenario
from mecanum.sweep.grid import _ALIASES, GridAxis, set_field, value_label

__all__ = ["SweepPoint", "scenario_document", "apply_point", "expand_grid", "expand"]

#: Bumped when the resume file's content changes; part of every point's digest.
_CACHE_FORMAT = 1


def scenario_document(scenario: Scenario) -> dict[str, Any]:
    """The scenario as the document a file would hold (the canonical form of :func:`dump_scenario`)."""
    return tomllib.loads(dump_scenario(scenario))


def apply_point(scenario: Scenario | Mapping[str, Any], assignments: Mapping[str, Any], source: str = "") -> Scenario:
    """The scenario with the field paths of ``assignments`` set, validated as a file is.

    ``scenario`` is a :class:`Scenario` or its document (:func:`scenario_document`). Setting an angle
    ``X_deg`` drops ``X_rad`` (and the reverse), ``random_obstacles.rate`` drops ``rates``. Raises
    :class:`ScenarioError` with one problem per offending field.
    """
    doc = copy.deepcopy(dict(scenario) if isinstance(scenario, Mapping) else scenario_document(scenario))
    for key, value in assignments.items():
        set_field(doc, _ALIASES.get(key, key), value)
    return parse_scenario(doc, source)


@dataclass(frozen=True, slots=True)
class SweepPoint:
    """One grid point.

    Attributes
    ----------
    index : tuple of int
        Position along each axis.
    values : tuple
        The axis values at this point.
    scenario : Scenario or FleetScenario
        The point's scenario or fleet (validated); its ``policy`` is the runs' policy.
    runs : int
        Runs (seeds ``scenario.seed`` … ``scenario.seed + runs − 1``).
    digest : str
        SHA-256 of the point's canonical scenario document and seeds: the name of its cache file.
    """

    index: tuple[int, ...]
    values: tuple[Any, ...]
    scenario: Scenario | FleetScenario
    runs: int
    digest: str

    @property
    def seeds(self) -> range:
        """The runs' seeds."""
        return range(self.scenario.seed, self.scenario.seed + self.runs)

    def label(self, axes: Sequence[GridAxis]) -> str:
        """``key=value key=value`` for messages."""
        return " ".join(f"{a.key}={value_label(v)}" for a, v in zip(axes, self.values))


def _digest(scenario: Scenario, runs: int) -> str:
    text = json.dumps({"format": _CACHE_FORMAT, "scenario": dump_scenario(scenario), "seed": scenario.seed, "runs": runs})
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def expand_grid(scenario: Scenario, axes: Sequence[GridAxis], runs: int) -> list[SweepPoint]:
    """Every grid point (the first axis varies slowest), each validated before anything runs.

    Raises :class:`ScenarioError` listing every problem once, one per line, naming the field and the
    first grid point where it occurs.
    """
    return expand(scenario_document(scenario), axes, runs, apply_point, _digest)


def expand(document: Mapping[str, Any], axes: Sequence[GridAxis], runs: int,
           apply: Callable[[Mapping[str, Any], Mapping[str, Any]], Any],
           digest: Callable[[Any, int], str]) -> list[SweepPoint]:
    """The grid points of ``document`` (a scenario's or a fleet's): ``apply(document, assignments)``
    makes and checks each point's scenario, ``digest(scenario, runs)`` names its resume file.
    Raises :class:`ScenarioError` listing every problem once (see :func:`expand_grid`)."""
    if runs < 1:
        raise ScenarioError([f"--runs: must be >= 1, got {runs}"])
    keys = [a.key for a in axes]
    problems = [f"{k}: --grid given more than once" for k in sorted({k for k in keys if keys.count(k) > 1})]
    problems += [f"{a.key}: --grid needs at least one value" for a in axes if not a.values]
    if problems:
        raise ScenarioError(problems)
    points: list[SweepPoint] = []
    found: dict[str, list[str]] = {}
    for index in product(*(range(len(a.values)) for a in axes)):
        values = tuple(a.values[i] for a, i in zip(axes, index))
        assignments = dict(zip(keys, values))
        label = " ".join(f"{k}={value_label(v)}" for k, v in assignments.items())
        try:
            sc = apply(document, assignments)
        except ScenarioError as exc:
            for problem in exc.problems:
                found.setdefault(problem, []).append(label)
            continue
        for problem in seed_problems(sc.seed, runs, ("seed", "--runs")):  # every point's own seeds
            found.setdefault(problem, []).append(label)
        points.append(SweepPoint(index, values, sc, runs, digest(sc, runs)))
    if found:
        lines = []
        for problem, labels in found.items():
            more = f" and {len(labels) - 1} more" if len(labels) > 1 else ""
            lines.append(f"{problem} (grid point {labels[0]}{more})")
        raise ScenarioError(lines)
    return points
