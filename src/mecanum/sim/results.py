"""What a simulation returns: typed result objects (the report layer reads only these).

* :class:`Event` — a change of the way ahead during a run (blocked, clear).
* :class:`RunOutcome` — what came out of one run (arrivals, lateness, δ, Table 2, effort), computed by the compiled loop in the same pass as the run
  (Table-2 sums, arrivals, delay, peak speed, effort): no stored samples are needed for them.
* :class:`SimulationResult` — one run with every sample stored, and its :class:`RunOutcome`.
* :class:`BatchResult` — the figures of many runs, one row per run.

A fleet run's results (:mod:`mecanum.fleet.results`) hold one :class:`SimulationResult` per robot.

The on-time rule lives once, in :func:`mecanum.model.metrics.on_time`; every result, table and figure uses it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mecanum.model.metrics import (
    ON_TIME_TOLERANCE,
    ObstacleDelay,
    TrackingStatistics,
    missions_on_time,
    obstacle_delays,
    on_time,
    summarize_runs,
    tracking_errors,
    tracking_statistics,
)
from mecanum.model.missions import NominalPlan
from mecanum.model.reference import Reference
from mecanum.scenario.spec import Scenario

#: A run whose wheel commands the limit scaled down in at least this fraction of its samples could
#: not follow its reference (:meth:`SimulationResult.following_problem`).
FOLLOW_SATURATION = 0.01
#: ... nor one that fell more than this many goal tolerances behind its reference (m / m).
FOLLOW_ERROR = 5.0

__all__ = [
    "Event",
    "Contact",
    "RunOutcome",
    "SimulationResult",
    "TraceExtras",
    "BatchResult",
    "RunFailure",
]

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Event:
    """A change of the way ahead during a run.

    Attributes
    ----------
    time : float
        Sample time (s) at which it was acted on.
    kind : {"blocked", "clear"}
        ``blocked``: the reference starts to stop; ``clear``: it is re-planned by the policy.
    obstacles : tuple of str
        Names of the obstacles blocking at that time (empty for ``clear``).
    progress : float
        Reference progress then (m).
    delay : float
        δ then (s).
    """

    time: float
    kind: str
    obstacles: tuple[str, ...]
    progress: float
    delay: float


@dataclass(frozen=True, slots=True)
class Contact:
    """The robot touched a geometric obstacle: its footprint (a disc of radius
    :attr:`mecanum.model.kinematics.MecanumGeometry.footprint_radius` about the centre) overlapped the
    obstacle's disc.

    Attributes
    ----------
    obstacle : str
        The obstacle's name.
    time : float
        First sample time (s) of the contact.
    depth : float
        Deepest overlap during the run (m): footprint radius − clearance, > 0.
    """

    obstacle: str
    time: float
    depth: float


@dataclass(frozen=True, slots=True)
class RunFailure:
    """A run that could not be completed: its seed and the reason (the batch goes on without it)."""

    seed: int
    reason: str


@dataclass(frozen=True, slots=True)
class RunOutcome:
    """What came out of one run — its figures — from the compiled loop's accumulators and its
    reference's own pass.

    Attributes
    ----------
    tracking : TrackingStatistics
        Table 2 against the true state (m, m, rad).
    arrival_times : tuple of float
        Per mission, the first sample time (s) at which the reference reached its goal; NaN if never.
    nominal_ends : tuple of float
        Per mission, its nominal end (s).
    robot_arrival_times : tuple of float
        Per mission, the first sample time (s) at which the robot itself (its true position) was
        within the scenario's goal tolerance (default 5 cm) of the goal, while the reference headed
        for that goal or the next one (the last goal: from then on); NaN if never (a robot that
        cut a corner past a station by more than the tolerance).
    lateness : float
        Global-mission end − nominal end (s); for a run cut by its horizon a lower bound,
        ``max(t_end − nominal end, 0)``.
    final_delay, max_delay : float
        δ at the last sample and its maximum (s).
    peak_speed : float
        Largest path speed of the reference tracked (m/s).
    effort : float
        ∫‖u‖² dt over the applied commands (rad²/s).
    max_wheel_speed : float
        Largest |ω_i| commanded (rad/s).
    saturated_fraction : float
        Fraction of samples whose command the wheel-speed limit scaled down.
    obstacles_met : int
        How many obstacles blocked the way.
    samples : int
    min_clearance : float
        Smallest distance (m) from the robot centre to a present geometric obstacle's edge over the
        run (negative: the centre was inside); ``inf`` when no geometric obstacle was present.
    contacts : tuple of Contact
        The geometric obstacles the robot's footprint touched, in order of first contact.
    """

    tracking: TrackingStatistics
    arrival_times: tuple[float, ...]
    nominal_ends: tuple[float, ...]
    robot_arrival_times: tuple[float, ...]
    lateness: float
    final_delay: float
    max_delay: float
    peak_speed: float
    effort: float
    max_wheel_speed: float
    saturated_fraction: float
    obstacles_met: int
    samples: int
    min_clearance: float = float("inf")
    contacts: tuple[Contact, ...] = ()

    @property
    def completed(self) -> bool:
        """Whether the global mission was done within the horizon: the reference reached the last
        goal and the robot itself came within the goal tolerance (m) of it."""
        return bool(np.isfinite(self.arrival_times[-1]) and np.isfinite(self.robot_arrival_times[-1]))


class TraceExtras:
    """The nominal pose (m, m, rad) and the robot's own δ (s) of a stored run, computed by
    ``compute()`` when first read (a run's figures do not need them; its plots and files do).
    Pickles as the computed arrays."""

    __slots__ = ("_compute", "_value")

    def __init__(self, compute: Callable[[], tuple[Array, Array]]) -> None:
        self._compute: Callable[[], tuple[Array, Array]] | None = compute
        self._value: tuple[Array, Array] | None = None

    @property
    def value(self) -> tuple[Array, Array]:
        """(nominal pose (N+1, 3), robot δ (N+1,))."""
        if self._value is None:
            assert self._compute is not None
            self._value, self._compute = self._compute(), None
        return self._value

    def __reduce__(self) -> tuple[object, ...]:
        return (_computed_extras, self.value)


def _computed_extras(nominal: Array, robot_delay: Array) -> TraceExtras:
    extras = TraceExtras(lambda: (nominal, robot_delay))
    extras.value  # noqa: B018 - computed now
    return extras


@dataclass(frozen=True, slots=True)
class SimulationResult:
    """What a closed-loop run produced; every array has one row per sample k = 0..N.

    Attributes
    ----------
    scenario : Scenario
        The run's own scenario: seed and policy set, random obstacles drawn and made explicit, so
        ``simulate(result.scenario)`` gives the same run.
    plan : NominalPlan
    policy : str
        Reconfiguration policy used (also ``scenario.policy``).
    reference : Reference
        The reference tracked, with every re-planning spliced in.
    time : ndarray, shape (N+1,)
        Sample times (s).
    progress : ndarray, shape (N+1,)
        Reference progress s along the global path (m).
    reference_pose, reference_velocity : ndarray, shape (N+1, 3)
        Y_ref (m, m, rad; θ unwrapped) and Ẏ_ref (m/s, m/s, rad/s).
    state : ndarray, shape (N+1, 3)
        True pose X (m, m, rad; θ wrapped).
    measurement : ndarray, shape (N+1, 3)
        Measured pose Y = X + e.
    wheel_speeds : ndarray, shape (N+1, 4)
        Wheel speeds held from t_k to t_{k+1} (rad/s), order FL, FR, RL, RR.
    saturation : ndarray, shape (N+1,)
        Wheel-limit scaling applied to the command (1: none).
    estimate : ndarray, shape (N+1, 3), or None
        The Kalman estimate the controller used (m, m, rad), when the scenario's estimator is on.
    nominal_pose : ndarray, shape (N+1, 3)
        The nominal (planned) reference pose, for comparison (m, m, rad); computed when first read.
    delay : ndarray, shape (N+1,)
        δ(t) of the reference tracked (s): t − s_nom⁻¹(s_ref(t)).
    robot_delay : ndarray, shape (N+1,)
        The same for the robot's true position projected on the path (s); noisy where the nominal
        is slow; computed when first read.
    extras : TraceExtras
        What computes ``nominal_pose`` and ``robot_delay`` (once, on first read).
    clearance : ndarray, shape (N+1,)
        Distance from the robot centre to the nearest present geometric obstacle's edge (m); inf
        when none is present.
    events : tuple of Event
    outcome : RunOutcome
        What came out of the run (arrivals, lateness, δ, Table 2, effort, contacts), computed by
        the loop itself.
    """

    scenario: Scenario
    plan: NominalPlan
    policy: str
    reference: Reference
    time: Array
    progress: Array
    reference_pose: Array
    reference_velocity: Array
    state: Array
    measurement: Array
    wheel_speeds: Array
    saturation: Array
    estimate: Array | None
    delay: Array
    clearance: Array
    events: tuple[Event, ...]
    outcome: RunOutcome
    extras: TraceExtras = field(repr=False, compare=False)

    @property
    def nominal_pose(self) -> Array:
        """The nominal (planned) reference pose at each sample (m, m, rad), shape (N+1, 3)."""
        return self.extras.value[0]

    @property
    def robot_delay(self) -> Array:
        """δ of the robot's true position projected on the path at each sample (s), shape (N+1,)."""
        return self.extras.value[1]

    def errors(self, against: str = "state") -> Array:
        """Tracking error ``Y_ref − X`` (``against="state"``) or ``Y_ref − Y`` (``"measurement"``), (N+1, 3)."""
        return tracking_errors(self.reference_pose, self._actual(against))

    def tracking_statistics(self, against: str = "state") -> TrackingStatistics:
        """Table-2 statistics of the run against the true state (from the loop's sums) or the measurement."""
        actual = self._actual(against)
        if against == "state":
            return self.outcome.tracking
        return tracking_statistics(self.reference_pose, actual)

    def _actual(self, against: str) -> Array:
        if against == "state":
            return self.state
        if against == "measurement":
            return self.measurement
        raise ValueError(f"against: must be 'state' or 'measurement', got {against!r}")

    def arrival_times(self) -> list[float | None]:
        """Per mission, the first sample time (s) at which the reference has reached its goal, or None."""
        return [None if not np.isfinite(a) else float(a) for a in self.outcome.arrival_times]

    def robot_arrival_times(self) -> list[float | None]:
        """Per mission, the first sample time (s) at which the robot itself was within the goal
        tolerance of its goal (see :class:`RunOutcome`), or None."""
        return [None if not np.isfinite(a) else float(a) for a in self.outcome.robot_arrival_times]

    @property
    def completed(self) -> bool:
        """Whether the global mission was done within the horizon: the reference reached the last
        goal and the robot itself came within the goal tolerance (m) of it (see :class:`RunOutcome`)."""
        return self.outcome.completed

    def delays_at_arrival(self) -> list[float | None]:
        """Per mission, arrival time − nominal end time (s), or None if it did not arrive."""
        return [None if a is None else a - e for a, e in zip(self.arrival_times(), self.outcome.nominal_ends)]

    @property
    def lateness(self) -> float:
        """How late the global mission ended against its nominal end (s).

        For a run that did not finish within its horizon this is a lower bound,
        ``max(t_end − nominal end, 0)``; see :attr:`completed`.
        """
        return self.outcome.lateness

    def goal_errors_at_arrival(self) -> list[float | None]:
        """Per mission, the robot's distance (m) from the goal at the sample the reference arrived
        there, or None if the reference never did."""
        out: list[float | None] = []
        for pm, arrival in zip(self.plan.missions, self.arrival_times()):
            if arrival is None:
                out.append(None)
                continue
            k = min(int(np.searchsorted(self.time, arrival)), self.time.size - 1)
            out.append(float(np.hypot(*(np.asarray(pm.mission.goal) - self.state[k, :2]))))
        return out

    def reached(self) -> list[bool]:
        """Per mission, whether the robot itself came within the goal tolerance (m) of its goal."""
        return [a is not None for a in self.robot_arrival_times()]

    def distance_left(self) -> float | None:
        """The robot's distance (m) from the last goal at the run's last sample when it never came
        within the goal tolerance of it; None when it did."""
        if self.reached()[-1]:
            return None
        return float(np.hypot(*(np.asarray(self.plan.missions[-1].mission.goal) - self.state[-1, :2])))

    @property
    def max_position_error(self) -> float:
        """Largest distance (m) between the reference's position and the robot's true one."""
        return float(np.max(np.hypot(*(self.reference_pose[:, :2] - self.state[:, :2]).T)))

    def following_problem(self) -> str | None:
        """Why the robot could not follow its reference, with what to change, or None: its wheel
        commands were scaled down by the wheel-speed limit in at least
        :data:`FOLLOW_SATURATION` of the samples, or it fell more than :data:`FOLLOW_ERROR` goal
        tolerances (m) from its reference."""
        sat, err = self.outcome.saturated_fraction, self.max_position_error
        if sat < FOLLOW_SATURATION and err <= FOLLOW_ERROR * self.scenario.goal_tolerance:
            return None
        g = self.scenario.geometry
        wheels = "none" if g.max_wheel_speed is None else f"{g.max_wheel_speed:g} rad/s"
        return (f"the robot cannot follow its reference: wheel commands saturated in {100 * sat:.1f} % of the "
                f"samples, up to {err:.3g} m from it; plan with more headroom (a lower robot.planning_headroom, "
                f"now {g.planning_headroom:g}) or allow faster wheels (robot.max_wheel_speed / --max-wheel-speed, "
                f"now {wheels})")

    @property
    def robot_lateness(self) -> float:
        """How late the robot itself reached the last goal (within the scenario's goal tolerance)
        against its nominal end (s); when it never did, the reference's :attr:`lateness` (a lower
        bound)."""
        a = self.outcome.robot_arrival_times[-1]
        return float(a - self.outcome.nominal_ends[-1]) if np.isfinite(a) else self.lateness

    def on_time(self, tolerance: float = ON_TIME_TOLERANCE, basis: str | None = None) -> bool:
        """Whether the global mission was completed at most ``tolerance`` (s) late, judged on
        ``basis`` ("reference": the reference's arrival; "robot": the robot's own; default the
        scenario's ``on_time_basis``)."""
        basis = self.scenario.on_time_basis if basis is None else basis
        if basis == "robot":
            return bool(on_time(np.isfinite(self.outcome.robot_arrival_times[-1]), self.robot_lateness, tolerance))
        return bool(on_time(self.completed, self.lateness, tolerance))

    @property
    def final_delay(self) -> float:
        """δ at the last sample (s)."""
        return self.outcome.final_delay

    @property
    def peak_speed(self) -> float:
        """Largest path speed of the reference tracked (m/s)."""
        return self.outcome.peak_speed

    @property
    def effort(self) -> float:
        """Control effort ∫‖u‖² dt over the applied commands (rad²/s)."""
        return self.outcome.effort

    def obstacle_delays(self) -> list[ObstacleDelay]:
        """Per obstacle of the scenario: when it was met, the peak delay and when it was compensated."""
        met: list[tuple[str, float | None]] = []
        for ob in self.scenario.obstacles:
            times = [e.time for e in self.events if e.kind == "blocked" and ob.name in e.obstacles]
            met.append((ob.name, times[0] if times else None))
        return obstacle_delays(self.time, self.delay, met)


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Per-run figures of a batch of runs (index r = run, m = mission).

    Attributes
    ----------
    scenario : Scenario
    policy : str
    seeds : ndarray (R,) of int
    mean_abs, std_abs, max_abs : ndarray (R, 3)
        Table-2 statistics of each run against the true state (m, m, rad).
    arrival_times : ndarray (R, M)
        First sample at which the reference reached each goal (s); NaN if it did not.
    delays_at_arrival : ndarray (R, M)
        arrival − nominal end (s); NaN if it did not arrive.
    robot_arrival_times : ndarray (R, M)
        First sample at which the robot itself was within the goal tolerance of each goal (s), see
        :class:`RunOutcome`; NaN if it was not.
    nominal_ends : ndarray (M,)
        Nominal end times (s).
    lateness, final_delay, max_delay : ndarray (R,)
        Global-mission end − nominal end (a lower bound for a run unfinished within its horizon),
        δ at the end and its maximum (s).
    peak_speed : ndarray (R,)
        Largest reference speed (m/s).
    effort : ndarray (R,)
        ∫‖u‖² dt (rad²/s).
    saturated_fraction : ndarray (R,)
        Fraction of samples scaled by the wheel-speed limit.
    obstacles_met : ndarray (R,) of int
        How many obstacles blocked the way.
    samples : ndarray (R,) of int
    min_clearance : ndarray (R,)
        Smallest distance (m) from the robot centre to a present geometric obstacle's edge; ``inf``
        when none was present.
    contact : ndarray (R,) of bool
        Whether the robot's footprint touched a geometric obstacle (see :class:`Contact`).
    runs : tuple of SimulationResult or None
        The full results, when asked for.
    failures : tuple of RunFailure
        Runs that could not be completed (left out of the arrays above).
    """

    scenario: Scenario
    policy: str
    seeds: NDArray[np.int64]
    mean_abs: Array
    std_abs: Array
    max_abs: Array
    arrival_times: Array
    delays_at_arrival: Array
    robot_arrival_times: Array
    nominal_ends: Array
    lateness: Array
    final_delay: Array
    max_delay: Array
    peak_speed: Array
    effort: Array
    saturated_fraction: Array
    obstacles_met: NDArray[np.int64]
    samples: NDArray[np.int64]
    min_clearance: Array
    contact: NDArray[np.bool_]
    runs: tuple[SimulationResult, ...] | None = None
    failures: tuple[RunFailure, ...] = ()

    def __len__(self) -> int:
        return int(self.seeds.size)

    @property
    def completed(self) -> NDArray[np.bool_]:
        """(R,) whether each run finished the global mission within its horizon: the reference reached
        the last goal and the robot came within the goal tolerance (m) of it."""
        return np.isfinite(self.arrival_times[:, -1]) & np.isfinite(self.robot_arrival_times[:, -1])

    def judged(self, basis: str | None = None) -> tuple[NDArray[np.bool_], Array, Array]:
        """(completed (R,), lateness (R,), delays at arrival (R, M)) in s, judged on ``basis``:
        "reference" (the reference's arrivals) or "robot" (the robot's own, within the goal
        tolerance; a run whose robot never reached the last goal has the reference's lateness, a
        lower bound); default the scenario's ``on_time_basis``."""
        basis = self.scenario.on_time_basis if basis is None else basis
        if basis == "robot":
            delays = self.robot_arrival_times - self.nominal_ends
            done = np.isfinite(self.robot_arrival_times[:, -1]) if len(self) else np.zeros(0, dtype=bool)
            late = np.where(done, delays[:, -1], self.lateness) if len(self) else np.zeros(0)
            return done, late, delays
        return self.completed, self.lateness, self.delays_at_arrival

    def on_time(self, tolerance: float = ON_TIME_TOLERANCE, basis: str | None = None) -> NDArray[np.bool_]:
        """(R,) whether each run finished the global mission at most ``tolerance`` (s) late, judged
        on ``basis`` (see :meth:`judged`)."""
        done, late, _ = self.judged(basis)
        return on_time(done, late, tolerance)

    def summary(self, tolerance: float = ON_TIME_TOLERANCE, basis: str | None = None) -> dict[str, object]:
        """Statistics across the runs (see :func:`mecanum.model.metrics.summarize_runs`), on ``basis``."""
        _, late, delays = self.judged(basis)
        out = summarize_runs(late, delays, self.mean_abs, self.std_abs, self.final_delay, tolerance)
        out["on_time_basis"] = self.scenario.on_time_basis if basis is None else basis
        return out

    def missions_on_time(self, tolerance: float = ON_TIME_TOLERANCE, basis: str | None = None) -> NDArray[np.bool_]:
        """(R, M) whether each mission arrived at most ``tolerance`` (s) after its nominal end, on
        ``basis`` (see :meth:`judged`)."""
        _, _, delays = self.judged(basis)
        return missions_on_time(delays, tolerance)

    def to_xarray(self, tolerance: float = ON_TIME_TOLERANCE):
        """The batch as an ``xarray.Dataset`` with dimensions ``run`` (coordinate ``seed``), ``mission``
        and ``axis`` (x, y, theta); every per-run array of this object is a variable, plus
        ``completed`` and ``on_time`` (at most ``tolerance`` s late). Units in each variable's
        ``units`` attribute (s, m, m/s, rad, rad/s, rad²/s). Needs xarray (the ``sweep`` extra).
        """
        import xarray as xr

        names = [m.name for m in self.scenario.global_mission.missions]
        run, mission, axis = ("run",), ("run", "mission"), ("run", "axis")
        table = {
            "mean_abs": (axis, self.mean_abs, "m, m, rad", "Table 2: mean |e_i| of each run (x, y, theta)"),
            "std_abs": (axis, self.std_abs, "m, m, rad", "Table 2: standard deviation of |e_i| of each run"),
            "max_abs": (axis, self.max_abs, "m, m, rad", "largest |e_i| of each run"),
            "arrival_times": (mission, self.arrival_times, "s", "first sample at which the reference reached each goal (NaN: never)"),
            "delays_at_arrival": (mission, self.delays_at_arrival, "s", "arrival - nominal end (NaN: never arrived)"),
            "lateness": (run, self.lateness, "s", "global-mission end - nominal end (a lower bound when not completed)"),
            "final_delay": (run, self.final_delay, "s", "delay at the last sample"),
            "max_delay": (run, self.max_delay, "s", "largest delay"),
            "peak_speed": (run, self.peak_speed, "m/s", "largest reference path speed"),
            "effort": (run, self.effort, "rad²/s", "integral of |u|² dt"),
            "saturated_fraction": (run, self.saturated_fraction, "1", "fraction of samples scaled by the wheel-speed limit"),
            "obstacles_met": (run, self.obstacles_met, "obstacles", "obstacles that blocked the way"),
            "samples": (run, self.samples, "samples", "samples simulated"),
            "min_clearance": (run, self.min_clearance, "m", "smallest distance to a present geometric obstacle's edge (inf: none)"),
            "contact": (run, self.contact, "1", "whether the footprint touched a geometric obstacle"),
            "completed": (run, self.completed, "1", "whether the global mission was completed within the horizon"),
            "on_time": (run, self.on_time(tolerance), "1", f"completed at most {tolerance:g} s late"),
        }
        data = {
            name: xr.Variable(dims, np.asarray(values), {"units": units, "long_name": text})
            for name, (dims, values, units, text) in table.items()
        }
        coords = {
            "seed": (run, np.asarray(self.seeds, dtype=np.int64)),
            "mission": ("mission", np.arange(len(names))),
            "mission_name": ("mission", np.array(names, dtype=object)),
            "nominal_end": ("mission", np.asarray(self.nominal_ends, dtype=float), {"units": "s"}),
            "axis": ("axis", np.array(["x", "y", "theta"], dtype=object)),
        }
        attrs = {
            "scenario": self.scenario.name,
            "policy": self.policy,
            "tolerance": float(tolerance),
            "failed_seeds": [int(f.seed) for f in self.failures],
        }
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_dataframe(self, tolerance: float = ON_TIME_TOLERANCE):
        """The batch as a ``pandas.DataFrame``, one row per run indexed by ``seed``: the columns of
        ``montecarlo_runs.csv`` (s, m, m/s, rad²/s) and more — ``delay_at_arrival_<i>`` and
        ``arrival_time_<i>`` per mission (i from 1), ``m_x … s_theta`` and ``max_x … max_theta``
        (m, m, rad), ``completed`` and ``on_time`` (at most ``tolerance`` s late). Needs pandas.
        """
        import pandas as pd

        m = int(self.nominal_ends.size)
        cols: dict[str, np.ndarray] = {
            "lateness": self.lateness,
            "final_delay": self.final_delay,
            "max_delay": self.max_delay,
        }
        cols.update({f"delay_at_arrival_{i + 1}": self.delays_at_arrival.reshape(len(self), m)[:, i] for i in range(m)})
        cols.update({f"arrival_time_{i + 1}": self.arrival_times.reshape(len(self), m)[:, i] for i in range(m)})
        for prefix, arr in (("m", self.mean_abs), ("s", self.std_abs), ("max", self.max_abs)):
            cols.update({f"{prefix}_{a}": arr.reshape(len(self), 3)[:, j] for j, a in enumerate(("x", "y", "theta"))})
        cols.update(
            peak_speed=self.peak_speed,
            effort=self.effort,
            saturated_fraction=self.saturated_fraction,
            obstacles_met=self.obstacles_met,
            samples=self.samples,
            min_clearance=self.min_clearance,
            contact=self.contact,
            completed=self.completed,
            on_time=self.on_time(tolerance),
        )
        return pd.DataFrame(cols, index=pd.Index(np.asarray(self.seeds, dtype=np.int64), name="seed"))
