"""A sweep as an ``xarray.Dataset``: one dimension per grid axis, the figures of each point, and the
Wilson interval of every on-time probability."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from itertools import product
from statistics import NormalDist
from typing import TYPE_CHECKING, Any

import numpy as np

from mecanum.model.metrics import ON_TIME_TOLERANCE
from mecanum.fleet.schema import fleet_field_unit
from mecanum.scenario.schema import field_unit
from mecanum.sweep.grid import GridAxis
from mecanum.sweep.points import SweepPoint
from mecanum.sweep.runs import PointOutcome

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["wilson_interval", "mean_interval", "grid_dimension", "sweep_dataset", "fleet_sweep_dataset", "sweep_rows"]


#: z of a two-sided 95 % normal interval (≈ 1.95996).
_Z95 = NormalDist().inv_cdf(0.975)


def wilson_interval(successes: Any, trials: Any, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval of a binomial proportion (``successes`` of ``trials``; arrays broadcast).

    ``(p̂ + z²/2n ± z sqrt(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n)`` with z the two-sided normal quantile
    of ``confidence``; NaN where ``trials`` is 0. Bounds are probabilities (dimensionless).
    """
    k = np.asarray(successes, dtype=float)
    n = np.asarray(trials, dtype=float)
    z = _Z95 if confidence == 0.95 else NormalDist().inv_cdf(0.5 + confidence / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        denom = 1 + z * z / n
        centre = (p + z * z / (2 * n)) / denom
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
        lo, hi = np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)
    bad = ~(n > 0)
    return np.where(bad, np.nan, lo), np.where(bad, np.nan, hi)


def mean_interval(per_run: Any, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over the last axis (the runs) of ``per_run`` (NaN entries left out) and its normal
    interval ``mean ± z s / sqrt(n)`` (s the sample standard deviation; the bounds equal the mean
    for one run, NaN for none); in the values' unit."""
    x = np.asarray(per_run, dtype=float)
    n = np.sum(~np.isnan(x), axis=-1).astype(float)
    z = _Z95 if confidence == 0.95 else NormalDist().inv_cdf(0.5 + confidence / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.nanmean(x, axis=-1) if x.shape[-1] else np.full(x.shape[:-1], np.nan)
        sd = np.where(n > 1, np.nanstd(x, axis=-1, ddof=1) if x.shape[-1] > 1 else 0.0, 0.0)
        half = z * sd / np.sqrt(np.maximum(n, 1.0))
    m = np.where(n > 0, m, np.nan)
    return m, m - half, m + half


def _coordinate(axis: GridAxis) -> tuple[np.ndarray, dict[str, str]]:
    """An axis's coordinate: numbers as numbers, booleans as booleans, anything else as its label."""
    if axis.numeric:
        ints = all(isinstance(v, int) for v in axis.values)
        return np.array(axis.values, dtype=np.int64 if ints else float), {}
    if all(isinstance(v, bool) for v in axis.values):
        return np.array(axis.values, dtype=bool), {}
    attrs = {} if all(isinstance(v, str) for v in axis.values) else {"values_toml": json.dumps(list(axis.values))}
    return np.array(axis.labels, dtype=object), attrs


def _grid_coordinates(axes: Sequence[GridAxis], unit_of: Any, what: str) -> dict[str, Any]:
    """One coordinate per grid axis, named by its dimension, its unit from ``unit_of(key)``."""
    import xarray as xr

    coords: dict[str, Any] = {}
    for a in axes:
        values, cattrs = _coordinate(a)
        dim = grid_dimension(a.key)
        unit = unit_of(a.key)
        coords[dim] = xr.Variable((dim,), values, {"long_name": f"{what} {a.key}", **cattrs,
                                                   **({"units": unit} if unit else {})})
    return coords


def grid_dimension(key: str) -> str:
    """The Dataset dimension of grid key ``key``: the key itself, or ``"<key> (grid)"`` when the key
    is also the name of one of the Dataset's variables or other coordinates (the scenario key
    ``on_time`` and the variable ``on_time``)."""
    reserved = set(_VARIABLES) | set(_FLEET_VARIABLES) | {"error", "mission", "mission_name", "axis", "run", "robot"}
    return f"{key} (grid)" if key in reserved else key


#: Variable name → (units, description) of the per-point figures.
_VARIABLES: dict[str, tuple[str, str]] = {
    "on_time": ("1", "probability that the global mission is completed at most `tolerance` late"),
    "on_time_low": ("1", "Wilson 95 % interval of on_time, lower bound"),
    "on_time_high": ("1", "Wilson 95 % interval of on_time, upper bound"),
    "on_time_runs": ("runs", "runs on time"),
    "missions_on_time": ("1", "per mission, probability of arriving at most `tolerance` after its nominal end"),
    "completed": ("1", "fraction of runs that completed the global mission within the horizon"),
    "runs": ("runs", "runs completed (the statistics are over these)"),
    "failed": ("runs", "runs that could not be completed (all of them at a failed point)"),
    **{
        f"lateness_{q}": ("s", f"global-mission end - nominal end, {label} across runs")
        for q, label in (("p50", "median"), ("p90", "90th percentile"), ("p99", "99th percentile"), ("max", "maximum"), ("mean", "mean"))
    },
    **{
        f"final_delay_{q}": ("s", f"delay at the end of the run, {label} across runs")
        for q, label in (("p50", "median"), ("p90", "90th percentile"), ("p99", "99th percentile"), ("max", "maximum"), ("mean", "mean"))
    },
    "m_mean": ("m, m, rad", "Table 2: mean across runs of m_i = mean |e_i| (x, y, theta)"),
    "m_std": ("m, m, rad", "Table 2: standard deviation across runs of m_i"),
    "s_mean": ("m, m, rad", "Table 2: mean across runs of s_i = std |e_i| (x, y, theta)"),
    "s_std": ("m, m, rad", "Table 2: standard deviation across runs of s_i"),
}


def sweep_dataset(
    axes: Sequence[GridAxis],
    points: Sequence[SweepPoint],
    outcomes: Sequence[PointOutcome],
    *,
    tolerance: float = ON_TIME_TOLERANCE,
    attrs: Mapping[str, Any] | None = None,
) -> xr.Dataset:
    """The sweep as an ``xarray.Dataset``: one dimension per grid axis (named by its key), plus
    ``mission`` (per-mission figures) and ``axis`` (x, y, theta of Table 2).

    Variables (units in each variable's ``units`` attribute): see :data:`_VARIABLES`, and ``error``
    (why a point failed, "" otherwise). A failed point holds NaN (0 for the run counts).
    """
    import xarray as xr

    shape = tuple(len(a.values) for a in axes)
    dims = tuple(grid_dimension(a.key) for a in axes)
    sc = points[0].scenario if points else None
    missions = [] if sc is None else [m.name for m in sc.global_mission.missions]
    m = len(missions)
    data: dict[str, np.ndarray] = {}
    for name in _VARIABLES:
        if name in ("on_time_runs", "runs", "failed"):
            data[name] = np.zeros(shape, dtype=np.int64)
        elif name == "missions_on_time":
            data[name] = np.full(shape + (m,), np.nan)
        elif name in ("m_mean", "m_std", "s_mean", "s_std"):
            data[name] = np.full(shape + (3,), np.nan)
        else:
            data[name] = np.full(shape, np.nan)
    error = np.full(shape, "", dtype=object)
    table2 = {"m_mean": "mean_abs_mean", "m_std": "mean_abs_std", "s_mean": "std_abs_mean", "s_std": "std_abs_std"}
    for point, outcome in zip(points, outcomes):
        i = point.index
        data["runs"][i] = outcome.runs
        data["failed"][i] = outcome.failed
        if outcome.summary is None:
            error[i] = outcome.reason
            continue
        s = outcome.summary
        data["on_time"][i] = s["on_time"]
        data["on_time_runs"][i] = s["on_time_runs"]
        data["completed"][i] = s["completed"]
        data["missions_on_time"][i] = s["missions_on_time"]
        for q in ("p50", "p90", "p99", "max", "mean"):
            data[f"lateness_{q}"][i] = s["lateness"][q]
            data[f"final_delay_{q}"][i] = s["final_delay"][q]
        for name, key in table2.items():
            data[name][i] = s["table2"][key]
    data["on_time_low"], data["on_time_high"] = wilson_interval(data["on_time_runs"], data["runs"])
    variables = {}
    for name, (units, text) in _VARIABLES.items():
        extra = ("mission",) if name == "missions_on_time" else ("axis",) if name in table2 else ()
        variables[name] = xr.Variable(dims + extra, data[name], {"units": units, "long_name": text})
    variables["error"] = xr.Variable(dims, error, {"long_name": "why the point failed ('' when it did not)"})
    coords = _grid_coordinates(axes, field_unit, "scenario field")
    coords["mission"] = xr.Variable(("mission",), np.arange(m), {"long_name": "mission index"})
    coords["mission_name"] = xr.Variable(("mission",), np.array(missions, dtype=object))
    coords["axis"] = xr.Variable(("axis",), np.array(["x", "y", "theta"], dtype=object))
    meta = {
        "title": "mecanum sweep",
        "scenario": "" if sc is None else sc.name,
        "grid": json.dumps({a.key: list(a.values) for a in axes}),
        "runs_per_point": int(points[0].runs) if points else 0,
        "tolerance": float(tolerance),
        "tolerance_units": "s",
        "seeds": "seed .. seed + runs - 1 of each point's scenario",
    }
    meta.update({k: (v if isinstance(v, (str, int, float)) else json.dumps(v)) for k, v in (attrs or {}).items()})
    return xr.Dataset(variables, coords=coords, attrs=meta)


def sweep_rows(ds: xr.Dataset) -> tuple[list[str], list[list[Any]]]:
    """The Dataset flat, one row per grid point (the first axis varies slowest): the axis values,
    then every variable, a per-mission or per-axis one as one column per mission (``_1``, ``_2``,
    …) or axis (``_x``, ``_y``, ``_theta``); per-run variables (a fleet sweep's) are left out."""
    grid = [d for d in ds["on_time"].dims]
    header = list(grid)
    columns: list[tuple[str, str | None, Any]] = []
    for name in ds.data_vars:
        var = ds[name]
        extra = [d for d in var.dims if d not in grid]
        if "run" in extra:  # per run (a fleet sweep): in sweep.nc only
            continue
        if not extra:
            columns.append((name, None, None))
            header.append(name)
        else:
            dim = extra[0]
            for j, c in enumerate(ds[dim].values):
                label = str(j + 1) if dim == "mission" else str(c)
                columns.append((name, dim, j))
                header.append(f"{name}_{label}")
    rows = []
    for index in product(*(range(ds.sizes[d]) for d in grid)):
        sel = dict(zip(grid, index))
        row: list[Any] = [ds[d].values[i].item() if hasattr(ds[d].values[i], "item") else ds[d].values[i] for d, i in sel.items()]
        for name, dim, j in columns:
            v = ds[name].isel(sel)
            if dim is not None:
                v = v.isel({dim: j})
            val = v.values.item() if hasattr(v.values, "item") else v.values
            row.append(val)
        rows.append(row)
    return header, rows


#: Fleet sweeps: variable name → (dimensions beyond the grid, units, description).
_FLEET_VARIABLES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "on_time": ((), "1", "probability that the global mission (every robot) is at most `tolerance` late"),
    "on_time_low": ((), "1", "Wilson 95 % interval of on_time, lower bound"),
    "on_time_high": ((), "1", "Wilson 95 % interval of on_time, upper bound"),
    "on_time_runs": ((), "runs", "runs on time"),
    "runs": ((), "runs", "runs completed (the statistics are over these)"),
    "failed": ((), "runs", "runs that could not be simulated (all of them at a failed point)"),
    **{f"lateness_{q}": ((), "s", f"global-mission lateness, {label} across runs")
       for q, label in (("p50", "median"), ("p90", "90th percentile"), ("p99", "99th percentile"), ("max", "maximum"),
                        ("mean", "mean"))},
    "robots_on_time": ((), "1", "share of the robots whose own missions ended on time, mean over runs"),
    "robots_on_time_low": ((), "1", "normal 95 % interval of robots_on_time across runs, lower bound"),
    "robots_on_time_high": ((), "1", "normal 95 % interval of robots_on_time across runs, upper bound"),
    "zone_held_mean": ((), "s", "time a robot was held at zone gates, mean over robots and runs"),
    "zone_held_mean_low": ((), "s", "normal 95 % interval of zone_held_mean across runs, lower bound"),
    "zone_held_mean_high": ((), "s", "normal 95 % interval of zone_held_mean across runs, upper bound"),
    "handoff_held_mean": ((), "s", "time a robot was held at hand-offs, mean over robots and runs"),
    "swaps_mean": ((), "swaps", "zone visits re-ordered at run time, mean over runs"),
    "collisions": ((), "runs", "runs in which two footprints overlapped"),
    "deadlocks": ((), "runs", "runs in which robots were held for ever"),
    "seed": (("run",), "1", "the run's seed"),
    "lateness": (("run",), "s", "global mission: last arrival - nominal end (a lower bound when not completed)"),
    "run_on_time": (("run",), "1", "1 when the run's global mission was on time, 0 when not"),
    "unfinished": (("run",), "robots", "robots that did not complete their missions"),
    "collision": (("run",), "1", "1 when two footprints overlapped"),
    "deadlock": (("run",), "1", "1 when robots were held for ever"),
    "swaps": (("run",), "swaps", "zone visits re-ordered at run time (reorder policy)"),
    "min_separation": (("run",), "m", "smallest centre distance of any pair"),
    "messages": (("run",), "messages", "delay messages sent"),
    "robot_lateness": (("run", "robot"), "s", "each robot: its last arrival - its nominal end"),
    "robot_on_time": (("run", "robot"), "1", "1 when the robot's own missions ended at most `tolerance` late"),
    "zone_held": (("run", "robot"), "s", "time the robot was held at zone gates (an unreleased wait: to the run's end)"),
    "handoff_held": (("run", "robot"), "s", "time the robot was held at hand-offs"),
}


def fleet_sweep_dataset(
    axes: Sequence[GridAxis],
    points: Sequence[SweepPoint],
    outcomes: Sequence[PointOutcome],
    batches: Mapping[int, Any],
    *,
    tolerance: float = ON_TIME_TOLERANCE,
    attrs: Mapping[str, Any] | None = None,
) -> xr.Dataset:
    """A fleet sweep as an ``xarray.Dataset``: one dimension per grid key, plus ``run`` (the n-th
    seed of its point: seed, seed + 1, …) and ``robot`` (names) where a variable is per run or per
    robot. ``batches`` maps a point's index to its :class:`~mecanum.fleet.results.FleetBatchResult`.
    Variables and units: see :data:`_FLEET_VARIABLES` (per-run flags as 1/0; NaN where a run could
    not be simulated or its point failed), plus ``error``."""
    import xarray as xr

    shape = tuple(len(a.values) for a in axes)
    dims = tuple(grid_dimension(a.key) for a in axes)
    runs = int(points[0].runs) if points else 0
    robots = tuple(points[0].scenario.names) if points else ()
    sizes = {"run": runs, "robot": len(robots)}
    data: dict[str, np.ndarray] = {}
    for name, (extra, _, _) in _FLEET_VARIABLES.items():
        full = shape + tuple(sizes[d] for d in extra)
        data[name] = np.zeros(full, dtype=np.int64) if name in ("on_time_runs", "runs", "failed", "collisions",
                                                                "deadlocks") else np.full(full, np.nan)
    error = np.full(shape, "", dtype=object)
    for p, (point, outcome) in enumerate(zip(points, outcomes)):
        i = point.index
        data["runs"][i], data["failed"][i] = outcome.runs, outcome.failed
        data["seed"][i] = np.arange(point.scenario.seed, point.scenario.seed + runs)
        if outcome.summary is None:
            error[i] = outcome.reason
            continue
        s = outcome.summary
        data["on_time"][i], data["on_time_runs"][i] = s["on_time"], s["on_time_runs"]
        data["collisions"][i], data["deadlocks"][i] = s["collisions"], s["deadlocks"]
        for q in ("p50", "p90", "p99", "max", "mean"):
            data[f"lateness_{q}"][i] = s["lateness"][q]
        b = batches[p]
        j = np.asarray(b.seeds, dtype=np.int64) - point.scenario.seed  # the run slot of each seed simulated
        per_run = {"lateness": b.lateness, "run_on_time": b.on_time(tolerance), "unfinished": b.unfinished,
                   "collision": b.collision, "deadlock": b.deadlock, "swaps": b.swaps,
                   "min_separation": b.min_separation, "messages": b.messages,
                   "robot_lateness": b.robot_lateness, "robot_on_time": b.robots_on_time(tolerance),
                   "zone_held": b.zone_wait, "handoff_held": b.handoff_wait}
        for name, values in per_run.items():
            data[name][i][j] = np.asarray(values, dtype=float)
    data["on_time_low"], data["on_time_high"] = wilson_interval(data["on_time_runs"], data["runs"])
    with np.errstate(invalid="ignore"):
        robots_share = np.nanmean(data["robot_on_time"], axis=-1) if robots else np.full(shape + (runs,), np.nan)
        for name, per_run in (("robots_on_time", robots_share),
                              ("zone_held_mean", np.nanmean(data["zone_held"], axis=-1) if robots else robots_share)):
            data[name], data[f"{name}_low"], data[f"{name}_high"] = mean_interval(per_run)
        data["handoff_held_mean"] = mean_interval(np.nanmean(data["handoff_held"], axis=-1) if robots else robots_share)[0]
        data["swaps_mean"] = mean_interval(data["swaps"])[0]
    variables = {name: xr.Variable(dims + extra, data[name], {"units": units, "long_name": text})
                 for name, (extra, units, text) in _FLEET_VARIABLES.items()}
    variables["error"] = xr.Variable(dims, error, {"long_name": "why the point failed ('' when it did not)"})
    coords = _grid_coordinates(axes, fleet_field_unit, "fleet file field")
    coords["run"] = xr.Variable(("run",), np.arange(runs), {"long_name": "run: the n-th seed of its point"})
    coords["robot"] = xr.Variable(("robot",), np.array(robots, dtype=object), {"long_name": "robot name"})
    meta = {
        "title": "mecanum sweep (fleet)",
        "scenario": points[0].scenario.name if points else "",
        "fleet": 1,
        "grid": json.dumps({a.key: list(a.values) for a in axes}),
        "runs_per_point": runs,
        "tolerance": float(tolerance),
        "tolerance_units": "s",
        "seeds": "seed .. seed + runs - 1 of each point's fleet",
    }
    meta.update({k: (v if isinstance(v, (str, int, float)) else json.dumps(v)) for k, v in (attrs or {}).items()})
    return xr.Dataset(variables, coords=coords, attrs=meta)
