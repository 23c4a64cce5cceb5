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

import copy
import hashlib
import json
import os
import re
import tomllib
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from itertools import product
from pathlib import Path
from statistics import NormalDist
from typing import TYPE_CHECKING, Any

import numpy as np

from mecanum.model.metrics import ON_TIME_TOLERANCE
from mecanum.scenario.files import dump_scenario
from mecanum.scenario.problems import ScenarioError, seed_problems
from mecanum.scenario.schema import field_unit, parse_scenario
from mecanum.scenario.spec import Scenario
from mecanum.sim.results import BatchResult, RunFailure

if TYPE_CHECKING:
    import xarray as xr
    from distributed import Client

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
    "scenario_document",
    "apply_point",
    "expand_grid",
    "plan_tasks",
    "run_block",
    "concat_batches",
    "save_point",
    "load_point",
    "summarize_point",
    "pending",
    "run_sweep",
    "wilson_interval",
    "sweep_dataset",
    "sweep_rows",
    "warm_worker",
]

#: Folder inside ``--out`` holding one finished point per file (``<digest>.npz``), for resuming.
CACHE_FOLDER = "sweep-points"
#: Runs per Dask task by default.
DEFAULT_BLOCK = 250
#: Runs the compiled loop advances together inside a task (``mecanum montecarlo`` uses the same).
_ENGINE_BLOCK = 64
#: Bumped when the cache file's content changes; part of every point's digest.
_CACHE_FORMAT = 1
#: Other spellings of a key.
_ALIASES = {"estimator.kind": "estimator"}
#: Setting one of these keys removes the other (a scenario gives one or the other).
_EXCLUSIVE = {"rate": "rates", "rates": "rate"}
_KEY = re.compile(r"^[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*$")
_BARE = re.compile(r"^[A-Za-z0-9_+\-.]+$")
_PART = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")


# --- the grid --------------------------------------------------------------------------------


def value_label(value: Any) -> str:
    """A grid value as short text: numbers as Python prints them, strings bare, lists as TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_label(v) for v in value) + "]"
    return json.dumps(value, default=str)


@dataclass(frozen=True, slots=True)
class GridAxis:
    """One axis of the grid: a scenario field path and the values it takes (their units are the
    field's own: m/s for ``robot.v_max``, 1/s for ``random_obstacles.rate``, rad/s for poles …)."""

    key: str
    values: tuple[Any, ...]

    @property
    def labels(self) -> tuple[str, ...]:
        """The values as text (see :func:`value_label`)."""
        return tuple(value_label(v) for v in self.values)

    @property
    def numeric(self) -> bool:
        """Whether every value is a number (int or float, not bool)."""
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


def split_values(text: str) -> list[str]:
    """``V1,V2,…`` split at the commas outside brackets and quotes."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote and text[i - 1] != "\\":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def parse_value(text: str) -> Any:
    """One grid value: a TOML value (``1.5``, ``"x"``, ``[-2, -2, -20]``, ``true``), or a bare word
    (``catch-up``) taken as a string. Raises ``ValueError`` for anything else."""
    s = text.strip()
    if not s:
        raise ValueError("empty value")
    try:
        return tomllib.loads(f"v = {s}")["v"]
    except tomllib.TOMLDecodeError:
        if _BARE.match(s):
            return s
        raise ValueError(f"not a TOML value: {s!r}") from None


def parse_grid(option: str) -> GridAxis:
    """A ``--grid KEY=V1,V2,…`` option as a :class:`GridAxis`; :class:`ScenarioError` naming the key
    (one problem per line) when it cannot be read."""
    key, sep, rest = option.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError([f"--grid {option!r}: expected KEY=V1,V2,... (e.g. robot.v_max=1.2,1.8)"])
    key = _ALIASES.get(key, key)
    if not _KEY.match(key):
        raise ScenarioError([f"{key}: --grid key must be a field path like robot.v_max or missions[1].duration"])
    problems, values = [], []
    for i, part in enumerate(split_values(rest)):
        try:
            values.append(parse_value(part))
        except ValueError as exc:
            problems.append(f"{key}: --grid value {i + 1}: {exc}")
    labels = [value_label(v) for v in values]
    same = [repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else lb  # 1 and 1.0 are one value
            for v, lb in zip(values, labels)]
    for k in sorted({k for k in same if same.count(k) > 1}):
        given = [lb for lb, x in zip(labels, same) if x == k]
        problems.append(f"{key}: --grid value {given[0]} given more than once"
                        + (f" (as {', '.join(given)})" if len(set(given)) > 1 else ""))
    if problems:
        raise ScenarioError(problems)
    return GridAxis(key, tuple(values))


def scenario_document(scenario: Scenario) -> dict[str, Any]:
    """The scenario as the document a file would hold (the canonical form of :func:`dump_scenario`)."""
    return tomllib.loads(dump_scenario(scenario))


def _parts(key: str) -> list[str | int]:
    return [name if name else int(index) for name, index in _PART.findall(key)]


def _set(doc: dict[str, Any], key: str, value: Any) -> None:
    """Set the field path ``key`` of ``doc`` to ``value`` (creating missing tables)."""
    parts = _parts(key)
    node: Any = doc
    for depth, part in enumerate(parts[:-1]):
        where = key if depth == 0 else "".join(
            (f"[{p}]" if isinstance(p, int) else ("." if i else "") + p) for i, p in enumerate(parts[: depth + 1])
        )
        nxt = parts[depth + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                size = len(node) if isinstance(node, list) else 0
                raise ScenarioError([f"{key}: there is no item [{part}] ({size} given)"])
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise ScenarioError([f"{key}: {where} is not a table"])
        if part not in node:
            node[part] = [] if isinstance(nxt, int) else {}
        node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ScenarioError([f"{key}: there is no item [{last}]"])
        node[last] = value
        return
    if not isinstance(node, dict):
        raise ScenarioError([f"{key}: the field above it is not a table"])
    node[last] = value
    for mine, other in (("_deg", "_rad"), ("_rad", "_deg")):
        if last.endswith(mine):
            node.pop(last[: -len(mine)] + other, None)
    if last in _EXCLUSIVE:
        node.pop(_EXCLUSIVE[last], None)


def apply_point(scenario: Scenario | Mapping[str, Any], assignments: Mapping[str, Any], source: str = "") -> Scenario:
    """The scenario with the field paths of ``assignments`` set, validated as a file is.

    ``scenario`` is a :class:`Scenario` or its document (:func:`scenario_document`). Setting an angle
    ``X_deg`` drops ``X_rad`` (and the reverse), ``random_obstacles.rate`` drops ``rates``. Raises
    :class:`ScenarioError` with one problem per offending field.
    """
    doc = copy.deepcopy(dict(scenario) if isinstance(scenario, Mapping) else scenario_document(scenario))
    for key, value in assignments.items():
        _set(doc, _ALIASES.get(key, key), value)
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
    scenario : Scenario
        The point's scenario (validated); its ``policy`` is the runs' policy.
    runs : int
        Runs (seeds ``scenario.seed`` … ``scenario.seed + runs − 1``).
    digest : str
        SHA-256 of the point's canonical scenario document and seeds: the name of its cache file.
    """

    index: tuple[int, ...]
    values: tuple[Any, ...]
    scenario: Scenario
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
    if runs < 1:
        raise ScenarioError([f"--runs: must be >= 1, got {runs}"])
    keys = [a.key for a in axes]
    problems = [f"{k}: --grid given more than once" for k in sorted({k for k in keys if keys.count(k) > 1})]
    problems += [f"{a.key}: --grid needs at least one value" for a in axes if not a.values]
    if problems:
        raise ScenarioError(problems)
    doc = scenario_document(scenario)
    points: list[SweepPoint] = []
    found: dict[str, list[str]] = {}
    for index in product(*(range(len(a.values)) for a in axes)):
        values = tuple(a.values[i] for a, i in zip(axes, index))
        assignments = dict(zip(keys, values))
        label = " ".join(f"{k}={value_label(v)}" for k, v in assignments.items())
        try:
            sc = apply_point(doc, assignments)
        except ScenarioError as exc:
            for problem in exc.problems:
                found.setdefault(problem, []).append(label)
            continue
        for problem in seed_problems(sc.seed, runs, ("seed", "--runs")):  # every point's own seeds
            found.setdefault(problem, []).append(label)
        points.append(SweepPoint(index, values, sc, runs, _digest(sc, runs)))
    if found:
        lines = []
        for problem, labels in found.items():
            more = f" and {len(labels) - 1} more" if len(labels) > 1 else ""
            lines.append(f"{problem} (grid point {labels[0]}{more})")
        raise ScenarioError(lines)
    return points


# --- tasks -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SweepTask:
    """A block of runs of one grid point: one Dask task.

    ``key`` is unique per (point, block): Dask would merge two tasks with one key.
    """

    point: int
    block: int
    seeds: tuple[int, ...]
    key: str


def plan_tasks(points: Sequence[SweepPoint], block: int = DEFAULT_BLOCK) -> list[SweepTask]:
    """The tasks of ``points``: their seeds in blocks of at most ``block`` runs, in order."""
    if block < 1:
        raise ValueError(f"block: must be >= 1, got {block}")
    tasks = []
    for p, point in enumerate(points):
        seeds = list(point.seeds)
        for b, start in enumerate(range(0, len(seeds), block)):
            key = f"mecanum-sweep-{point.digest[:16]}-p{p}-b{b}"
            tasks.append(SweepTask(p, b, tuple(seeds[start : start + block]), key))
    return tasks


@dataclass(frozen=True, slots=True)
class _BlockError:
    """A block that raised (a ScenarioError or another error at run time): its reason."""

    reason: str


def run_block(scenario: Scenario, seeds: Sequence[int]) -> BatchResult | _BlockError:
    """Simulate one block of runs (the Dask task): ``simulate_batch(scenario, seeds)`` with the
    scenario's policy, one thread, as ``mecanum montecarlo`` calls it. An error raised by the
    scenario (``ScenarioError``, ``ValueError``) comes back as its reason instead of a traceback."""
    from mecanum.sim.simulate import simulate_batch

    try:
        return simulate_batch(scenario, list(seeds), policy=scenario.policy, workers=1, block=_ENGINE_BLOCK)
    except (ScenarioError, ValueError) as exc:
        return _BlockError(f"{type(exc).__name__}: {exc}")


def warm_worker(scenarios: Sequence[Scenario]) -> int:
    """Load the compiled loop (numba's on-disk cache) in this process by simulating a few samples of
    each scenario; returns how many warmed. Errors are left to the real tasks to report."""
    from mecanum.sim.simulate import simulate_batch

    done = 0
    for sc in scenarios:
        short = sc.with_changes(horizon=20 * sc.controller.sample_time)
        try:
            simulate_batch(short, [sc.seed], policy=sc.policy, workers=1, block=1)
            done += 1
        except Exception:  # noqa: BLE001 - a warm-up only
            pass
    return done


def _kinds(points: Sequence[SweepPoint]) -> list[Scenario]:
    """One scenario per distinct kind of compiled loop the points need (estimator, profile, wheel limit,
    random obstacles, geometric obstacles, policy)."""
    seen: dict[tuple[object, ...], Scenario] = {}
    for p in points:
        sc = p.scenario
        kind = (
            sc.estimator.kind,
            sc.limits.jerk_limited,
            sc.geometry.max_wheel_speed is None,
            sc.random_obstacles is None,
            tuple(type(o).__name__ for o in sc.obstacles),
            sc.policy,
            sc.actuation,
        )
        seen.setdefault(kind, sc)
    return list(seen.values())


_ARRAYS = tuple(f.name for f in fields(BatchResult) if f.name not in ("scenario", "policy", "nominal_ends", "runs", "failures"))


def concat_batches(batches: Sequence[BatchResult]) -> BatchResult:
    """The blocks of one point as one :class:`BatchResult` (runs in the order given)."""
    if not batches:
        raise ValueError("need at least one batch")
    first = batches[0]
    arrays = {name: np.concatenate([getattr(b, name) for b in batches]) for name in _ARRAYS}
    return replace(first, **arrays, runs=None, failures=tuple(f for b in batches for f in b.failures))


# --- the point files (resume) ----------------------------------------------------------------


def save_point(path: str | Path, batch: BatchResult, digest: str) -> Path:
    """Write a point's per-run arrays and failures to ``path`` (``.npz``), atomically."""
    target = Path(path)
    doc = {"digest": digest, "format": _CACHE_FORMAT, "failures": [[f.seed, f.reason] for f in batch.failures]}
    arrays = {name: getattr(batch, name) for name in _ARRAYS}
    tmp = target.parent / f".{target.name}.{os.urandom(6).hex()}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as for open()
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, nominal_ends=batch.nominal_ends, meta=np.array(json.dumps(doc)), **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def load_point(path: str | Path, scenario: Scenario, digest: str | None = None) -> BatchResult | None:
    """The :class:`BatchResult` saved by :func:`save_point` for the point of ``scenario``, or None
    when the file is missing, unreadable or belongs to another point (``digest``)."""
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != _CACHE_FORMAT or (digest is not None and meta.get("digest") != digest):
                return None
            arrays = {name: data[name] for name in _ARRAYS}
            nominal = data["nominal_ends"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError):
        return None  # damaged (truncated, empty, not a zip): recomputed
    failures = tuple(RunFailure(int(s), str(r)) for s, r in meta["failures"])
    return BatchResult(scenario=scenario, policy=scenario.policy, nominal_ends=nominal, failures=failures, **arrays)


# --- running ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PointOutcome:
    """What one grid point gave.

    Attributes
    ----------
    point : int
        Index into the points list.
    summary : dict or None
        :meth:`BatchResult.summary` of the runs completed, plus ``on_time_runs`` (how many were on
        time); None when the point failed.
    runs : int
        Runs completed.
    failed : int
        Runs that could not be completed (all of them when the point failed).
    reason : str
        Why the point failed, or why its first failed run did ("" when none).
    resumed : bool
        Whether it was read back from its point file instead of simulated.
    """

    point: int
    summary: dict[str, Any] | None
    runs: int
    failed: int
    reason: str
    resumed: bool = False

    @property
    def ok(self) -> bool:
        """Whether at least one run of the point completed."""
        return self.summary is not None


def summarize_point(point: int, batch: BatchResult, requested: int, tolerance: float, resumed: bool = False) -> PointOutcome:
    """A point's :class:`PointOutcome` from its runs (``tolerance`` in s)."""
    first = batch.failures[0] if batch.failures else None
    reason = f"seed {first.seed}: {first.reason}" if first is not None else ""
    if len(batch) == 0:
        return PointOutcome(point, None, 0, requested, f"every run failed; the first: {reason}", resumed)
    summary = dict(batch.summary(tolerance))
    summary["on_time_runs"] = int(np.count_nonzero(batch.on_time(tolerance)))
    return PointOutcome(point, summary, len(batch), len(batch.failures), reason, resumed)


def pending(points: Sequence[SweepPoint], cache: str | Path | None) -> list[int]:
    """Indices of the points whose file is not (validly) in the ``cache`` folder."""
    if cache is None:
        return list(range(len(points)))
    folder = Path(cache)
    return [
        p for p, point in enumerate(points)
        if load_point(folder / f"{point.digest}.npz", point.scenario, point.digest) is None
    ]


def run_sweep(
    points: Sequence[SweepPoint],
    client: Client | None,
    *,
    block: int = DEFAULT_BLOCK,
    tolerance: float = ON_TIME_TOLERANCE,
    cache: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_point: Callable[[PointOutcome], None] | None = None,
    keep: bool = False,
    warm: Callable[[Sequence[Scenario]], object] | None = warm_worker,
) -> tuple[list[PointOutcome], dict[int, BatchResult]]:
    """Run every point's blocks on the Dask ``client``; returns one outcome per point (in order) and,
    with ``keep``, each successful point's :class:`BatchResult`.

    Results are gathered as they complete and aggregated per point, so the client holds at most
    the blocks of the points still running. With ``cache`` (a folder), a point whose file
    ``<digest>.npz`` is there is read back instead of simulated, and each finished point is written
    there (also a point whose every run failed; not one whose task raised, which a rerun retries).
    ``progress(done, total)`` counts tasks; ``on_point`` is called as each point finishes. ``warm``
    runs once on every worker before the tasks (``client.run``) with one scenario per kind of
    compiled loop the points need (default :func:`warm_worker`; None: no warm-up).
    """
    from distributed import as_completed

    folder = None if cache is None else Path(cache)
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    tasks = plan_tasks(points, block)
    per_point = [sum(1 for t in tasks if t.point == p) for p in range(len(points))]
    outcomes: dict[int, PointOutcome] = {}
    kept: dict[int, BatchResult] = {}
    done = 0

    def finish(outcome: PointOutcome, batch: BatchResult | None) -> None:
        outcomes[outcome.point] = outcome
        if keep and batch is not None and outcome.ok:
            kept[outcome.point] = batch
        if on_point is not None:
            on_point(outcome)

    todo = []
    for p, point in enumerate(points):
        batch = None if folder is None else load_point(folder / f"{point.digest}.npz", point.scenario, point.digest)
        if batch is not None:
            finish(summarize_point(p, batch, point.runs, tolerance, resumed=True), batch)
            done += per_point[p]
        else:
            todo.append(p)
    if progress is not None:
        progress(done, len(tasks))
    if todo:
        if client is None:
            raise ValueError("client: needed, some points are not in the cache")
        todo_set = set(todo)
        if warm is not None:
            client.run(warm, _kinds([points[p] for p in todo]))
        submitted = []
        for t in tasks:
            if t.point in todo_set:
                fut = client.submit(run_block, points[t.point].scenario, t.seeds, key=t.key, pure=False, retries=0)
                submitted.append((fut, t))
        by_key = {fut.key: t for fut, t in submitted}
        parts: dict[int, dict[int, BatchResult | _BlockError]] = {p: {} for p in todo}
        for fut in as_completed([fut for fut, _ in submitted]):
            t = by_key[fut.key]
            try:
                res: BatchResult | _BlockError = fut.result()
            except Exception as exc:  # noqa: BLE001 - a task that raised fails its point, the sweep goes on
                res = _BlockError(f"{type(exc).__name__}: {exc}")
            fut.release()
            parts[t.point][t.block] = res
            done += 1
            if progress is not None:
                progress(done, len(tasks))
            if len(parts[t.point]) == per_point[t.point]:
                blocks = [parts[t.point][b] for b in range(per_point[t.point])]
                del parts[t.point]
                point = points[t.point]
                errors = [b for b in blocks if isinstance(b, _BlockError)]
                if errors:
                    finish(PointOutcome(t.point, None, 0, point.runs, errors[0].reason), None)
                    continue
                batch = concat_batches(blocks)  # type: ignore[arg-type]
                if folder is not None:
                    save_point(folder / f"{point.digest}.npz", batch, point.digest)
                finish(summarize_point(t.point, batch, point.runs, tolerance), batch)
    return [outcomes[p] for p in range(len(points))], kept



# --- the Dataset -----------------------------------------------------------------------------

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


def _coordinate(axis: GridAxis) -> tuple[np.ndarray, dict[str, str]]:
    """An axis's coordinate: numbers as numbers, booleans as booleans, anything else as its label."""
    if axis.numeric:
        ints = all(isinstance(v, int) for v in axis.values)
        return np.array(axis.values, dtype=np.int64 if ints else float), {}
    if all(isinstance(v, bool) for v in axis.values):
        return np.array(axis.values, dtype=bool), {}
    attrs = {} if all(isinstance(v, str) for v in axis.values) else {"values_toml": json.dumps(list(axis.values))}
    return np.array(axis.labels, dtype=object), attrs


def grid_dimension(key: str) -> str:
    """The Dataset dimension of grid key ``key``: the key itself, or ``"<key> (grid)"`` when the key
    is also the name of one of the Dataset's variables or other coordinates (the scenario key
    ``on_time`` and the variable ``on_time``)."""
    reserved = set(_VARIABLES) | {"error", "mission", "mission_name", "axis"}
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
    coords: dict[str, Any] = {}
    for a in axes:
        values, cattrs = _coordinate(a)
        dim = grid_dimension(a.key)
        unit = field_unit(a.key)
        coords[dim] = xr.Variable((dim,), values, {"long_name": f"scenario field {a.key}", **cattrs,
                                                   **({"units": unit} if unit else {})})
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
    …) or axis (``_x``, ``_y``, ``_theta``)."""
    grid = [d for d in ds["on_time"].dims]
    header = list(grid)
    columns: list[tuple[str, str | None, Any]] = []
    for name in ds.data_vars:
        var = ds[name]
        extra = [d for d in var.dims if d not in grid]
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
