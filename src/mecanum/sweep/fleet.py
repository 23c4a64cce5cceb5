"""Sweeps of a fleet: grid points of a fleet *document*, run as blocks of seeds.

A point is the fleet file with the point's values set at their field paths, named as ``mecanum
validate`` names them in fleet files — ``fleet.policy``, ``fleet.margin``, ``fleet.message_latency``,
``fleet.message_loss``, ``robot.v_max`` (the shared table: every robot that does not set its own),
``robots[2].robot.v_max`` (one robot's own), ``robots[0].start_time``,
``robots[1].random_obstacles.rate`` — then checked as the file is (:func:`~mecanum.fleet.schema.parse_fleet`
and :func:`~mecanum.fleet.scenario.checked_plan`: a point that would deadlock is refused before
anything runs). A point's runs are ``simulate_fleet_batch(point_fleet, seeds)`` under the point's
``fleet.policy``, bit for bit, however they are split into blocks and workers.
"""

from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mecanum.fleet.results import FleetBatchResult
from mecanum.fleet.scenario import FleetScenario, checked_plan
from mecanum.fleet.schema import dump_fleet, parse_fleet
from mecanum.model.metrics import ON_TIME_TOLERANCE, spread_stats
from mecanum.scenario.problems import ScenarioError
from mecanum.sim.results import RunFailure
from mecanum.sweep.grid import GridAxis, set_field
from mecanum.sweep.points import _CACHE_FORMAT, SweepPoint, expand

__all__ = ["fleet_document", "apply_fleet_point", "expand_fleet_grid", "run_fleet_block", "fleet_summary",
           "fleet_arrays", "fleet_batch", "warm_fleet", "fleet_digest"]


def fleet_document(fleet: FleetScenario) -> dict[str, Any]:
    """The fleet as the document a file would hold (the canonical form of :func:`dump_fleet`)."""
    return tomllib.loads(dump_fleet(fleet))


def apply_fleet_point(document: Mapping[str, Any], assignments: Mapping[str, Any], source: str = "") -> FleetScenario:
    """The fleet of ``document`` (a fleet file's parsed TOML) with the field paths of ``assignments``
    set, checked as ``mecanum validate`` checks the file. Raises :class:`ScenarioError` naming every
    problem (a dependency cycle, robots starting too close, a field out of its range …)."""
    doc = copy.deepcopy(dict(document))
    for key, value in assignments.items():
        set_field(doc, key, value)
    fleet = parse_fleet(doc, source)
    problems, _ = checked_plan(fleet)
    if problems:
        raise ScenarioError(problems, source)
    return fleet


def fleet_digest(fleet: FleetScenario, runs: int) -> str:
    """SHA-256 of the fleet's canonical document and its seeds (a point's resume file's name)."""
    text = json.dumps({"format": _CACHE_FORMAT, "fleet": dump_fleet(fleet), "seed": fleet.seed, "runs": runs})
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def expand_fleet_grid(document: Mapping[str, Any], axes: Sequence[GridAxis], runs: int) -> list[SweepPoint]:
    """Every grid point of a fleet document (the first axis varies slowest), each checked before
    anything runs; the robots must stay the same ones (names and order) across the grid. Raises
    :class:`ScenarioError` listing every problem once, naming the field and the first grid point."""
    points = expand(document, axes, runs, apply_fleet_point, fleet_digest)
    names = points[0].scenario.names if points else ()
    moved = [p.label(axes) for p in points if p.scenario.names != names]
    if moved:
        raise ScenarioError([f"robots: a sweep keeps the fleet's robots ({', '.join(names)}); grid point {moved[0]} "
                             "changes them"])
    return points


def run_fleet_block(fleet: FleetScenario, seeds: Sequence[int]) -> FleetBatchResult:
    """One block of a fleet's runs (a Dask task): ``simulate_fleet_batch(fleet, seeds)`` under the
    fleet's own policy, one thread, as ``mecanum montecarlo`` calls it."""
    from mecanum.fleet.tracking import simulate_fleet_batch

    return simulate_fleet_batch(fleet, [int(s) for s in seeds], policy=fleet.policy, workers=1)


def warm_fleet(fleets: Sequence[FleetScenario]) -> int:
    """Load the compiled loops in this process by simulating the first samples of each fleet;
    returns how many warmed (errors are left to the real tasks to report)."""
    from mecanum.fleet.tracking import simulate_fleet

    done = 0
    for fleet in fleets:
        start = min(r.scenario.global_mission.start_time for r in fleet.robots)
        try:
            simulate_fleet(fleet.with_changes(horizon=start + 20 * fleet.sample_time), seed=fleet.seed)
            done += 1
        except Exception:  # noqa: BLE001 - a warm-up only
            pass
    return done


def fleet_summary(batch: FleetBatchResult, tolerance: float = ON_TIME_TOLERANCE) -> dict[str, Any]:
    """A point's figures from its runs: P(on time) of the global mission and how many runs were,
    the lateness statistics (s), the fraction completed, collisions and deadlocks (runs), mean
    swaps per run, mean time held per robot at zones and at hand-offs (s)."""
    on = batch.on_time(tolerance)
    n = len(batch)
    return {
        "on_time": float(np.mean(on)) if n else float("nan"),
        "on_time_runs": int(np.count_nonzero(on)),
        "completed": float(np.mean(batch.completed)) if n else float("nan"),
        "lateness": spread_stats(batch.lateness),
        "collisions": int(np.count_nonzero(batch.collision)),
        "deadlocks": int(np.count_nonzero(batch.deadlock)),
        "swaps": float(np.mean(batch.swaps)) if n else float("nan"),
        "zone_held": float(np.mean(batch.zone_wait)) if n else float("nan"),
        "handoff_held": float(np.mean(batch.handoff_wait)) if n else float("nan"),
    }


def fleet_arrays(batch: FleetBatchResult) -> dict[str, np.ndarray]:
    """The per-run arrays of ``batch`` (for its resume file)."""
    return {name: np.asarray(getattr(batch, name)) for name in FleetBatchResult.ARRAYS}


def fleet_batch(fleet: FleetScenario, arrays: Mapping[str, np.ndarray], failures: Sequence[tuple[int, str]]) -> FleetBatchResult:
    """The :class:`FleetBatchResult` of ``fleet`` from :func:`fleet_arrays` read back."""
    return FleetBatchResult(scenario=fleet, policy=fleet.policy, robots=fleet.names,
                            failures=tuple(RunFailure(int(s), str(r)) for s, r in failures),
                            **{name: arrays[name] for name in FleetBatchResult.ARRAYS})
