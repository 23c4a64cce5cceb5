"""Running a sweep on Dask: one task per (point, block of seeds), results gathered as they complete
and aggregated per point, each finished point saved to its resume file."""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mecanum.model.metrics import ON_TIME_TOLERANCE
from mecanum.scenario.problems import ScenarioError
from mecanum.scenario.spec import Scenario
from mecanum.fleet.results import FleetBatchResult
from mecanum.fleet.scenario import FleetScenario
from mecanum.sim.results import BatchResult, RunFailure
from mecanum.sweep.fleet import fleet_arrays, fleet_batch, fleet_digest, fleet_summary, run_fleet_block, warm_fleet
from mecanum.sweep.points import _CACHE_FORMAT, SweepPoint, _digest

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["SweepTask", "PointOutcome", "CACHE_FOLDER", "DEFAULT_BLOCK", "point_digest", "plan_tasks", "run_block", "concat_batches",
           "save_point", "load_point", "summarize_point", "pending", "run_sweep", "warm_worker"]

#: Folder inside ``--out`` holding one finished point per file (``<digest>.npz``), for resuming.
CACHE_FOLDER = "sweep-points"
#: Runs per Dask task by default.
DEFAULT_BLOCK = 250
#: Runs the compiled loop advances together inside a task (``mecanum montecarlo`` uses the same).
_ENGINE_BLOCK = 64


@dataclass(frozen=True, slots=True)
class SweepTask:
    """A block of runs of one grid point: one Dask task.

    ``key`` is unique per (point, block): Dask would merge two tasks with one key.
    """

    point: int
    block: int
    seeds: tuple[int, ...]
    key: str


def point_digest(scenario: Scenario | FleetScenario, runs: int) -> str:
    """The digest of ``runs`` runs of a scenario or a fleet: its resume file's name, its tasks' keys."""
    return fleet_digest(scenario, runs) if isinstance(scenario, FleetScenario) else _digest(scenario, runs)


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


def run_block(scenario: Scenario | FleetScenario, seeds: Sequence[int]) -> BatchResult | FleetBatchResult | _BlockError:
    """Simulate one block of runs (the Dask task): ``simulate_batch(scenario, seeds)`` with the
    scenario's policy, one thread, as ``mecanum montecarlo`` calls it (a fleet:
    :func:`~mecanum.sweep.fleet.run_fleet_block`). An error raised by the scenario
    (``ScenarioError``, ``ValueError``) comes back as its reason instead of a traceback."""
    from mecanum.sim.simulate import simulate_batch

    try:
        if isinstance(scenario, FleetScenario):
            return run_fleet_block(scenario, seeds)
        return simulate_batch(scenario, list(seeds), policy=scenario.policy, workers=1, block=_ENGINE_BLOCK)
    except (ScenarioError, ValueError) as exc:
        return _BlockError(f"{type(exc).__name__}: {exc}")


def warm_worker(scenarios: Sequence[Scenario | FleetScenario]) -> int:
    """Load the compiled loop (numba's on-disk cache) in this process by simulating a few samples of
    each scenario; returns how many warmed. Errors are left to the real tasks to report."""
    from mecanum.sim.simulate import simulate_batch

    fleets = [sc for sc in scenarios if isinstance(sc, FleetScenario)]
    done = warm_fleet(fleets) if fleets else 0
    for sc in scenarios:
        if isinstance(sc, FleetScenario):
            continue
        short = sc.with_changes(horizon=20 * sc.controller.sample_time)
        try:
            simulate_batch(short, [sc.seed], policy=sc.policy, workers=1, block=1)
            done += 1
        except Exception:  # noqa: BLE001 - a warm-up only
            pass
    return done


def _kinds(points: Sequence[SweepPoint]) -> list[Scenario | FleetScenario]:
    """One scenario per distinct kind of compiled loop the points need (estimator, profile, wheel limit,
    random obstacles, geometric obstacles, policy)."""
    seen: dict[tuple[object, ...], Scenario | FleetScenario] = {}
    for p in points:
        sc = p.scenario
        if isinstance(sc, FleetScenario):  # its robots' loops: the first fleet of each policy warms them
            seen.setdefault(("fleet", sc.policy), sc)
            continue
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


def concat_batches(batches: Sequence[BatchResult] | Sequence[FleetBatchResult]) -> BatchResult | FleetBatchResult:
    """The blocks of one point as one :class:`BatchResult` (or :class:`FleetBatchResult`; runs in
    the order given)."""
    if not batches:
        raise ValueError("need at least one batch")
    first = batches[0]
    if isinstance(first, FleetBatchResult):
        return FleetBatchResult.concat(batches)  # type: ignore[arg-type]
    arrays = {name: np.concatenate([getattr(b, name) for b in batches]) for name in _ARRAYS}
    return replace(first, **arrays, runs=None, failures=tuple(f for b in batches for f in b.failures))


# --- the point files (resume) ----------------------------------------------------------------


def save_point(path: str | Path, batch: BatchResult | FleetBatchResult, digest: str) -> Path:
    """Write a point's per-run arrays and failures to ``path`` (``.npz``), atomically."""
    target = Path(path)
    doc = {"digest": digest, "format": _CACHE_FORMAT, "failures": [[f.seed, f.reason] for f in batch.failures]}
    if isinstance(batch, FleetBatchResult):
        arrays = {**fleet_arrays(batch), "nominal_ends": np.zeros(0)}
    else:
        arrays = {name: getattr(batch, name) for name in _ARRAYS} | {"nominal_ends": batch.nominal_ends}
    tmp = target.parent / f".{target.name}.{os.urandom(6).hex()}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as for open()
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(doc)), **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def load_point(path: str | Path, scenario: Scenario | FleetScenario,
               digest: str | None = None) -> BatchResult | FleetBatchResult | None:
    """The batch saved by :func:`save_point` for the point of ``scenario`` (a
    :class:`FleetBatchResult` for a fleet), or None when the file is missing, unreadable or belongs
    to another point (``digest``)."""
    fleet = isinstance(scenario, FleetScenario)
    names = FleetBatchResult.ARRAYS if fleet else _ARRAYS
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != _CACHE_FORMAT or (digest is not None and meta.get("digest") != digest):
                return None
            arrays = {name: data[name] for name in names}
            nominal = data["nominal_ends"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError):
        return None  # damaged (truncated, empty, not a zip): recomputed
    if isinstance(scenario, FleetScenario):
        return fleet_batch(scenario, arrays, meta["failures"])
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
        time) — for a fleet :func:`~mecanum.sweep.fleet.fleet_summary`; None when the point failed.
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


def summarize_point(point: int, batch: BatchResult | FleetBatchResult, requested: int, tolerance: float, resumed: bool = False) -> PointOutcome:
    """A point's :class:`PointOutcome` from its runs (``tolerance`` in s)."""
    first = batch.failures[0] if batch.failures else None
    reason = f"seed {first.seed}: {first.reason}" if first is not None else ""
    if len(batch) == 0:
        return PointOutcome(point, None, 0, requested, f"every run failed; the first: {reason}", resumed)
    if isinstance(batch, FleetBatchResult):
        summary = fleet_summary(batch, tolerance)
    else:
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
    with ``keep``, each point's batch (:class:`BatchResult` or :class:`FleetBatchResult`; also one
    whose every run failed, not a point whose task raised).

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
        if keep and batch is not None:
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
