"""Command line: ``mecanum simulate | compare | montecarlo | animate | plan | validate | scenarios``.

Every command but ``scenarios`` also takes a fleet scenario (``[[robots]]``): its branch is in
:mod:`mecanum.fleet_cli`; a single-robot scenario runs as it always did.

Exit codes: 0 success, 2 bad input (scenario, options, unwritable output folder), 130 interrupted
(Ctrl-C), 143 terminated (SIGTERM), 129 hang-up: an interrupted command removes what it was writing
and leaves the files of an earlier run as they were.

Every option is checked before any work; every piece of user text printed (names, descriptions,
paths, values echoed in errors) is printed literally, never as console markup. The files of one run
appear in ``--out`` together (see :mod:`mecanum.report.outputs`).
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import types
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

# Only the standard library and typer are imported here: numpy, numba, pydantic, rich, matplotlib
# and the package's own modules are imported inside the commands that use them, so ``mecanum --help``
# and ``mecanum validate`` start in a fraction of the time a simulation needs.
if TYPE_CHECKING:
    from rich.console import Console

    from .scenario import Scenario

__all__ = ["app", "main"]

app = typer.Typer(
    name="mecanum",
    help="Plan, track and re-plan time-constrained missions of 4-mecanum-wheeled robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_BAD_INPUT = 2
#: Shown as the default of ``montecarlo --tolerance`` (s); a test holds it equal to
#: ``mecanum.metrics.ON_TIME_TOLERANCE``, which is imported only when the command runs.
TOLERANCE_DEFAULT_TEXT = "0.1"
#: Most runs of one ``montecarlo`` (each keeps ~200 bytes of figures for the statistics).
RUNS_MAX = 1_000_000
#: Most threads of one ``montecarlo``.
WORKERS_MAX = 1024
#: ``--tolerance`` at most this (s), the scenario's horizon range.
TOLERANCE_MAX = 1e7
#: ``animate --speed`` range (seconds of the run per second of GIF).
SPEED_RANGE = (0.01, 1e6)
#: Longest echo of a user value in an error message (characters).
ECHO_LIMIT = 60


def _console(stderr: bool = False) -> Console:
    """A console; 140 columns wide when writing to a pipe or file (rich's default there is 80)."""
    from rich.console import Console

    console = Console(stderr=stderr)
    return console if console.is_terminal else Console(stderr=stderr, width=140)


def _echo(value: object, limit: int = ECHO_LIMIT) -> str:
    """``repr(value)`` for an error message, shortened to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _plain(console: Console, text: str, style: str | None = None, *, end: str = "\n") -> None:
    """Print ``text`` literally: no markup, no highlighting (user text may hold ``[/]``)."""
    from rich.text import Text

    console.print(Text(text, style=style or ""), highlight=False, soft_wrap=True, end=end)


def _fail(console: Console, message: str) -> None:
    """Print ``error: <message>`` (the message literally) and exit 2."""
    from rich.text import Text

    console.print(Text.assemble(("error:", "bold red"), " ", message), highlight=False, soft_wrap=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _missing_parents(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, outermost first."""
    missing = []
    for p in (folder, *folder.parents):
        if p.exists() or p.is_symlink():
            break
        missing.append(p)
    return missing[::-1]


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders this command created, innermost first, as far as they are empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            break


def _check_names(err: Console, out: Path, names: Iterable[str], option: str = "--out") -> None:
    """Exit 2 when an output this command writes into ``out`` is a folder (or another non-file)."""
    for name in names:
        p = out / name
        if p.is_dir() or (p.exists() and not p.is_file()):
            _fail(err, f"{option}: {str(p)!r} is a folder (or not a regular file), where this command writes the file {name!r}; remove it or choose another {option}")


def _prepare_out(err: Console, out: Path, option: str = "--out") -> list[Path]:
    """Create the output folder (exit 2 when that fails); returns the folders created, for
    :func:`_remove_empty` should the command fail later."""
    if not str(out).strip():
        _fail(err, f"{option}: must name a folder, got an empty name")
    created: list[Path] = []
    try:
        created = _missing_parents(out)  # exists() raises for a name too long
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _remove_empty(created)
        _fail(err, f"{option}: cannot create folder {_echo(str(out))}: {exc.strerror}")
    if not out.is_dir():  # pragma: no cover - mkdir(exist_ok) raises for a file
        _fail(err, f"{option}: {str(out)!r} is not a folder")
    return created


@contextmanager
def _output(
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
    from .report.outputs import OutputFolder

    outputs = tuple(outputs)
    created = _prepare_out(err, out, option)
    _check_names(err, out, outputs + ((f"{command}.manifest.json",) if command else ()), option)
    folder = OutputFolder(out, command, outputs)
    try:
        folder.__enter__()
    except OSError as exc:
        _remove_empty(created)
        _fail(err, f"{option}: folder {str(out)!r} is not writable: {exc.strerror}")
    for line in folder.recovered:
        _plain(err, f"note: {line} in {out}", "yellow")
    state = types.SimpleNamespace(stage=folder.stage, written=[])
    try:
        yield state
        state.written = folder.commit()
    except BaseException:
        folder.__exit__(None, None, None)
        _remove_empty(created)
        raise
    folder.__exit__(None, None, None)


def _lean_cache_loads() -> None:
    """Let numba load the compiled loops from its cache without loading what only compiling needs.

    numba's first load of a cached function refreshes its CPU target: it imports and installs every
    implementation numba has (``numba.np.arraymath``, linalg, random, typed containers …; 0.2–0.3 s,
    and arraymath's import asks whether scipy's BLAS is there, which runs the whole
    ``scipy.linalg`` package). Machine code loaded from the cache needs none of it, only numba's
    runtime (NRT). In the command line's process, a cache load therefore initialises the runtime
    only; compiling (a cache miss, a new signature) still refreshes the target first
    (``numba.core.compiler.CompilerBase``), so nothing is lost. Without the numba internals this
    relies on (a numba other than the ones tested), this does nothing and numba refreshes as usual.
    """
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


def _simulation() -> types.ModuleType:
    """:mod:`mecanum.simulation`, its compiled loops loaded lean from numba's cache (:func:`_lean_cache_loads`)."""
    from . import simulation

    _lean_cache_loads()
    return simulation


def _simulate_one(err: Console, sc: Scenario, **kwargs: object):
    """``simulate(sc)``; a re-plan the limits cannot satisfy is reported (exit 2), not a traceback."""
    from .profiles import ProfileError

    from .scenario import ScenarioError

    try:
        return _simulation().simulate(sc, **kwargs)
    except ProfileError as exc:
        _fail(err, f"the run cannot be completed: {exc}")
    except ScenarioError as exc:  # the run's own scenario (its random obstacles drawn) is refused
        _fail(err, "\n  ".join([f"the run of seed {kwargs.get('seed', sc.seed)} cannot be made:"] + list(exc.problems)))


def _check_finite(err: Console, option: str, value: float | None, low: float, high: float, unit: str = "") -> None:
    """Exit 2 unless ``value`` (when given) is a finite number in [low, high]."""
    if value is None:
        return
    if not (math.isfinite(value) and low <= value <= high):
        _fail(err, f"{option}: must be a finite number in [{low:g}, {high:g}]{unit}, got {_echo(value)}")


def _check_seed(err: Console, seed: int | None, runs: int = 1, option: str = "--seed") -> None:
    """Exit 2 unless every seed ``seed`` … ``seed + runs − 1`` is in the scenario's seed range
    ([0, 2**63 − 1], :func:`mecanum.scenario.seed_problems`)."""
    if seed is None:
        return
    from .scenario import seed_problems

    problems = seed_problems(seed, runs, (option, "--runs"))
    if problems:
        _fail(err, "\n  ".join(problems))


def _fleet(scenario: str) -> bool:
    """Whether the scenario is a fleet (``[[robots]]``): the command's fleet branch runs (see
    :mod:`mecanum.fleet_cli`)."""
    from .fleet_cli import is_fleet

    return is_fleet(scenario)


def _fleet_cli() -> types.ModuleType:
    """:mod:`mecanum.fleet_cli`, the fleet branches of the commands."""
    from . import fleet_cli

    return fleet_cli


@app.callback()
def _root(verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Log progress.")] = False) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(message)s")


PolicyOption = Annotated[
    Optional[str],
    typer.Option(
        "--policy",
        help="Reconfiguration policy: catch-up, deadline or none; for a fleet none, independent or shared "
        "(default: the scenario's).",
    ),
]
SeedOption = Annotated[
    Optional[int], typer.Option("--seed", help="Noise seed in [0, 2**63 - 1] (default: the scenario's).", min=0)
]
OutOption = Annotated[Path, typer.Option("--out", help="Output folder.")]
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


def _check_common(
    err: Console, seed: int | None, policy: str | None, estimator: str | None, jerk: float | None
) -> None:
    """The options every command shares, checked before the scenario is loaded."""
    _check_seed(err, seed)
    if estimator is not None and estimator not in ("none", "kalman"):
        _fail(err, f"--estimator: must be none or kalman, got {_echo(estimator)}")
    if jerk is not None:
        from .scenario import RANGES

        problem = RANGES["jerk"].problem(jerk)
        if problem is not None:
            _fail(err, f"--jerk: {problem}")
    if policy is not None:
        from .reconfig import POLICIES

        if policy not in POLICIES:
            hint = " (a fleet policy; this scenario is a single robot's)" if policy in ("independent", "shared") else ""
            _fail(err, f"--policy: must be one of {', '.join(POLICIES)}, got {_echo(policy)}{hint}")


def _load(
    err: Console,
    scenario: str,
    seed: int | None,
    policy: str | None,
    no_obstacles: bool,
    estimator: str | None = None,
    jerk: float | None = None,
    horizon: float | None = None,
    max_wheel_speed: float | None = None,
) -> Scenario:
    """Check the options, load the scenario (exit 2 listing its problems) and apply the options."""
    _check_common(err, seed, policy, estimator, jerk)
    from .scenario import RANGES, ScenarioError, load_scenario

    for option, key, value in (("--horizon", "horizon", horizon), ("--max-wheel-speed", "wheel_speed", max_wheel_speed)):
        problem = None if value is None else RANGES[key].problem(value)
        if problem is not None:
            _fail(err, f"{option}: {problem}")

    try:
        sc = load_scenario(scenario)
    except ScenarioError as exc:
        _fail(err, "\n  ".join([f"scenario {exc.source or scenario!r} is invalid:"] + list(exc.problems)))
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
        _fail(err, "\n  ".join([f"scenario {scenario!r} with these options is invalid:"] + list(exc.problems)))
    _warn(err, sc)
    return sc


def _warn(err: Console, sc: Scenario) -> None:
    """Print the scenario's warnings (legal but suspicious settings), one line each, on stderr."""
    from .scenario import scenario_warnings

    for line in scenario_warnings(sc):
        _plain(err, f"warning: {line}", "yellow")


def _header(console: Console, sc: Scenario, drawn: int | None = None) -> None:
    """The scenario's name and settings; ``drawn``: how many of a run's obstacles were drawn at random
    (the run's own scenario, ``result.scenario``, holds them explicitly)."""
    _plain(console, f"scenario {sc.name}" + (f" — {sc.description}" if sc.description else ""))
    obstacles = f"{len(sc.obstacles)} obstacle(s)" + (f" ({drawn} drawn at random)" if drawn else "")
    ro = sc.random_obstacles
    if ro is not None:
        rates = sorted(set(ro.rates))
        rate = f"{rates[0]:g}" if len(rates) == 1 else f"{rates[0]:g}–{rates[-1]:g}"
        obstacles += f" + random blockages ({rate} /s, {ro.distribution} durations)"
    _plain(
        console,
        f"seed {sc.seed}, Ts = {sc.controller.sample_time:g} s, poles {sc.controller.poles} rad/s, "
        f"policy {sc.policy}, {obstacles}"
        + (f", jerk-limited (j_max {sc.limits.j_max:g} m/s³)" if sc.limits.jerk_limited else "")
        + (f", wheel limit {sc.geometry.max_wheel_speed:g} rad/s" if sc.geometry.max_wheel_speed is not None else "")
        + (", Kalman estimator" if sc.estimator.enabled else ""),
    )


def _wrote(console: Console, out: Path, written: list[str]) -> None:
    _plain(console, f"wrote into {out}/: {', '.join(written)}")


def _contacts(console: Console, result) -> None:
    """Say every contact with an obstacle, in bold red: a collision is never silent."""
    from .report.files import contact_lines

    for line in contact_lines(result):
        _plain(console, line, "bold red")


SIMULATE_FILES = ("summary.json", "trajectory.csv", "report.md")


@app.command("simulate")
def simulate_cmd(
    scenario: ScenarioArg = "paper",
    out: OutOption = Path("mecanum-out"),
    seed: SeedOption = None,
    policy: PolicyOption = None,
    no_obstacles: NoObstaclesOption = False,
    no_plots: NoPlotsOption = False,
    estimator: EstimatorOption = None,
    jerk: JerkOption = None,
    horizon: HorizonOption = None,
    max_wheel_speed: WheelLimitOption = None,
    bag: Annotated[
        bool, typer.Option("--bag", help="Also write the run as a rosbag2 folder (MCAP) --out/bag (needs mecanum[ros]).")
    ] = False,
) -> None:
    """Simulate a scenario: print the missions, the obstacles' delays and Table 2; write summary.json,
    trajectory.csv, report.md and the figures (and with --bag the rosbag2 folder bag/)."""
    console, err = _console(), _console(stderr=True)
    if _fleet(scenario):
        return _fleet_cli().simulate_fleet_cmd(
            console, err, scenario, out, seed=seed, policy=policy, no_obstacles=no_obstacles, no_plots=no_plots,
            estimator=estimator, jerk=jerk, horizon=horizon, max_wheel_speed=max_wheel_speed, bag=bag,
        )
    if bag:  # checked before any work: rosbags is there, and --out/bag is not someone else's folder
        import importlib.util

        from .report.outputs import read_manifest

        if importlib.util.find_spec("rosbags") is None:
            _fail(err, "--bag: needs the rosbags package: pip install 'mecanum[ros]'")
        ours = {f.get("name") for f in (read_manifest(out, "simulate") or {"files": []})["files"] if isinstance(f, dict)}
        if ((out / "bag").exists() or (out / "bag").is_symlink()) and "bag" not in ours:
            _fail(err, f"--bag: {str(out / 'bag')!r} exists and is not the bag of an earlier simulate run; remove it or choose another --out")
    sc = _load(err, scenario, seed, policy, no_obstacles, estimator, jerk, horizon, max_wheel_speed)
    from .report.files import FIGURE_NAMES

    outputs = SIMULATE_FILES + tuple(f"{name}.png" for name in FIGURE_NAMES)
    with _output(err, out, "simulate", outputs) as o:
        stage = o.stage
        result = _simulate_one(err, sc)
        from .report.files import write_summary, write_trajectory_csv
        from .report.markdown import write_report
        from .report.tables import mission_table, obstacle_table, table2

        run = result.scenario  # the run's own: its random obstacles drawn and explicit
        _header(console, run, drawn=len(run.obstacles) - len(sc.obstacles))
        console.print(mission_table(result))
        if run.obstacles:
            console.print(obstacle_table(result))
        console.print(table2(result))
        _plain(
            console,
            f"global mission: nominal end {result.plan.missions[-1].nominal_end:.2f} s, "
            f"lateness {'≥ ' if not result.completed else ''}{result.lateness:+.3f} s, max delay {result.delay.max():.3f} s",
        )
        if not result.completed:
            _plain(
                console,
                f"not completed: the run ended at {result.time[-1]:.2f} s (its horizon or sample budget) before the "
                "last goal; the lateness is a lower bound",
                "bold yellow",
            )
        _contacts(console, result)
        write_summary(result, stage / "summary.json")
        write_trajectory_csv(result, stage / "trajectory.csv")
        if bag:
            from .report.bag import BAG_DIR, write_bag

            write_bag(result, stage / BAG_DIR)
        figures: dict[str, Path] = {}
        if not no_plots:
            from .report.figures import save_all

            figures = {name: path.relative_to(stage) for name, path in save_all(result, stage).items()}
        write_report(result, stage / "report.md", figures)
    _wrote(console, out, o.written)


def _wheel_limit(peak: float) -> float | None:
    """80 % of the peak wheel speed ``peak`` (rad/s) the reference needs, to two significant digits
    and within the scenario's range [1e-3, 1e5] rad/s; None when the reference needs none (or an
    unusable amount)."""
    if not (math.isfinite(peak) and peak > 0):
        return None
    limit = float(f"{0.8 * peak:.2g}")
    return min(max(limit, 1e-3), 1e5)


@app.command("compare")
def compare_cmd(
    scenario: ScenarioArg = "paper",
    out: OutOption = Path("mecanum-out"),
    seed: SeedOption = None,
    no_plots: NoPlotsOption = False,
) -> None:
    """Run every reconfiguration policy on the same scenario and seed, then the scenario's policy with
    the estimator switched, the wheel-speed limit switched and the profile kind switched; print one
    table, write compare.json and compare.png."""
    console, err = _console(), _console(stderr=True)
    if _fleet(scenario):
        return _fleet_cli().compare_fleet_cmd(console, err, scenario, out, seed=seed, no_plots=no_plots)
    sc = _load(err, scenario, seed, None, False)
    with _output(err, out, "compare", ("compare.json", "compare.png")) as o:
        stage = o.stage
        import numpy as np

        from .kinematics import inverse_kinematics
        from .reconfig import POLICIES
        from .report.files import compare_row, write_json
        from .report.tables import compare_table

        def simulate(scenario: Scenario, **kwargs: object):
            return _simulate_one(err, scenario, **kwargs)

        results = [simulate(sc, policy=p) for p in POLICIES]
        rows = [compare_row(r) for r in results]
        base = results[POLICIES.index(sc.policy)]
        from .scenario import ScenarioError

        variants: list[tuple[str, Scenario]] = []

        def variant(label: str, **changes: object) -> None:
            """A variant of the scenario; one its own checks refuse is left out, saying why."""
            try:
                variants.append((label, sc.with_changes(**changes)))
            except (ScenarioError, ValueError) as exc:
                reason = "; ".join(getattr(exc, "problems", None) or [str(exc)])
                _plain(err, f"variant {label!r} left out: {reason}", "yellow")

        other = "none" if sc.estimator.enabled else "kalman"
        variant(f"{sc.policy}, estimator {other}", estimator=replace(sc.estimator, kind=other))
        g = sc.geometry
        if g.max_wheel_speed is None:
            planned = inverse_kinematics(g, base.reference_pose[:, 2], base.reference_velocity)
            limit = _wheel_limit(float(np.max(np.abs(planned))))  # 80 % of what the reference needs
            if limit is not None:
                variant(f"{sc.policy}, wheel limit {limit:g} rad/s", geometry=replace(g, max_wheel_speed=limit))
        else:
            variant(f"{sc.policy}, no wheel limit", geometry=replace(g, max_wheel_speed=None))
        if sc.limits.jerk_limited:
            variant(f"{sc.policy}, trapezoid", limits=replace(sc.limits, j_max=None))
        else:
            from .scenario import RANGES

            jerk = min(max(sc.limits.a_max, RANGES["jerk"].lo), RANGES["jerk"].hi)  # full acceleration in one second
            variant(f"{sc.policy}, jerk-limited {jerk:g} m/s³", limits=replace(sc.limits, j_max=jerk))
        extra = [(label, simulate(v)) for label, v in variants]
        extra_rows = [compare_row(r, label) for label, r in extra]
        _header(console, sc)
        console.print(compare_table(rows + extra_rows))
        for label, r in [(p, r) for p, r in zip(POLICIES, results)] + extra:
            from .report.files import contact_lines

            for line in contact_lines(r):
                _plain(console, f"{label}: {line}", "bold red")
        from .report.files import run_options

        doc = {"scenario": sc.name, "seed": sc.seed, "options": {**run_options(sc), "policy": None},
               "policies": rows, "variants": extra_rows}
        write_json(stage / "compare.json", doc)
        if not no_plots:
            from .report.figures import compare_figure, save_figure

            save_figure(
                compare_figure(results + [r for _, r in extra], list(POLICIES) + [label for label, _ in extra]),
                stage / "compare.png",
            )
    _wrote(console, out, o.written)


@app.command("montecarlo")
def montecarlo_cmd(
    scenario: ScenarioArg = "paper",
    runs: Annotated[
        int, typer.Option("--runs", help=f"Number of runs (seeds seed … seed+runs−1), 1 … {RUNS_MAX:,}.", min=1)
    ] = 1000,
    policy: Annotated[
        Optional[str],
        typer.Option(
            "--policy",
            help="Reconfiguration policy: catch-up, deadline or none (default: the scenario's); for a fleet none, "
            "independent or shared (default: all three).",
        ),
    ] = None,
    workers: Annotated[
        int, typer.Option("--workers", help="Threads (0: every core); for a fleet, the threads that track each run's robots.", min=0)
    ] = 1,
    seed: SeedOption = None,
    tolerance: Annotated[
        Optional[float],
        typer.Option("--tolerance", help="On time means at most this late (s).", show_default=TOLERANCE_DEFAULT_TEXT),
    ] = None,
    out: OutOption = Path("mecanum-out"),
    no_plots: NoPlotsOption = False,
    estimator: EstimatorOption = None,
    jerk: JerkOption = None,
    horizon: HorizonOption = None,
    max_wheel_speed: WheelLimitOption = None,
) -> None:
    """Many noisy runs (with the scenario's random obstacles): on-time probabilities, delay
    percentiles, Table 2 across runs, runs with contact; write montecarlo.json, montecarlo_runs.csv,
    montecarlo.png."""
    console, err = _console(), _console(stderr=True)
    if not 1 <= runs <= RUNS_MAX:
        _fail(err, f"--runs: must be an integer in [1, {RUNS_MAX}], got {_echo(runs)}")
    if not 0 <= workers <= WORKERS_MAX:
        _fail(err, f"--workers: must be an integer in [0, {WORKERS_MAX}] (0: every core), got {_echo(workers)}")
    _check_finite(err, "--tolerance", tolerance, 0.0, TOLERANCE_MAX, " s")
    _check_seed(err, seed, runs)
    if _fleet(scenario):
        return _fleet_cli().montecarlo_fleet_cmd(
            console, err, scenario, out, runs=runs, policy=policy, seed=seed, tolerance=tolerance, no_plots=no_plots,
            estimator=estimator, jerk=jerk, horizon=horizon, max_wheel_speed=max_wheel_speed,
            workers=(os.cpu_count() or 1) if workers == 0 else workers,
        )
    sc = _load(err, scenario, seed, policy, False, estimator, jerk, horizon, max_wheel_speed)
    _check_seed(err, sc.seed, runs, "--seed" if seed is not None else "seed (the scenario's)")
    if tolerance is None:
        from .metrics import ON_TIME_TOLERANCE

        tolerance = ON_TIME_TOLERANCE
    with _output(err, out, "montecarlo", ("montecarlo.json", "montecarlo_runs.csv", "montecarlo.png")) as o:
        stage = o.stage
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from .report.files import write_montecarlo
        from .report.tables import montecarlo_table

        simulate_batch = _simulation().simulate_batch
        seeds = range(sc.seed, sc.seed + runs)
        with Progress(
            TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
        ) as bar:
            task = bar.add_task("runs", total=runs)
            batch = simulate_batch(
                sc, seeds, workers=workers, block=64, progress=lambda done, total: bar.update(task, completed=done)
            )
        for failure in batch.failures:
            _plain(err, f"run with seed {failure.seed} failed, left out: {failure.reason}", "yellow")
        if len(batch) == 0:
            _fail(err, f"every run failed; the first: seed {batch.failures[0].seed}: {batch.failures[0].reason}")
        _header(console, sc)
        stats = batch.summary(tolerance)
        console.print(montecarlo_table(batch, stats))
        from .report.files import contact_count

        hit = contact_count(batch)
        if hit:
            _plain(console, f"{hit} of {len(batch)} runs had contact with an obstacle", "bold red")
        write_montecarlo(batch, stage, tolerance)
        if not no_plots:
            from .report.figures import montecarlo_figure, save_figure

            save_figure(montecarlo_figure(batch, tolerance), stage / "montecarlo.png")
    _wrote(console, out, o.written)


@app.command("animate")
def animate_cmd(
    scenario: ScenarioArg = "paper",
    out: Annotated[Path, typer.Option("--out", help="GIF file to write.")] = Path("mecanum-out/run.gif"),
    fps: Annotated[float, typer.Option("--fps", help="Frames per second of the GIF (0.1 … 60).")] = 10.0,
    speed: Annotated[
        float, typer.Option("--speed", help="Speed-up: seconds of the run per second of GIF (0.01 … 1e6).")
    ] = 10.0,
    width: Annotated[int, typer.Option("--width", help="Width in pixels.", min=100, max=4000)] = 960,
    height: Annotated[int, typer.Option("--height", help="Height in pixels.", min=100, max=4000)] = 540,
    max_frames: Annotated[
        Optional[int],
        typer.Option(
            "--max-frames",
            help="Most frames of the GIF (default: the scenario's [budget] max_frames, 3,000 unless set).",
            min=1,
        ),
    ] = None,
    seed: SeedOption = None,
    policy: PolicyOption = None,
    no_obstacles: NoObstaclesOption = False,
) -> None:
    """Animate a run as a GIF: the chassis and wheels, the reference as a ghost, obstacles, a clock and the delay."""
    console, err = _console(), _console(stderr=True)
    _check_finite(err, "--fps", fps, 0.1, 60.0)
    _check_finite(err, "--speed", speed, *SPEED_RANGE)
    if max_frames is not None:
        from .scenario import RANGES

        problem = RANGES["max_frames"].problem(max_frames)
        if problem is not None:
            _fail(err, f"--max-frames: {problem}")
    if out.suffix.lower() != ".gif":
        _fail(err, f"--out: must name a .gif file, got {str(out)!r}")
    if _fleet(scenario):
        return _fleet_cli().animate_fleet_cmd(
            console, err, scenario, out, fps=fps, speed=speed, width=width, height=height, max_frames=max_frames,
            seed=seed, policy=policy, no_obstacles=no_obstacles,
        )
    sc = _load(err, scenario, seed, policy, no_obstacles)
    if max_frames is None:
        max_frames = sc.budget.max_frames

    from .missions import plan
    from .report.animation import frame_count

    def over_budget(n: int, span: float, what: str) -> None:
        _fail(
            err,
            f"--max-frames: the GIF needs {what}{n:,} frames ({span:g} s of the run at --fps {fps:g} and "
            f"--speed {speed:g}), more than --max-frames {max_frames:,}; raise --speed, lower --fps or raise --max-frames",
        )

    nominal = plan(sc.global_mission, sc.limits, sc.geometry)  # the run lasts at least this long
    t0 = sc.global_mission.start_time
    shortest = nominal.end_time - t0 if sc.horizon is None else min(sc.horizon, nominal.end_time - t0)
    if frame_count(shortest, fps, speed) > max_frames:
        over_budget(frame_count(shortest, fps, speed), shortest, "at least ")
    with _output(err, out.parent, None, (out.name,)) as o:
        result = _simulate_one(err, sc)
        span = float(result.time[-1] - result.time[0])
        n = frame_count(span, fps, speed)
        if n > max_frames:
            over_budget(n, span, "")
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from .report.animation import animate

        _contacts(console, result)
        with Progress(
            TextColumn("rendering"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=err, transient=True
        ) as bar:
            task = bar.add_task("frames", total=n)
            animate(
                result, o.stage / out.name, fps=fps, speed=speed, width=width, height=height, max_frames=max_frames,
                progress=lambda i, total: bar.update(task, completed=i + 1),
            )
    _plain(console, f"wrote {out}: {n} frames, {width}x{height} px, {fps:g} fps, {speed:g}x")


@app.command("validate")
def validate_cmd(scenario: Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.")]) -> None:
    """Check a scenario: print every problem, one line each naming the field (exit 2), or "ok"."""
    if _fleet(scenario):
        return _fleet_cli().validate_fleet(scenario)
    from .scenario import ScenarioError, load_scenario

    # plain lines, no markup: no need to load rich
    try:
        sc = load_scenario(scenario)
    except ScenarioError as exc:
        for problem in exc.problems:
            typer.echo(problem, err=True)
        typer.echo(f"{len(exc.problems)} problem(s) in {exc.source or scenario}", err=True)
        raise typer.Exit(EXIT_BAD_INPUT) from None
    from .scenario import scenario_warnings

    for line in scenario_warnings(sc):
        typer.echo(f"warning: {line}", err=True)
    n = len(sc.global_mission.missions)
    typer.echo(f"ok: {sc.name} ({n} mission(s), {len(sc.obstacles)} obstacle(s))")


@app.command("plan")
def plan_cmd(
    scenario: ScenarioArg = "paper",
    strict: Annotated[bool, typer.Option("--strict", help="Exit 1 when a mission is shorter than its t_min.")] = False,
    jerk: JerkOption = None,
) -> None:
    """Show the nominal plan without simulating: t_min, slack, cruise speed and times per mission."""
    from .missions import plan
    from .report.tables import plan_table

    console, err = _console(), _console(stderr=True)
    if _fleet(scenario):
        return _fleet_cli().plan_fleet_cmd(console, err, scenario, strict, jerk)
    sc = _load(err, scenario, None, None, False, None, jerk)
    nominal = plan(sc.global_mission, sc.limits, sc.geometry)
    _header(console, sc)
    console.print(plan_table(nominal))
    late = [pm for pm in nominal.missions if not pm.feasible]
    _plain(
        console,
        f"global mission: nominal end {nominal.missions[-1].nominal_end:.2f} s, "
        f"planned end {nominal.end_time:.2f} s"
        + (f"; {len(late)} mission(s) shorter than t_min" if late else "; every mission feasible"),
    )
    if strict and late:
        raise typer.Exit(1)


@app.command("scenarios")
def scenarios_cmd(
    show: Annotated[
        Optional[str], typer.Option("--show", help="Print this built-in scenario's TOML (to start a file of your own).")
    ] = None,
) -> None:
    """List the built-in scenarios (fleets marked), or print one."""
    from importlib import resources

    from .scenario import builtin_scenarios

    console, err = _console(), _console(stderr=True)
    names = builtin_scenarios("all")
    fleets = set(builtin_scenarios("fleet"))
    if show is not None:
        if show not in names:
            _fail(err, f"--show: no built-in scenario {_echo(show)} (built-ins: {', '.join(names)})")
        text = resources.files("mecanum").joinpath("scenarios").joinpath(f"{show}.toml").read_text("utf-8")
        sys.stdout.write(text)
        return
    from rich.text import Text

    for name, description in names.items():
        console.print(Text.assemble((name, "bold"), "  ", ("(fleet) " if name in fleets else ""), description), highlight=False)


class _Terminated(SystemExit):
    """SIGTERM, SIGHUP or SIGINT turned into an exception, so the command's cleanup runs (exit 128 +
    the signal's number: 143, 129, 130)."""


def _on_signal(signum: int, frame: object) -> None:
    signal.signal(signum, signal.SIG_DFL)  # a second signal ends the process at once
    raise _Terminated(128 + signum)


@contextmanager
def _signals() -> Iterator[None]:
    """While the command runs, SIGTERM, SIGHUP and Ctrl-C (SIGINT) raise :class:`_Terminated`: the
    command's cleanup runs, then it exits 143, 129 or 130; the previous handlers are restored after."""
    from .report.outputs import handled_signals

    try:
        previous = {s: signal.signal(s, _on_signal) for s in handled_signals()}
    except ValueError:  # pragma: no cover - not the main thread
        previous = {}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


# ``mecanum sweep`` lives in its own module (stdlib + typer at import, the rest inside the command).
from .sweep_cli import sweep_cmd as _sweep_cmd  # noqa: E402

app.command("sweep")(_sweep_cmd)
from .ros2_cli import ros2_app as _ros2_app  # noqa: E402
app.add_typer(_ros2_app, name="ros2")


def main() -> None:
    """Entry point of the ``mecanum`` console script."""
    with _signals():
        try:
            app(prog_name="mecanum", standalone_mode=True)
        except _Terminated as exc:
            name = {130: "interrupted (SIGINT)", 143: "terminated (SIGTERM)", 129: "hung up (SIGHUP)"}.get(int(exc.code), "terminated")
            print(f"mecanum: {name}", file=sys.stderr)
            raise SystemExit(exc.code) from None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
