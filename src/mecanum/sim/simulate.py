"""Closed-loop simulation (the whole of Fig. 3): the simulator owns time.

Each sample k (t_k = t0 + k Ts): measure ``Y_k = X_k + e_k`` (``e_k ~ N(0, W)`` from the run's seeded
generator), compute the wheel speeds with the controller from ``Y_k`` and the reference at t_k and
t_{k+1}, hold them over the sample, and move the true state exactly (constant body twist, closed-form
SE(2) exponential). That loop is the compiled kernel of :mod:`mecanum.kernel.loop`, which evaluates the
reference from its knots; this module resolves each run (seed, policy, obstacles), builds the frozen
loop parameters once, groups runs that share a reference into *lanes*, and between events (a
blockage starts, the way clears) stops or re-plans a lane's reference — changing only its knots —
while every lane's runs advance on their own to their lane's next event.
"""

from __future__ import annotations

import logging
import os
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from mecanum.model.missions import plan
from mecanum.model.profiles import ProfileError
from mecanum.model.sensors import Obstacle
from mecanum.reconfig.policies import Policy, policy_problem
from mecanum.scenario.problems import ScenarioError, seed_problems
from mecanum.scenario.spec import Scenario
from mecanum.sim.lanes import lane_outcomes, lane_result, run_lanes
from mecanum.sim.results import BatchResult, Event, RunFailure, SimulationResult

__all__ = [
    "Event",
    "SimulationResult",
    "BatchResult",
    "RunFailure",
    "simulate",
    "simulate_batch",
    "run_obstacles",
    "resolve",
]

_log = logging.getLogger(__name__)


def run_obstacles(scenario: Scenario, seed: int) -> tuple[Obstacle, ...]:
    """The obstacles of one run: the scenario's, then its random ones drawn from ``seed``.

    Random obstacles use a generator of their own, ``default_rng([seed, 1])``, so they do not shift
    the measurement noise (``default_rng(seed)``).
    """
    ro = scenario.random_obstacles
    if ro is None:
        return scenario.obstacles
    gm = scenario.global_mission
    windows = list(zip(gm.nominal_starts.tolist(), gm.nominal_ends.tolist()))
    return scenario.obstacles + ro.draw(np.random.default_rng([int(seed), 1]), windows)


def resolve(scenario: Scenario, seed: int | None = None, policy: Policy | None = None) -> Scenario:
    """The scenario of one run, resolved once: seed and policy fixed, random obstacles drawn and
    made explicit. ``simulate`` of it reproduces the run exactly; every result stores it."""
    seed = scenario.seed if seed is None else int(seed)
    policy = scenario.policy if policy is None else policy
    if (problem := policy_problem(policy)) is not None:
        raise ValueError(f"policy: {problem}, got {policy!r}")
    if problems := seed_problems(seed):
        raise ValueError("; ".join(problems))
    return scenario.with_changes(seed=seed, policy=policy, obstacles=run_obstacles(scenario, seed), random_obstacles=None)


def simulate(scenario: Scenario, *, seed: int | None = None, policy: Policy | None = None) -> SimulationResult:
    """Simulate the scenario's global mission, with its obstacles and reconfiguration policy.

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Overrides ``scenario.seed``: the measurement noise and the random obstacles of the run.
    policy : {"catch-up", "deadline", "none"}, optional
        Overrides ``scenario.policy``.

    Returns
    -------
    SimulationResult
        Samples every Ts from the global mission's start. With ``scenario.horizon`` set, up to the
        horizon; otherwise until the reference has completed the global mission and the plan's end
        time has come (at most the plan's span plus every obstacle's duration plus a margin). Its
        ``scenario`` is the run's own (:func:`resolve`: seed and policy set, random obstacles drawn),
        so simulating it again gives the same run.

    Raises
    ------
    mecanum.model.profiles.ProfileError
        When a re-plan is impossible within the limits (the message gives the time and the reason).
    """
    spec = resolve(scenario, seed, policy)
    nominal = plan(spec.global_mission, spec.limits, spec.geometry)
    out = run_lanes([spec], nominal, store=True)
    if out.lanes[0].failure is not None:
        raise ProfileError(f"seed {spec.seed}: re-planning failed {out.lanes[0].failure}")
    result = lane_result(out, lane_outcomes(out), 0)
    for e in result.events:  # `mecanum -v` shows them
        _log.info("t = %.2f s: %s%s at s = %.2f m, δ = %.3f s", e.time, e.kind,
                  f" by {', '.join(e.obstacles)}" if e.obstacles else "", e.progress, e.delay)
    for c in result.outcome.contacts:
        _log.warning("t = %.2f s: contact with %s (overlap %.3f m)", c.time, c.obstacle, c.depth)
    return result


def simulate_batch(
    scenario: Scenario,
    seeds: Sequence[int],
    *,
    policy: Policy | None = None,
    keep_runs: bool = False,
    workers: int = 1,
    block: int = 256,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Simulate one run per seed, advancing the runs of a block together through the compiled kernel.

    Each run is the single run ``simulate(scenario, seed=seed)`` — same noise, same random obstacles,
    same events — and its figures equal that run's. Runs with the same obstacles share one reference
    and its re-planning; geometric obstacles make events depend on the run's own motion. A run whose
    re-planning fails is reported in ``failures`` (seed, reason) and left out; the batch goes on.

    Parameters
    ----------
    scenario : Scenario
    seeds : sequence of int
        One run per seed (≥ 0).
    policy : {"catch-up", "deadline", "none"}, optional
        Overrides ``scenario.policy``.
    keep_runs : bool
        Also return every run's full :class:`SimulationResult` (memory: ~200 bytes per sample per run).
    workers : int
        Threads, each simulating whole blocks (0: every core); the figures do not depend on it.
    block : int
        Runs simulated together at most: blocks of ``min(block, ⌈runs / workers⌉)`` runs, at most
        ``workers`` of them at once (memory: a few kB per run in flight without ``keep_runs``).
    progress : callable, optional
        Called as ``progress(runs_done, runs_total)`` after each block.
    """
    policy = scenario.policy if policy is None else policy
    seeds = [int(s) for s in seeds]
    if any(s < 0 for s in seeds):
        raise ValueError("seeds: must be >= 0")
    if block < 1:
        raise ValueError(f"block: must be >= 1, got {block}")
    base = resolve(scenario.with_changes(random_obstacles=None), None, policy)  # validates the policy
    nominal = plan(base.global_mission, base.limits, base.geometry)
    cores = os.cpu_count() or 1
    workers = cores if workers <= 0 else min(workers, cores)
    # W threads each simulate whole blocks: while one thread handles its lanes' events in Python,
    # the others are in the compiled loop (without the GIL); blocks small enough that every thread
    # has one, and at most W blocks in memory at once
    size = max(1, min(block, -(-len(seeds) // workers)))
    starts = range(0, len(seeds), size)

    def run_block(b: int) -> tuple[list[int], list[RunFailure], dict[str, np.ndarray] | None, list[SimulationResult]]:
        specs, failed = [], []
        for s in seeds[b : b + size]:
            try:
                specs.append(resolve(scenario, s, policy))
            except ScenarioError as exc:  # e.g. random obstacles drawn beyond the budget
                failed.append(RunFailure(s, "the run's obstacles are invalid: " + "; ".join(exc.problems)))
        if not specs:
            return [], failed, None, []
        out = run_lanes(specs, nominal, keep_runs)
        good = np.array([out.lanes[g].failure is None for g in out.lane_of], dtype=bool)
        for r in np.nonzero(~good)[0]:
            failed.append(RunFailure(specs[r].seed, str(out.lanes[out.lane_of[r]].failure)))
        figs = lane_outcomes(out)
        kept_here = [lane_result(out, figs, r) for r in np.nonzero(good)[0]] if keep_runs else []
        return ([spec.seed for spec, g in zip(specs, good) if g], failed,
                {key: value[good] for key, value in figs.items()}, kept_here)

    parts: list[dict[str, np.ndarray]] = []
    kept: list[SimulationResult] = []
    ok_seeds: list[int] = []
    failures: list[RunFailure] = []

    def collect(b: int, done: tuple[list[int], list[RunFailure], dict[str, np.ndarray] | None, list[SimulationResult]]) -> None:
        ok, failed, part, kept_here = done
        ok_seeds.extend(ok)
        failures.extend(failed)
        if part is not None:
            parts.append(part)
        kept.extend(kept_here)
        if progress is not None:
            progress(min(b + size, len(seeds)), len(seeds))

    if workers == 1 or len(starts) == 1:
        for b in starts:
            collect(b, run_block(b))
    else:
        with ThreadPoolExecutor(workers) as pool:
            pending: deque[tuple[int, Future]] = deque()
            for b in starts:
                pending.append((b, pool.submit(run_block, b)))
                if len(pending) == workers:  # in order, at most W blocks at once
                    first, fut = pending.popleft()
                    collect(first, fut.result())
            while pending:
                first, fut = pending.popleft()
                collect(first, fut.result())
    m = len(nominal.missions)
    empty = {
        "mean_abs": np.zeros((0, 3)), "std_abs": np.zeros((0, 3)), "max_abs": np.zeros((0, 3)),
        "arrival_times": np.zeros((0, m)), "delays_at_arrival": np.zeros((0, m)),
        "robot_arrival_times": np.zeros((0, m)),
        **{k: np.zeros(0) for k in ("lateness", "final_delay", "max_delay", "peak_speed", "effort", "saturated_fraction")},
        "obstacles_met": np.zeros(0, dtype=np.int64), "samples": np.zeros(0, dtype=np.int64),
        "min_clearance": np.zeros(0), "contact": np.zeros(0, dtype=bool),
    }
    cat = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]} if parts else empty
    return BatchResult(
        scenario=scenario,
        policy=policy,
        seeds=np.array(ok_seeds, dtype=np.int64),
        nominal_ends=np.array([pm.nominal_end for pm in nominal.missions]),
        runs=tuple(kept) if keep_runs else None,
        failures=tuple(failures),
        **cat,
    )
