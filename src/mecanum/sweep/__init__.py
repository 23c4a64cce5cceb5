"""Parameter sweeps: a grid of Monte Carlo studies, run on Dask, summarized as an xarray Dataset.

A sweep is a scenario, one or more grid axes (a scenario field path and the values it takes) and a
number of runs per grid point. Each point is the scenario with the point's values set *in its
document* (:func:`apply_point`: the canonical TOML of :func:`mecanum.scenario.files.dump_scenario`, the
keys set, then :func:`mecanum.scenario.schema.parse_scenario`), so every point gets exactly the validation
of a scenario file. A point's runs use the seeds ``seed, seed + 1, …, seed + runs − 1`` (``seed``
the point's scenario seed), as ``mecanum montecarlo`` does, and are split into blocks: one Dask task
per (point, block), with the seeds as explicit task arguments and a key unique to the pair. A point's
per-run figures are those of ``simulate_batch(point_scenario, seeds)``, bit for bit, whatever the
number of workers (:func:`run_sweep`).

Grid values (:func:`parse_grid`) are TOML values: ``1.5``, ``2``, ``true``, ``"catch-up"`` or a
bare word (``catch-up``: a string), ``[-2, -2, -20]`` (a list; commas inside brackets or quotes do
not split values). Keys are the scenario file's field paths, as ``mecanum validate`` names them:
``policy``, ``robot.v_max``, ``random_obstacles.rate``, ``controller.poles``, ``estimator`` (also
``estimator.kind``), ``kalman.wheel_speed_std``, ``profile``, ``robot.j_max``, ``missions[1].duration``.

Per point the figures are those of :meth:`mecanum.sim.results.BatchResult.summary` (one implementation
of the on-time rule and the statistics, in :mod:`mecanum.model.metrics`); :func:`sweep_dataset` lays them
out on the grid. Dask and xarray are imported inside the functions that need them (the ``sweep``
extra).
"""

from __future__ import annotations

from mecanum.sweep.dataset import (  # noqa: F401 - _VARIABLES for tests
    _VARIABLES,
    fleet_sweep_dataset,
    grid_dimension,
    mean_interval,
    sweep_dataset,
    sweep_rows,
    wilson_interval,
)
from mecanum.sweep.fleet import apply_fleet_point, expand_fleet_grid, fleet_document, fleet_summary, run_fleet_block
from mecanum.sweep.grid import GridAxis, parse_grid, parse_value, set_field, split_values, value_label
from mecanum.sweep.points import SweepPoint, apply_point, expand_grid, scenario_document
from mecanum.sweep.runs import (
    _ARRAYS,  # noqa: F401 - the saved arrays, for tests
    CACHE_FOLDER,
    DEFAULT_BLOCK,
    PointOutcome,
    SweepTask,
    concat_batches,
    load_point,
    pending,
    plan_tasks,
    point_digest,
    run_block,
    run_sweep,
    save_point,
    summarize_point,
    warm_worker,
)

__all__ = [
    "GridAxis",
    "SweepPoint",
    "SweepTask",
    "PointOutcome",
    "CACHE_FOLDER",
    "DEFAULT_BLOCK",
    "parse_value",
    "split_values",
    "parse_grid",
    "set_field",
    "value_label",
    "scenario_document",
    "apply_point",
    "expand_grid",
    "plan_tasks",
    "point_digest",
    "run_block",
    "concat_batches",
    "save_point",
    "load_point",
    "summarize_point",
    "pending",
    "run_sweep",
    "wilson_interval",
    "mean_interval",
    "grid_dimension",
    "sweep_dataset",
    "fleet_sweep_dataset",
    "fleet_document",
    "apply_fleet_point",
    "expand_fleet_grid",
    "run_fleet_block",
    "fleet_summary",
    "sweep_rows",
    "warm_worker",
]
