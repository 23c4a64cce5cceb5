"""What every command shares: the console and its literal printing, errors (exit 2), the checks of
the common options, the output folder a command writes into, the scenario loaded with the options
applied, and the typer option types.

Only the standard library and typer are imported at module level (``mecanum --help`` stays fast);
rich, numba and the package's own modules are imported inside the helpers that need them.
"""

from __future__ import annotations

import math
import threading
import types
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from mecanum.scenario.problems import echo  # the one way a user's value is repeated (standard library only)

if TYPE_CHECKING:
    from rich.console import Console

    from mecanum.fleet.scenario import FleetScenario
    from mecanum.scenario.spec import Scenario

#: Exit code of bad input (scenario, options, unwritable output folder).
EXIT_BAD_INPUT = 2
#: Exit code of a command that could not do its work on good input (a full disk, a failed run).
EXIT_FAILED = 1
#: Shown as the default of ``montecarlo --tolerance`` (s); a test holds it equal to
#: ``mecanum.model.metrics.ON_TIME_TOLERANCE``, which is imported only when the command runs.
TOLERANCE_DEFAULT_TEXT = "0.1"
#: Most runs of one ``montecarlo`` (each keeps ~200 bytes of figures for the statistics).
RUNS_MAX = 1_000_000
#: Most threads of one ``montecarlo``.
WORKERS_MAX = 1024
#: ``--tolerance`` at most this (s), the scenario's horizon range.
TOLERANCE_MAX = 1e7
#: ``animate --speed`` range (seconds of the run per second of GIF).
SPEED_RANGE = (0.01, 1e6)


def make_console(stderr: bool = False) -> Console:
    """A console; 140 columns wide when writing to a pipe or file (rich's default there is 80)."""
    from rich.console import Console

    console = Console(stderr=stderr)
    return console if console.is_terminal else Console(stderr=stderr, width=140)


def plain(console: Console, text: str, style: str | None = None, *, end: str = "\n") -> None:
    """Print ``text`` literally: no markup, no highlighting (user text may hold ``[/]``)."""
    from rich.text import Text

    console.print(Text(text, style=style or ""), highlight=False, soft_wrap=True, end=end)


def fail(console: Console, message: str) -> None:
    """Print ``error: <message>`` (the message literally) and exit 2."""
    from rich.text import Text

    console.print(Text.assemble(("error:", "bold red"), " ", message), highlight=False, soft_wrap=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def missing_parents(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, outermost first."""
    missing = []
    for p in (folder, *folder.parents):
        if p.exists() or p.is_symlink():
            break
        missing.append(p)
    return missing[::-1]


def remove_empty(folders: list[Path]) -> None:
    """Remove the folders this command created, innermost first, as far as they are empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            break


def check_names(err: Console, out: Path, names: Iterable[str], option: str = "--out") -> None:
    """Exit 2 when an output this command writes into ``out`` is a folder (or another non-file)."""
    for name in names:
        p = out / name
        if p.is_dir() or (p.exists() and not p.is_file()):
            fail(err, f"{option}: {str(p)!r} is a folder (or not a regular file), where this command writes the file {name!r}; remove it or choose another {option}")


def prepare_out(err: Console, out: Path, option: str = "--out") -> list[Path]:
    """Create the output folder (exit 2 when that fails); returns the folders created, for
    :func:`remove_empty` should the command fail later."""
    if not str(out).strip():
        fail(err, f"{option}: must name a folder, got an empty name")
    created: list[Path] = []
    try:
        created = missing_parents(out)  # exists() raises for a name too long
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        remove_empty(created)
        fail(err, f"{option}: cannot create folder {echo(str(out))}: {exc.strerror}")
    if not out.is_dir():  # pragma: no cover - mkdir(exist_ok) raises for a file
        fail(err, f"{option}: {str(out)!r} is not a folder")
    return created


@contextmanager
def output_folder(
    err: Console, out: Path, command: str | None, outputs: Iterable[str], option: str = "--out"
) -> Iterator[types.SimpleNamespace]:
    """The staging folder a command writes its files into (``.stage``), inside ``out``.

    Before: stale staging folders and temporaries of killed runs are cleaned (and their committed
    outputs finished), an output name that is a folder is an error (exit 2). When the body
    completes, the files appear in ``out`` together, with ``<command>.manifest.json`` (see
    :class:`mecanum.report.outputs.OutputFolder`); ``.written`` then lists them. When the body fails
    — an exception, an exit, Ctrl-C, SIGTERM — the staging folder is removed, and so is ``out`` (and
    any parent) if this command created it: the files of an earlier run are left untouched.
    """
    from mecanum.report.outputs import OutputFolder

    outputs = tuple(outputs)
    created = prepare_out(err, out, option)
    check_names(err, out, outputs + ((f"{command}.manifest.json",) if command else ()), option)
    folder = OutputFolder(out, command, outputs)
    try:  # from the staging folder's creation on, whatever ends the command removes it
        try:
            folder.__enter__()
        except OSError as exc:
            fail(err, f"{option}: folder {str(out)!r} is not writable: {exc.strerror}")
        for line in folder.recovered:
            plain(err, f"note: {line} in {out}", "yellow")
        state = types.SimpleNamespace(stage=folder.stage, written=[])
        yield state
        state.written = folder.commit()
    except OSError as exc:  # a full disk, a quota, a folder gone read-only: the outputs are not written
        folder.__exit__(None, None, None)
        remove_empty(created)
        where = _written_where(exc, folder, out)
        plain(err, f"error: {option}: cannot write {where}: {exc.strerror or exc}; the outputs in {str(out)!r} "
                   "are those of before", "red")
        raise typer.Exit(EXIT_FAILED) from None
    except BaseException:
        folder.__exit__(None, None, None)
        remove_empty(created)
        raise
    folder.__exit__(None, None, None)


def _written_where(exc: OSError, folder, out: Path) -> str:  # type: ignore[no-untyped-def]
    """The output an OSError was about, as the user knows it (``out/<name>``, not the staging folder)."""
    name = Path(str(exc.filename)).name if exc.filename else ""
    return repr(str(out / name)) if name and not name.startswith(".") else repr(str(out))


class _CompileNotice:
    """Says on stderr, as soon as numba starts compiling (a cache miss: the first run after an
    install or an upgrade), what is happening and about how long it lasts; on a terminal a status
    line counts the functions compiled and the seconds spent; each finished top-level compilation
    that took over a second is reported with its time. A numba event listener
    (``numba:compile`` fires only when numba compiles, never on a cache load)."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self.depth = 0
        self.count = 0
        self.started: float | None = None
        self.top: tuple[float, str] | None = None
        self.status = None
        self.lock = threading.Lock()

    @staticmethod
    def _name(event) -> str:  # type: ignore[no-untyped-def]
        d = event.data.get("dispatcher") if isinstance(event.data, dict) else None
        return getattr(getattr(d, "py_func", None), "__qualname__", "") or "a compiled function"

    def on_start(self, event) -> None:  # type: ignore[no-untyped-def]
        import time

        with self.lock:
            now = time.monotonic()
            if self.started is None:
                self.started = now
                plain(self.console, "compiling the simulator for this machine, once: typically 15-40 s (numba; "
                                    "cached for every later run; `mecanum warmup` does it ahead)", "yellow")
            if self.depth == 0:
                self.top = (now, self._name(event))
                if self.console.is_terminal:
                    self.status = self.console.status("compiling …", spinner="dots")
                    self.status.start()
            self.depth += 1
            self.count += 1
            if self.status is not None:
                self.status.update(f"compiling: {self.count} functions, {now - self.started:.0f} s — {self._name(event)}")

    def on_end(self, event) -> None:  # type: ignore[no-untyped-def]
        import time

        with self.lock:
            self.depth -= 1
            if self.depth > 0 or self.top is None:
                return
            if self.status is not None:
                self.status.stop()
                self.status = None
            took = time.monotonic() - self.top[0]
            if took >= 1.0:
                plain(self.console, f"compiled {self.top[1]} in {took:.1f} s ({self.count} functions so far)", "dim")
            self.top = None


def announce_compiling(console: Console | None = None) -> None:
    """Install :class:`_CompileNotice` (once per process) printing on ``console`` (default stderr)."""
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - numba's layout changed
        return
    if any(isinstance(getattr(x, "notice", None), _CompileNotice) for x in event._registered.get("numba:compile", ())):
        return
    notice = _CompileNotice(console or make_console(stderr=True))
    listener = type("_Listener", (event.Listener,), {"on_start": lambda self, e: notice.on_start(e),
                                                     "on_end": lambda self, e: notice.on_end(e)})()
    listener.notice = notice  # type: ignore[attr-defined]
    event.register("numba:compile", listener)


#: Warnings a command prints at most (``validate --all`` prints them all).
MAX_WARNINGS = 10


def capped_warnings(lines: list[str], everything: bool = False, more: str = "`mecanum validate --all` lists them") -> list[str]:
    """The warning lines to print: all with ``everything``, else the first :data:`MAX_WARNINGS` and
    one line counting the rest (``more`` says how to see them)."""
    out = [f"warning: {line}" for line in (lines if everything else lines[:MAX_WARNINGS])]
    if not everything and len(lines) > MAX_WARNINGS:
        out.append(f"warning: … and {len(lines) - MAX_WARNINGS} more ({more})")
    return out


def lean_cache_loads(announce: bool = True) -> None:
    """Let numba load the compiled loops from its cache without loading what only compiling needs.

    numba's first load of a cached function refreshes its CPU target: it imports and installs every
    implementation numba has (``numba.np.arraymath``, linalg, random, typed containers …; 0.2–0.3 s,
    and arraymath's import asks whether scipy's BLAS is there, which runs the whole
    ``scipy.linalg`` package). Machine code loaded from the cache needs none of it, only numba's
    runtime (NRT). In the command line's process, a cache load therefore initialises the runtime
    only; compiling (a cache miss, a new signature) still refreshes the target first
    (``numba.core.compiler.CompilerBase``), so nothing is lost. Without the numba internals this
    relies on (a numba other than the ones tested), this does nothing and numba refreshes as usual.
    With ``announce``, a compilation (a cache miss) is said on stderr (:func:`announce_compiling`).
    """
    if announce:
        announce_compiling()
    try:
        from numba.core import caching
        from numba.core.runtime import rtsys
    except ImportError:  # pragma: no cover - numba's layout changed
        return
    cls = caching.Cache
    if getattr(cls.load_overload, "_mecanum_lean", False):
        return
    if not all(hasattr(cls, name) for name in ("_load_overload", "_guard_against_spurious_io_errors")):
        return  # pragma: no cover - numba's layout changed

    def load_overload(self, sig, target_context):  # numba.core.caching.Cache.load_overload, without the refresh
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)
        return None  # pragma: no cover - the guard swallowed an I/O error: numba compiles instead

    load_overload._mecanum_lean = True  # type: ignore[attr-defined]
    cls.load_overload = load_overload


def simulation_module() -> types.ModuleType:
    """:mod:`mecanum.sim.simulate`, its compiled loops loaded lean from numba's cache (:func:`lean_cache_loads`)."""
    import mecanum.sim.simulate as simulation

    lean_cache_loads()
    return simulation


def simulate_one(err: Console, sc: Scenario, **kwargs: object):
    """``simulate(sc)``; a re-plan the limits cannot satisfy is reported (exit 2), not a traceback."""
    from mecanum.model.profiles import ProfileError
    from mecanum.scenario.problems import ScenarioError

    try:
        return simulation_module().simulate(sc, **kwargs)
    except ProfileError as exc:
        fail(err, f"the run cannot be completed: {exc}")
    except ScenarioError as exc:  # the run's own scenario (its random obstacles drawn) is refused
        fail(err, "\n  ".join([f"the run of seed {kwargs.get('seed', sc.seed)} cannot be made:"] + list(exc.problems)))


def check_finite(err: Console, option: str, value: float | None, low: float, high: float, unit: str = "") -> None:
    """Exit 2 unless ``value`` (when given) is a finite number in [low, high]."""
    if value is None:
        return
    if not (math.isfinite(value) and low <= value <= high):
        fail(err, f"{option}: must be a finite number in [{low:g}, {high:g}]{unit}, got {echo(value)}")


def check_seed(err: Console, seed: int | None, runs: int = 1, option: str = "--seed") -> None:
    """Exit 2 unless every seed ``seed`` … ``seed + runs − 1`` is in the scenario's seed range
    ([0, 2**63 − 1], :func:`mecanum.scenario.problems.seed_problems`)."""
    if seed is None:
        return
    from mecanum.scenario.problems import seed_problems

    problems = seed_problems(seed, runs, (option, "--runs"))
    if problems:
        fail(err, "\n  ".join(problems))
PolicyOption = Annotated[
    Optional[str],
    typer.Option(
        "--policy",
        help="Reconfiguration policy: catch-up, deadline or none; for a fleet none, independent, shared or reorder "
        "(default: the scenario's).",
    ),
]
SeedOption = Annotated[
    Optional[int], typer.Option("--seed", help="Noise seed in [0, 2**63 - 1] (default: the scenario's).", min=0)
]
#: What ``--scheduler`` accepts: a Dask scheduler's address, tcp://HOST:PORT (or inproc://… in tests).
SCHEDULER_ADDRESS = r"(tcp://[^\s/]+:\d{1,5}|inproc://\S+)"


def check_scheduler(err: Console, scheduler: str | None) -> None:
    """Exit 2 unless ``scheduler`` (when given) is a Dask scheduler address (:data:`SCHEDULER_ADDRESS`)."""
    import re

    if scheduler is not None and not re.fullmatch(SCHEDULER_ADDRESS, scheduler):
        fail(err, f"--scheduler: must be a Dask scheduler address tcp://HOST:PORT (or inproc://…), got {echo(scheduler)}")


def need_sweep_extra(err: Console, what: str) -> None:
    """Exit 2 naming the missing modules unless the sweep extra (Dask, xarray, h5netcdf) is installed."""
    missing = []
    for module in ("distributed", "xarray", "h5netcdf", "h5py"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        fail(err, f"{what} needs the sweep extra (pip install 'mecanum[sweep]'); missing: {', '.join(missing)}")


def warm_dask_worker(scenarios: Sequence[Scenario | FleetScenario]) -> int:
    """Run on each Dask worker once (``client.run``): numba's registries, then the compiled loops the
    scenarios need from the on-disk cache (:func:`mecanum.sweep.warm_worker`)."""
    from mecanum.sweep import warm_worker

    lean_cache_loads(announce=False)
    return warm_worker(scenarios)


def batches_on_dask(err: Console, scheduler: str, scenarios: dict[str, Scenario | FleetScenario], runs: int,
                    block: int) -> dict[str, object]:
    """Each labelled scenario's (or fleet's) ``runs`` runs — seeds seed … seed + runs − 1, under its
    own policy — as Dask tasks of ``block`` runs on the scheduler at ``scheduler``, with a progress
    bar: per label the batch, bit for bit the in-process one (:func:`mecanum.sweep.run_sweep`).
    Exit 2 when a task raised."""
    need_sweep_extra(err, "--scheduler")
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from mecanum.sweep import SweepPoint, point_digest, run_sweep

    labels = list(scenarios)
    points = [SweepPoint((k,), (label,), scenarios[label], runs, point_digest(scenarios[label], runs))
              for k, label in enumerate(labels)]

    with dask_client(err, scheduler, 0) as client, Progress(
        TextColumn(f"simulating on {scheduler}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
        console=err, transient=True,
    ) as bar:
        task = bar.add_task("tasks", total=None)
        outcomes, kept = run_sweep(points, client, block=block, keep=True, warm=warm_dask_worker,
                                   progress=lambda done, total: bar.update(task, completed=done, total=total))
    broken = [f"{labels[o.point]}: {o.reason}" for o in outcomes if o.point not in kept]
    if broken:
        fail(err, "a Dask task failed: " + "; ".join(broken))
    return {labels[p]: kept[p] for p in range(len(labels))}


@contextmanager
def dask_client(err: Console, scheduler: str | None, workers: int) -> Iterator[object]:
    """A ``distributed.Client`` of the running scheduler at ``scheduler`` (exit 2 naming
    ``--scheduler`` when it cannot be reached), or of a local cluster of ``workers`` processes (one
    thread each, on 127.0.0.1) started for the block and closed after it. Dask's own INFO lines
    only with ``mecanum -v``."""
    import logging

    from distributed import Client, LocalCluster

    verbose = logging.getLogger().getEffectiveLevel() <= logging.INFO
    logging.getLogger("distributed").setLevel(logging.INFO if verbose else logging.ERROR)
    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="15s")
        except (OSError, TimeoutError, ValueError) as exc:
            fail(err, f"--scheduler: cannot connect to {echo(scheduler)}: {exc}")
    else:
        import dask

        # no statistical profiler in the workers: it samples every task's stack every 10 ms, which costs
        # a fleet's pure-Python deciding pass 30-50 % (bench/sweep.py); set it for external workers too
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address="127.0.0.1:0",
                                   silence_logs=logging.INFO if verbose else logging.ERROR)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def out_path(value: str) -> Path:
    """``--out`` as typed: a path; an empty one (which would mean the current folder) is refused."""
    if not str(value).strip():
        raise typer.BadParameter("must name a folder or file, got an empty name (use . for the current folder)")
    return Path(value)


OutOption = Annotated[Path, typer.Option("--out", help="Output folder.", parser=out_path)]
ScenarioArg = Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.", show_default=True)]
NoObstaclesOption = Annotated[bool, typer.Option("--no-obstacles", help="Ignore the scenario's obstacles.")]
NoPlotsOption = Annotated[bool, typer.Option("--no-plots", help="Do not write figures.")]
EstimatorOption = Annotated[
    Optional[str], typer.Option("--estimator", help="What the controller uses: none (raw measurements) or kalman.")
]
JerkOption = Annotated[
    Optional[float], typer.Option("--jerk", help="Jerk-limited profiles with this j_max (m/s³, 1e-3 … 1e5).")
]
HorizonOption = Annotated[
    Optional[float], typer.Option("--horizon", help="Simulate this long (s, 1e-3 … 1e7; default: the scenario's).")
]
WheelLimitOption = Annotated[
    Optional[float],
    typer.Option("--max-wheel-speed", help="Wheel-speed limit ω_max (rad/s, 1e-3 … 1e5; default: the scenario's)."),
]


def check_common(
    err: Console, seed: int | None, policy: str | None, estimator: str | None, jerk: float | None
) -> None:
    """The options every command shares, checked before the scenario is loaded."""
    check_seed(err, seed)
    if estimator is not None and estimator not in ("none", "kalman"):
        fail(err, f"--estimator: must be none or kalman, got {echo(estimator)}")
    if jerk is not None:
        from mecanum.scenario.problems import RANGES

        problem = RANGES["jerk"].problem(jerk)
        if problem is not None:
            fail(err, f"--jerk: {problem}")
    if policy is not None:
        from mecanum.fleet.scenario import fleet_policy_problem
        from mecanum.reconfig.policies import policy_problem

        if (problem := policy_problem(policy)) is not None:
            hint = " (a fleet policy; this scenario is a single robot's)" if fleet_policy_problem(policy) is None else ""
            fail(err, f"--policy: {problem}, got {echo(policy)}{hint}")


def load_checked(
    err: Console,
    scenario: str,
    seed: int | None,
    policy: str | None,
    no_obstacles: bool,
    estimator: str | None = None,
    jerk: float | None = None,
    horizon: float | None = None,
    max_wheel_speed: float | None = None,
    command: str = "this command",
) -> Scenario:
    """Check the options, load the scenario (exit 2 listing its problems; a fleet file: ``command``
    takes single robots only) and apply the options."""
    check_common(err, seed, policy, estimator, jerk)
    from mecanum.scenario.files import load_scenario
    from mecanum.scenario.problems import RANGES, ScenarioError

    for option, key, value in (("--horizon", "horizon", horizon), ("--max-wheel-speed", "wheel_speed", max_wheel_speed)):
        problem = None if value is None else RANGES[key].problem(value)
        if problem is not None:
            fail(err, f"{option}: {problem}")

    try:
        sc = load_scenario(scenario)
    except ScenarioError as exc:
        from mecanum.scenario.files import is_fleet_source

        if is_fleet_source(scenario):
            fail(err, f"{command} takes a single robot's scenario; {scenario!r} is a fleet ([[robots]]). "
                      f"Fleets run with {FLEET_COMMANDS}")
        fail(err, "\n  ".join([f"scenario {exc.source or scenario!r} is invalid:"] + list(exc.problems)))
    try:  # the options go through the scenario's own checks (ranges, budget, sonar range)
        if estimator is not None:
            sc = sc.with_changes(estimator=replace(sc.estimator, kind=estimator))
        if jerk is not None:
            sc = sc.with_changes(limits=replace(sc.limits, j_max=jerk))
        if policy is not None:
            sc = sc.with_changes(policy=policy)
        if seed is not None:
            sc = sc.with_changes(seed=seed)
        if no_obstacles:
            sc = sc.with_changes(obstacles=())
        if horizon is not None:
            sc = sc.with_changes(horizon=horizon)
        if max_wheel_speed is not None:
            sc = sc.with_changes(geometry=replace(sc.geometry, max_wheel_speed=max_wheel_speed))
    except ScenarioError as exc:
        fail(err, "\n  ".join([f"scenario {scenario!r} with these options is invalid:"] + list(exc.problems)))
    warn(err, sc)
    return sc


#: The commands that take a fleet file (said when a single-robot command is given one).
FLEET_COMMANDS = "simulate, compare, montecarlo, animate, plan, validate, ros2 fleet and ros2 sim --fleet"


def warn(err: Console, sc: Scenario) -> None:
    """Print the scenario's warnings (legal but suspicious settings), one line each, on stderr (at
    most :data:`MAX_WARNINGS`, then a count)."""
    from mecanum.scenario.spec import scenario_warnings

    for line in capped_warnings(scenario_warnings(sc)):
        plain(err, line, "yellow")


def header(console: Console, sc: Scenario, drawn: int | None = None) -> None:
    """The scenario's name and settings; ``drawn``: how many of a run's obstacles were drawn at random
    (the run's own scenario, ``result.scenario``, holds them explicitly)."""
    plain(console, f"scenario {sc.name}" + (f" — {sc.description}" if sc.description else ""))
    obstacles = f"{len(sc.obstacles)} obstacle(s)" + (f" ({drawn} drawn at random)" if drawn else "")
    ro = sc.random_obstacles
    if ro is not None:
        rates = sorted(set(ro.rates))
        rate = f"{rates[0]:g}" if len(rates) == 1 else f"{rates[0]:g}–{rates[-1]:g}"
        obstacles += f" + random blockages ({rate} /s, {ro.distribution} durations)"
    plain(
        console,
        f"seed {sc.seed}, Ts = {sc.controller.sample_time:g} s, poles {sc.controller.poles} rad/s, "
        f"policy {sc.policy}, {obstacles}"
        + (f", jerk-limited (j_max {sc.limits.j_max:g} m/s³)" if sc.limits.jerk_limited else "")
        + (f", wheel limit {sc.geometry.max_wheel_speed:g} rad/s" if sc.geometry.max_wheel_speed is not None else "")
        + (", Kalman estimator" if sc.estimator.enabled else ""),
    )


def wrote(console: Console, out: Path, written: list[str]) -> None:
    plain(console, f"wrote into {out}/: {', '.join(written)}")


def outcome(console: Console, err: Console, result) -> None:
    """Say what the run achieved (:func:`~mecanum.report.files.outcome_lines`): how well the robot
    followed, every goal it did not reach (bold yellow), a warning on stderr when it could not follow."""
    from mecanum.report.files import outcome_lines

    for level, line in outcome_lines(result):
        if level == "warn":
            plain(err, f"warning: {line}", "yellow")
        else:
            plain(console, line, "bold yellow" if level == "fail" else None)


def contacts(console: Console, result) -> None:
    """Say every contact with an obstacle, in bold red: a collision is never silent."""
    from mecanum.report.files import contact_lines

    for line in contact_lines(result):
        plain(console, line, "bold red")
