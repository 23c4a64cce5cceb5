"""What a fleet run returns: typed result objects (the report layer reads only these).

* :class:`FleetResult` — one fleet run: a :class:`~mecanum.sim.results.SimulationResult` per robot,
  the zone visits (:class:`ZoneRecord`, :class:`ZoneVisit`), the waits at dependencies
  (:class:`Wait`), the delay messages (:class:`Message`), the separation and what failed;
* :class:`FleetBatchResult` — the figures of many fleet runs, one row per run.

Times in s, distances in m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mecanum.fleet.scenario import FleetScenario
from mecanum.model.metrics import ON_TIME_TOLERANCE, on_time
from mecanum.sim.results import RunFailure, SimulationResult

#: What a robot waited at (:attr:`Wait.kind`).
WaitKind = Literal["zone", "hand-off"]

__all__ = ["WaitKind", "ZoneVisit", "ZoneRecord", "Wait", "Message", "Swap", "COORDINATION_TOL", "FleetResult", "FleetBatchResult"]

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ZoneVisit:
    """One robot's visit of an exclusive zone, as it happened.

    Attributes
    ----------
    robot : str
    s_enter, s_exit : float
        Progress along the robot's path over which it holds the zone (m).
    enter, exit : float
        When its reference reached ``s_enter`` (first time) and left ``s_exit`` (last time), s;
        NaN when it never did within the run, ``inf`` for an exit of a robot that ends its route
        inside the zone.
    nominal_enter, nominal_exit : float
        The same in the nominal schedule (s).
    """

    robot: str
    s_enter: float
    s_exit: float
    enter: float
    exit: float
    nominal_enter: float
    nominal_exit: float


@dataclass(frozen=True, slots=True)
class ZoneRecord:
    """An exclusive zone and its visits in the graph's order (the nominal order, unless the
    ``reorder`` policy swapped visits: then the order they were granted in).

    Attributes
    ----------
    name : str
    visits : tuple of ZoneVisit
    sources : tuple of str
        The user zones merged into it (empty for a zone found from the paths only).
    """

    name: str
    visits: tuple[ZoneVisit, ...]
    sources: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Wait:
    """A robot held at a dependency (its reference stopped before it) because a predecessor had
    not happened.

    Attributes
    ----------
    robot : str
    gate : str
        The event it waited to do (a graph label, e.g. ``"zone 2 enter (B)"``, ``"B.mission 2 start"``).
    waits_for : tuple of str
        The robots whose events it waited for.
    since, until : float
        When it started to brake for the gate, and when the gate opened (s; NaN if never).
    kind : {"zone", "hand-off"}
        What the gate is: a zone's entry, or the start of one of the robot's missions that waits
        for another robot's arrival.
    """

    robot: str
    gate: str
    waits_for: tuple[str, ...]
    since: float
    until: float
    kind: WaitKind = "zone"


@dataclass(frozen=True, slots=True)
class Message:
    """A delay message: at ``time`` (s), ``robot`` predicts it will be ``delay`` (s) late at
    ``event`` (a graph label); ``delivered`` is when the others receive it (s; NaN when lost)."""

    time: float
    robot: str
    delay: float
    event: str
    delivered: float


@dataclass(frozen=True, slots=True)
class Swap:
    """Two visits of a zone re-ordered at run time (``reorder`` policy): at ``time`` (s), ``first``
    was granted ``zone`` ahead of ``then``, who was predicted to come too late to make it wait;
    ``predicted_gain`` (s) is the wait ``first`` was spared, as predicted then."""

    time: float
    zone: str
    first: str
    then: str
    predicted_gain: float


#: Rounding (m) allowed in the references' clearance before it counts as a coordination failure.
COORDINATION_TOL = 1e-6


@dataclass(frozen=True, slots=True)
class FleetResult:
    """One fleet run.

    Attributes
    ----------
    scenario : FleetScenario
        The fleet as run (its ``seed`` and ``policy`` those of the run).
    policy : {"none", "independent", "shared", "reorder"}
    runs : tuple of SimulationResult
        One per robot, in the fleet's order: its samples, its events (waits at dependencies appear
        as blockages named by their gate), its figures. ``runs[i].scenario`` is robot i's own resolved
        scenario.
    zones : tuple of ZoneRecord
        Each zone's visits in the order they were granted (the nominal order unless ``swaps``
        changed it).
    waits : tuple of Wait
    messages : tuple of Message
    footprint_radius : tuple of float
        Per robot (m).
    min_separation : float
        Smallest centre-to-centre distance of any two robots at any common sample (m); inf for one robot.
    min_separation_at : tuple
        ``(time in s, robot a, robot b)`` where it was reached (``(nan, "", "")`` for one robot).
    min_clearance : float
        Smallest d − r_a − r_b over pairs and samples (m): negative when two footprints overlapped.
    nominal_end : float
        The global mission's nominal end: the latest robot's (s).
    reference_clearance : float
        Smallest d − (r_a + r_b + margin) of the robots' *references* over pairs and samples (m):
        ≥ 0 when the gates kept the zones exclusive (up to rounding); negative, a coordination
        failure — a collision of the robots with it is not the tracking error's doing.
    deadlock : tuple of str
        Robots held for ever at a gate by robots held in turn (a failure of the run; never for a
        fleet ``validate`` accepts).
    unfinished : tuple of (str, str)
        ``(robot, reason)`` per robot that did not complete its missions: its run ended at its
        horizon or the sample budget, it was held by such a run, or a deadlock.
    swaps : tuple of Swap
        The zone visits re-ordered at run time (``reorder`` policy), in time order.
    """

    scenario: FleetScenario
    policy: str
    runs: tuple[SimulationResult, ...]
    zones: tuple[ZoneRecord, ...]
    waits: tuple[Wait, ...]
    messages: tuple[Message, ...]
    footprint_radius: tuple[float, ...]
    min_separation: float
    min_separation_at: tuple[float, str, str]
    nominal_end: float
    min_clearance: float = math.inf
    reference_clearance: float = math.inf
    deadlock: tuple[str, ...] = ()
    unfinished: tuple[tuple[str, str], ...] = ()
    swaps: tuple[Swap, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """The robots' names, in order."""
        return self.scenario.names

    @property
    def collided(self) -> bool:
        """Whether two robots' footprints overlapped at some sample (centre distance < r_a + r_b)."""
        return len(self.runs) > 1 and self.min_clearance < 0.0

    @property
    def failures(self) -> tuple[str, ...]:
        """What makes the run a failure, one line each (empty when none): a deadlock (the robots,
        their gates and since when), a collision (the robots, the time, the overlap and its cause)."""
        out = [f"{name}: {why}" for name, why in self.unfinished if name in self.deadlock]
        if self.collided:
            t, a, b = self.min_separation_at
            cause = ("their references came closer than the zones allow: a coordination failure"
                     if self.reference_clearance < -COORDINATION_TOL else
                     "their references stayed apart: the tracking error exceeded the zone margin (raise [fleet] margin)")
            out.append(f"collision: the footprints of {a} and {b} overlapped by {-self.min_clearance:.3f} m at "
                       f"t = {t:.2f} s; {cause}")
        return tuple(out)

    def time_held(self, kind: WaitKind | None = None) -> dict[str, float]:
        """Per robot, the total time (s) it was held at its gates — zones, hand-offs or both (``kind``
        None) — a wait never released counted to the end of the robot's run."""
        out = {n: 0.0 for n in self.names}
        for w in self.waits:
            if kind is None or w.kind == kind:
                end = w.until if math.isfinite(w.until) else float(self.robot(w.robot).time[-1])
                out[w.robot] += max(end - w.since, 0.0)
        return out

    @property
    def unreleased(self) -> int:
        """How many waits were never released (each counted to the end of its robot's run)."""
        return sum(not math.isfinite(w.until) for w in self.waits)

    def robot(self, name: str) -> SimulationResult:
        """The run of the robot named ``name``."""
        return self.runs[self.names.index(name)]

    @property
    def completed(self) -> bool:
        """Whether every robot completed its missions."""
        return all(r.completed for r in self.runs)

    @property
    def arrival_time(self) -> float:
        """When the last robot's reference reached its last goal (s); NaN if one never did."""
        ends = [r.outcome.arrival_times[-1] for r in self.runs]
        return float(max(ends)) if all(np.isfinite(ends)) else float("nan")

    @property
    def lateness(self) -> float:
        """Global mission: arrival − nominal end (s), or for an uncompleted fleet the lower bound of
        its latest robot; may be negative when every robot is early."""
        if self.completed:
            return self.arrival_time - self.nominal_end
        return max(r.outcome.lateness + r.outcome.nominal_ends[-1] for r in self.runs) - self.nominal_end

    def on_time(self, tolerance: float = ON_TIME_TOLERANCE, basis: str | None = None) -> bool:
        """Whether the global mission is on time (the package's one rule): its last arrival at most
        ``tolerance`` (s) after its nominal end, each robot's arrival judged on ``basis``
        ("reference" or "robot", as :meth:`SimulationResult.on_time`; default each robot's own
        scenario's ``on_time_basis``)."""
        bases = [r.scenario.on_time_basis if basis is None else basis for r in self.runs]
        if all(b == "reference" for b in bases):
            return bool(on_time(self.completed, self.lateness, tolerance))
        ends = [r.outcome.robot_arrival_times[-1] if b == "robot" else r.outcome.arrival_times[-1]
                for r, b in zip(self.runs, bases)]
        arrived = bool(all(np.isfinite(ends)))  # a robot that never arrived (on its basis) is never on time
        return bool(on_time(arrived, float(max(ends)) - self.nominal_end if arrived else math.inf, tolerance))


@dataclass(frozen=True, slots=True)
class FleetBatchResult:
    """Many fleet runs (one per seed) under one policy: one row per run.

    Attributes
    ----------
    scenario : FleetScenario
    policy : str
    seeds : ndarray of int, shape (R,)
    robots : tuple of str
    lateness : ndarray, shape (R,)
        Global-mission lateness (s).
    completed : ndarray of bool, shape (R,)
    robot_lateness : ndarray, shape (R, n)
        Per robot (s).
    robot_completed : ndarray of bool, shape (R, n)
    zone_wait : ndarray, shape (R, n)
        Total time each robot was held at zone gates (s; a wait never released counted to the end
        of its run: :meth:`FleetResult.time_held`).
    handoff_wait : ndarray, shape (R, n)
        The same at hand-offs (s).
    unreleased : ndarray of int, shape (R,)
        Waits never released in each run (counted to the end of the run in the two above).
    min_separation : ndarray, shape (R,)
        Smallest centre distance of any pair (m).
    collision : ndarray of bool, shape (R,)
        Whether two footprints overlapped (centre distance < r_a + r_b) at some sample.
    messages : ndarray of int, shape (R,)
        Delay messages sent.
    deadlock : ndarray of bool, shape (R,)
        Whether robots were held for ever (a failure of the run, as a collision is).
    failures : tuple of RunFailure
    swaps : ndarray of int, shape (R,)
        Zone visits re-ordered at run time in each run (``reorder`` policy; 0 under the others).
    """

    scenario: FleetScenario
    policy: str
    seeds: NDArray[np.int64]
    robots: tuple[str, ...]
    lateness: Array
    completed: NDArray[np.bool_]
    robot_lateness: Array
    robot_completed: NDArray[np.bool_]
    zone_wait: Array
    min_separation: Array
    collision: NDArray[np.bool_]
    messages: NDArray[np.int64]
    deadlock: NDArray[np.bool_]
    failures: tuple[RunFailure, ...] = ()
    handoff_wait: Array = field(default_factory=lambda: np.zeros((0, 0)))
    unreleased: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    swaps: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:  # the arrays added since the first version default to zeros
        r, n = int(self.seeds.size), len(self.robots)
        for name, shape, dtype in (("handoff_wait", (r, n), float), ("unreleased", (r,), np.int64),
                                   ("swaps", (r,), np.int64)):
            if getattr(self, name).size == 0 and r * (n if len(shape) == 2 else 1):
                object.__setattr__(self, name, np.zeros(shape, dtype=dtype))

    def __len__(self) -> int:
        return int(self.seeds.size)

    #: The per-run arrays (first dimension: the run), in the order of the fields.
    ARRAYS = ("seeds", "lateness", "completed", "robot_lateness", "robot_completed", "zone_wait", "min_separation",
              "collision", "messages", "deadlock", "handoff_wait", "unreleased", "swaps")

    @classmethod
    def concat(cls, batches: Sequence[FleetBatchResult]) -> FleetBatchResult:
        """Blocks of runs of one fleet and policy as one batch (runs in the order given)."""
        if not batches:
            raise ValueError("batches: need at least one")
        first = batches[0]
        arrays = {name: np.concatenate([getattr(b, name) for b in batches]) for name in cls.ARRAYS}
        return replace(first, **arrays, failures=tuple(f for b in batches for f in b.failures))

    @property
    def unfinished(self) -> NDArray[np.int64]:
        """(R,) how many robots did not complete their missions in each run."""
        return np.count_nonzero(~self.robot_completed, axis=1).astype(np.int64)

    def to_xarray(self, tolerance: float = ON_TIME_TOLERANCE):  # type: ignore[no-untyped-def]
        """The batch as an ``xarray.Dataset`` with dimensions ``run`` (coordinate ``seed``) and
        ``robot`` (its names): every per-run array of this object, plus ``on_time`` (the global
        mission at most ``tolerance`` s late), ``robot_on_time`` and ``unfinished``. Units in each
        variable's ``units`` attribute (s, m, 1). Needs xarray (the ``sweep`` extra)."""
        import xarray as xr

        data = {name: xr.Variable(dims, np.asarray(values), {"units": units, "long_name": text})
                for name, (dims, values, units, text) in self._variables(tolerance).items()}
        coords = {"seed": ("run", np.asarray(self.seeds, dtype=np.int64)),
                  "robot": ("robot", np.array(self.robots, dtype=object))}
        attrs = {"scenario": self.scenario.name, "policy": self.policy, "tolerance": float(tolerance),
                 "tolerance_units": "s", "failed_seeds": [int(f.seed) for f in self.failures]}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_dataframe(self, tolerance: float = ON_TIME_TOLERANCE):  # type: ignore[no-untyped-def]
        """The batch as a ``pandas.DataFrame``, one row per (seed, robot): the per-robot figures
        (s, 1) beside the run's (repeated on each of its robots' rows). Needs pandas."""
        import pandas as pd

        n = len(self.robots)
        cols: dict[str, np.ndarray] = {}
        for name, (dims, values, _, _) in self._variables(tolerance).items():
            arr = np.asarray(values)
            cols[name] = arr.reshape(-1) if dims == ("run", "robot") else np.repeat(arr, n)
        index = pd.MultiIndex.from_arrays([np.repeat(np.asarray(self.seeds, dtype=np.int64), n),
                                           np.tile(np.array(self.robots, dtype=object), len(self))],
                                          names=["seed", "robot"])
        return pd.DataFrame(cols, index=index)

    def _variables(self, tolerance: float) -> dict[str, tuple[tuple[str, ...], object, str, str]]:
        """name → (dims, values, units, description) of every figure (one table for both views)."""
        run, per = ("run",), ("run", "robot")
        n = len(self.robots)
        return {
            "on_time": (run, self.on_time(tolerance), "1", f"global mission completed at most {tolerance:g} s late"),
            "lateness": (run, self.lateness, "s", "global mission: last arrival - nominal end (a lower bound when not completed)"),
            "completed": (run, self.completed, "1", "whether every robot completed its missions"),
            "unfinished": (run, self.unfinished, "robots", "robots that did not complete their missions"),
            "collision": (run, self.collision, "1", "whether two footprints overlapped"),
            "deadlock": (run, self.deadlock, "1", "whether robots were held for ever"),
            "min_separation": (run, self.min_separation, "m", "smallest centre distance of any pair"),
            "messages": (run, self.messages, "messages", "delay messages sent"),
            "unreleased": (run, self.unreleased, "waits", "waits never released (counted to the end of the run)"),
            "swaps": (run, self.swaps, "swaps", "zone visits re-ordered at run time (reorder policy)"),
            "robot_lateness": (per, self.robot_lateness.reshape(-1, n), "s", "each robot: its last arrival - its nominal end"),
            "robot_completed": (per, self.robot_completed.reshape(-1, n), "1", "each robot completed its missions"),
            "robot_on_time": (per, self.robots_on_time(tolerance).reshape(-1, n), "1",
                              f"each robot's own missions ended at most {tolerance:g} s late"),
            "zone_held": (per, self.zone_wait.reshape(-1, n), "s", "time held at zone gates"),
            "handoff_held": (per, self.handoff_wait.reshape(-1, n), "s", "time held at hand-offs"),
        }

    def on_time(self, tolerance: float = ON_TIME_TOLERANCE) -> NDArray[np.bool_]:
        """(R,) whether each run's global mission is on time."""
        return on_time(self.completed, self.lateness, tolerance)

    def robots_on_time(self, tolerance: float = ON_TIME_TOLERANCE) -> NDArray[np.bool_]:
        """(R, n) whether each robot's own missions ended on time."""
        return on_time(self.robot_completed, self.robot_lateness, tolerance)
