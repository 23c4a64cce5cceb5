"""``mecanum ros2``: the DDS bridge's commands ``drive``, ``sim`` and ``params`` (registered on
:data:`mecanum.cli.app.app`). cyclonedds (``pip install 'mecanum[ros]'``) is imported when ``drive`` or
``sim`` runs; ``params`` needs nothing beyond the scenario. Exit codes: 0 done; 1 ``sim`` got no
command; 2 bad input, cyclonedds missing, or ``drive`` stopped before the mission ended (no odom
for --wait s; nothing is left in --out)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from mecanum.cli.common import out_path

__all__ = ["ros2_app", "DRIVE_FILES"]

ros2_app = typer.Typer(help="ROS 2 bridge over DDS (cyclonedds): drive a robot, simulate one, print the controller YAML.",
                       no_args_is_help=True, add_completion=False, rich_markup_mode=None)
#: The files ``mecanum ros2 drive`` writes into ``--out`` (with ``ros2-drive.manifest.json``).
DRIVE_FILES = ("summary.json", "trajectory.csv")

ScenarioArg = Annotated[str, typer.Argument(help="Scenario file (TOML) or built-in name.", show_default=True)]
NamespaceOption = Annotated[str, typer.Option("--namespace", help="ROS namespace of the topics (e.g. /robot1).")]
DomainOption = Annotated[Optional[int], typer.Option("--domain", help="DDS domain (default: ROS_DOMAIN_ID, else 0).")]
RealTimeOption = Annotated[bool, typer.Option("--real-time", help="Run on the wall clock (Ts) instead of simulation time.")]
WaitOption = Annotated[float, typer.Option("--wait", help="Seconds to wait for the other node.")]
CmdVelOption = Annotated[str, typer.Option("--cmd-vel", help="Command topic (body twist; its type: --cmd-vel-type).")]
CmdVelTypeOption = Annotated[str, typer.Option(
    "--cmd-vel-type", help="stamped: geometry_msgs/TwistStamped (stamp = the sample's time, frame base_link; what "
                           "mecanum_drive_controller's ~/reference takes since Jazzy); unstamped: geometry_msgs/Twist.")]
OdomOption = Annotated[str, typer.Option("--odom", help="Odometry topic (nav_msgs/Odometry).")]


def _config(err, namespace: str, domain: int | None, real_time: bool, wait: float, cmd_vel_type: str = "stamped",
            **names):
    from mecanum.cli.common import fail
    from mecanum.ros2.nodes import CMD_VEL_TYPES, BridgeConfig, domain_id

    if cmd_vel_type not in CMD_VEL_TYPES:
        fail(err, f"--cmd-vel-type: must be one of {', '.join(CMD_VEL_TYPES)}, got {cmd_vel_type!r}")

    if domain is not None and not 0 <= domain <= 232:
        fail(err, f"--domain: must be an integer 0-232, got {domain}")
    if domain is None:
        try:
            domain = domain_id()
        except ValueError as exc:
            fail(err, str(exc))
    if not wait > 0:
        fail(err, f"--wait: must be > 0 (s), got {wait}")
    from mecanum.ros2.params import namespace_problem, topic_problem

    if (problem := namespace_problem(namespace)) is not None:  # before any DDS call
        fail(err, f"--namespace: {problem}, got {namespace!r}")
    for option, value in names.items():
        if (problem := topic_problem(value)) is not None:
            fail(err, f"--{option.replace('_', '-')}: {problem}, got {value!r}")
    return BridgeConfig(namespace=namespace, domain=domain, real_time=real_time, wait=wait, cmd_vel_type=cmd_vel_type,
                        **names)


def _need_dds(err) -> None:
    import importlib.util

    from mecanum.cli.common import fail

    if importlib.util.find_spec("cyclonedds") is None:
        fail(err, "ros2: needs the cyclonedds package: pip install 'mecanum[ros]'")


@ros2_app.command("params")
def params_cmd(scenario: ScenarioArg = "paper",
               namespace: Annotated[str, typer.Option(
                   "--namespace", help="The controller's namespace (e.g. /robot1): nodes named /robot1/...")] = "") -> None:
    """Print the ros2_controllers mecanum_drive_controller YAML for the scenario's robot
    (wheels_radius R_w in m, sum_of_robot_center_projection_on_X_Y_axis = lx + ly in m, joints FL, FR, RR, RL)."""
    from mecanum.cli.common import fail, load_checked, make_console
    from mecanum.ros2.params import controller_yaml, namespace_problem

    err = make_console(stderr=True)
    if (problem := namespace_problem(namespace)) is not None:
        fail(err, f"--namespace: {problem}, got {namespace!r}")
    sc = load_checked(err, scenario, None, None, False, command="mecanum ros2 params")
    typer.echo(controller_yaml(sc, namespace=namespace), nl=False)


@ros2_app.command("sim")
def sim_cmd(
    scenario: ScenarioArg = "paper",
    seed: Annotated[Optional[int], typer.Option("--seed", help="Noise seed (default: the scenario's).")] = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="Stop after this many s of simulated time.")] = None,
    idle: Annotated[float, typer.Option("--idle", help="Stop when no cmd_vel came for this many s (after the first).")] = 2.0,
    namespace: NamespaceOption = "",
    domain: DomainOption = None,
    real_time: RealTimeOption = False,
    wait: WaitOption = 30.0,
    cmd_vel: CmdVelOption = "cmd_vel",
    cmd_vel_type: CmdVelTypeOption = "stamped",
    odom: OdomOption = "odom",
    fleet: Annotated[Optional[str], typer.Option(
        "--fleet", help="A fleet scenario (file or built-in): simulate every robot, each on its own topics "
                        "<namespace>/<robot>/… (the scenario argument is then not used).")] = None,
    robot: Annotated[Optional[list[str]], typer.Option(
        "--robot", help="With --fleet: simulate only this robot (repeat for more; a process per robot).")] = None,
    odom_loss: Annotated[float, typer.Option(
        "--odom-loss", help="Impair the link: drop each odom with this probability (0 ≤ p < 1; simulation time; "
                            "the resend recovers it).")] = 0.0,
    latency: Annotated[float, typer.Option(
        "--latency", help="Impair the link: hold each odom this many s before writing it (simulation time).")] = 0.0,
    state: Annotated[Optional[Path], typer.Option(
        "--state", help="With --fleet: keep each robot's simulated world in DIR/<robot>.json, before every "
                        "sample (so that a killed sim can --resume).")] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="With --state: go on from the saved world (the robot where it stood, its noise where it "
                         "was), as a robot restarted after a crash.")] = False,
) -> None:
    """A simulated robot: subscribes cmd_vel, integrates the exact SE(2) model, publishes odom (the
    scenario's noise W, same stream as simulate) and /clock; one sample per command (simulation time)
    or every Ts (--real-time). Ends after --duration s, or --idle s without a command."""
    from mecanum.cli.common import check_seed, fail, load_checked, make_console, plain

    err, console = make_console(stderr=True), make_console()
    _need_dds(err)
    if duration is not None and not duration > 0:
        fail(err, f"--duration: must be > 0 (s), got {duration}")
    if not idle > 0:
        fail(err, f"--idle: must be > 0 (s), got {idle}")
    check_seed(err, seed)
    if not 0.0 <= odom_loss < 1.0:
        fail(err, f"--odom-loss: must be a probability 0 ≤ p < 1, got {odom_loss}")
    if not 0.0 <= latency <= 10.0:
        fail(err, f"--latency: must be 0-10 s, got {latency}")
    if real_time and (odom_loss or latency):
        fail(err, "--odom-loss, --latency: injected in simulation time only (not with --real-time)")
    impair = {"odom_loss": odom_loss, "latency": latency}
    if (state is not None or resume) and fleet is None:
        fail(err, "--state, --resume: need --fleet (a fleet's robots keep their worlds)")
    if resume and state is None:
        fail(err, "--resume: needs --state DIR (where the worlds were kept)")
    if state is not None:
        if resume:
            missing = [r for r in (robot or []) if not (state / f"{r}.json").is_file()]
            if not state.is_dir() or missing or not robot:
                fail(err, f"--resume: no saved world in {str(state)!r} for "
                          f"{', '.join(missing) if missing else 'the robots (give --robot)'}")
        else:
            try:
                state.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                fail(err, f"--state: cannot create folder {str(state)!r}: {exc.strerror}")
    if fleet is not None:
        _sim_fleet(console, err, fleet, seed=seed, duration=duration, idle=idle, namespace=namespace, domain=domain,
                   real_time=real_time, wait=wait, cmd_vel_type=cmd_vel_type, robots=robot, impair=impair,
                   state=state, resume=resume)
        return
    if robot:
        fail(err, "--robot: needs --fleet (the robot of which fleet?)")
    sc = load_checked(err, scenario, None, None, False, command="mecanum ros2 sim (without --fleet)")
    cfg = _config(err, namespace, domain, real_time, wait, cmd_vel_type, cmd_vel=cmd_vel, odom=odom)
    from dataclasses import replace

    from mecanum.ros2.nodes import run_sim

    cfg = replace(cfg, idle=idle, **impair)
    run = run_sim(sc, cfg, seed=seed, duration=duration)
    plain(console, f"ros2 sim: {len(run.times)} samples, {run.commands} commands, ended: {run.reason} "
           f"(domain {cfg.domain}, {cfg.topic('cmd_vel')} → {cfg.topic('odom')})" + _answers(run))
    if run.states:
        x, y, th = (float(v) for v in run.states[-1])
        plain(console, f"final pose at {run.times[-1]:.2f} s: x {x!r} m, y {y!r} m, theta {th!r} rad")
    if run.commands == 0:
        plain(err, f"ros2 sim: no command on {cfg.topic('cmd_vel')} within {wait:g} s", "red")
        raise typer.Exit(1)


def _answers(run) -> str:  # type: ignore[no-untyped-def]
    """``; answers p50 … ms, p99 … ms`` (odom written → its command taken), and the odoms dropped."""
    pct = run.answer_percentiles()
    out = "" if pct is None else f"; answers p50 {pct[0] * 1e3:.2f} ms, p99 {pct[1] * 1e3:.2f} ms"
    out += f"; {run.dropped} odom dropped (--odom-loss)" if run.dropped else ""
    return out + (f"; {run.refused} command(s) refused (not finite or implausible: held still)" if run.refused else "")


def _fleet_loaded(err, source: str, seed: int | None = None, policy: str | None = None,  # type: ignore[no-untyped-def]
                  what: str = "scenario"):
    """The fleet of ``source``, checked (exit 2 naming ``what`` for a single robot's scenario, the
    fleet's problems, or robots whose names cannot be ROS namespaces)."""
    from mecanum.cli.common import fail
    from mecanum.cli.fleet import is_fleet, load_fleet_checked
    from mecanum.ros2.nodes import fleet_name_problems
    from mecanum.scenario.files import read_document
    from mecanum.scenario.problems import ScenarioError

    try:
        read_document(source, "all")
        readable = True
    except ScenarioError:
        readable = False  # load_fleet_checked says why
    if readable and not is_fleet(source):
        fail(err, f"{what}: {source!r} is a single robot's scenario, not a fleet ([[robots]])"
                  + ("; ros2 drive and ros2 sim take it" if what == "scenario" else "; drop --fleet"))
    fleet, _ = load_fleet_checked(err, source, seed=seed, policy=policy)
    if problems := fleet_name_problems(fleet.names):
        fail(err, "\n  ".join([f"scenario {source!r} cannot run over ROS 2:"] + problems))
    return fleet


def _sim_fleet(console, err, source: str, *, seed, duration, idle, namespace, domain, real_time, wait,  # type: ignore[no-untyped-def]
               cmd_vel_type, robots=None, impair=None, state=None, resume=False) -> None:
    from dataclasses import replace

    from mecanum.cli.common import fail, plain
    from mecanum.ros2.nodes import run_sim_fleet

    if real_time:
        fail(err, "--real-time: a simulated fleet runs on simulation time only (lock-step with ros2 fleet)")
    fleet = _fleet_loaded(err, source, seed, what="--fleet")
    unknown = [r for r in robots or () if r not in fleet.names]
    if unknown:
        fail(err, f"--robot: no robot named {unknown[0]!r} in {source!r} (robots: {', '.join(fleet.names)})")
    cfg = replace(_config(err, namespace, domain, False, wait, cmd_vel_type), idle=idle, **(impair or {}))
    try:
        runs = run_sim_fleet(fleet, cfg, seed=seed, duration=duration, robots=robots or None, state=state, resume=resume)
    except ValueError as exc:  # a saved world that is not one
        fail(err, f"--resume: {exc}")
    for name, run in runs.items():
        line = f"{name}: {len(run.times)} samples, {run.commands} commands, ended: {run.reason}" + _answers(run)
        if run.states:
            x, y, th = (float(v) for v in run.states[-1])
            line += f"; final pose at {run.times[-1]:.2f} s: x {x!r} m, y {y!r} m, theta {th!r} rad"
        plain(console, line)
    if not any(r.commands for r in runs.values()):
        plain(err, f"ros2 sim --fleet: no command within {wait:g} s", "red")
        raise typer.Exit(1)


@ros2_app.command("fleet")
def fleet_cmd(
    scenario: Annotated[str, typer.Argument(help="Fleet scenario file (TOML) or built-in name.")],
    seed: Annotated[Optional[int], typer.Option("--seed", help="The fleet's seed (default: the scenario's).")] = None,
    policy: Annotated[Optional[str], typer.Option("--policy", help="none, independent, shared or reorder (default: the scenario's).")] = None,
    namespace: NamespaceOption = "",
    domain: DomainOption = None,
    wait: Annotated[float, typer.Option("--wait", help="Seconds without a robot's odom before it is lost.")] = 30.0,
    cmd_vel_type: CmdVelTypeOption = "stamped",
    rejoin: Annotated[float, typer.Option(
        "--rejoin", help="Seconds to wait for a lost robot to come back (its odom again for the sample it was lost "
                         "at, e.g. ros2 sim --fleet ... --resume) before ending; 0: do not wait.")] = 0.0,
) -> None:
    """A fleet live over DDS: the fleet coordinator and one live executor per robot in this process,
    each robot on its own topics <namespace>/<robot>/odom and cmd_vel (ros2 sim --fleet stands in for
    them); simulation time, in lock-step. A robot silent for --wait s is lost: the robots that wait for
    it stop at their gate, the others go on (exit 1)."""
    from mecanum.cli.common import announce_compiling, check_seed, make_console, plain
    from mecanum.executor import FleetExecutor
    from mecanum.ros2.nodes import run_fleet

    err, console = make_console(stderr=True), make_console()
    _need_dds(err)
    check_seed(err, seed)
    fleet = _fleet_loaded(err, scenario, seed, policy)
    cfg = _config(err, namespace, domain, False, wait, cmd_vel_type)
    announce_compiling(err)
    fx = FleetExecutor(fleet)
    if not 0.0 <= rejoin <= 86400.0:
        from mecanum.cli.common import fail

        fail(err, f"--rejoin: must be 0-86400 s, got {rejoin}")
    run = run_fleet(fx, cfg, rejoin=rejoin)
    dec = fx.coordinator.decisions()
    for name in fleet.names:
        arr = ", ".join("—" if a is None else f"{a:.2f}" for a in run.arrivals[name])
        lost = ""
        if name in run.lost:
            lost = (f", lost at {run.lost[name]:.2f} s, rejoined at {run.rejoined[name]:.2f} s" if name in run.rejoined
                    else f", LOST at {run.lost[name]:.2f} s")
        plain(console, f"{name}: {run.samples[name]} samples, arrivals {arr} s{lost}")
    for w in dec.waits:
        until = "never" if w.until != w.until else f"{w.until:.2f}"
        plain(console, f"wait: {w.robot} at {w.gate} for {', '.join(w.waits_for)} from {w.since:.2f} to {until} s")
    for sw in dec.swaps:
        plain(console, f"swap: t = {sw.time:.2f} s, {sw.zone}: {sw.first} before {sw.then}")
    plain(console, f"ros2 fleet: {run.reason} (domain {cfg.domain}, policy {fleet.policy})")
    for why, n in run.faults.items():
        plain(err, f"ros2 fleet: {n} odom refused: {why} (answered with a zero command)", "yellow")
    gone = {n: t for n, t in run.lost.items() if n not in run.rejoined}
    if gone:
        held = f"; held at their gates by them: {', '.join(run.held)}" if run.held else ""
        plain(err, "ros2 fleet: lost " + ", ".join(f"{n} at {t:.2f} s" for n, t in gone.items()) + held, "red")
        raise typer.Exit(1)


@ros2_app.command("drive")
def drive_cmd(
    scenario: ScenarioArg = "paper",
    out: Annotated[Path, typer.Option("--out", help="Output folder.", parser=out_path)] = Path("mecanum-out"),
    policy: Annotated[Optional[str], typer.Option("--policy", help="catch-up, deadline or none (default: the scenario's).")] = None,
    namespace: NamespaceOption = "",
    domain: DomainOption = None,
    real_time: RealTimeOption = False,
    wait: WaitOption = 30.0,
    cmd_vel: CmdVelOption = "cmd_vel",
    cmd_vel_type: CmdVelTypeOption = "stamped",
    odom: OdomOption = "odom",
) -> None:
    """The live executor as a ROS 2 node: subscribes odom, publishes cmd_vel, delay, plan and
    joint_commands; writes summary.json and trajectory.csv into --out when the mission ends (exit 0)."""
    from mecanum.cli.common import fail, load_checked, make_console, output_folder, plain, wrote

    err, console = make_console(stderr=True), make_console()
    _need_dds(err)
    sc = load_checked(err, scenario, None, policy, False, command="mecanum ros2 drive")
    cfg = _config(err, namespace, domain, real_time, wait, cmd_vel_type, cmd_vel=cmd_vel, odom=odom)
    from mecanum.cli.common import announce_compiling
    from mecanum.executor import MissionExecutor
    from mecanum.ros2.nodes import run_drive

    announce_compiling(err)
    ex = MissionExecutor(sc)
    with output_folder(err, out, "ros2-drive", DRIVE_FILES) as o:
        run = run_drive(ex, cfg)
        if not run.done:
            fail(err, f"ros2 drive: mission not done after {len(run.steps)} samples: {run.reason}")
        _write(o.stage, sc, ex, run)
        for name, arrival in zip((pm.mission.name for pm in ex.nominal.missions), run.arrivals):
            plain(console, f"{name}: arrival {arrival:.2f} s" if arrival is not None else f"{name}: not reached")
        plain(console, f"ros2 drive: done at {run.steps[-1].time:.2f} s, delay {ex.delay:+.3f} s, {run.plans} plans")
        for why, n in run.faults.items():
            plain(err, f"ros2 drive: {n} odom refused: {why}", "yellow")
    wrote(console, out, o.written)


def _write(stage: Path, sc, ex, run) -> None:
    """summary.json (missions with arrivals, s) and trajectory.csv (one row per step) of a drive run."""
    import numpy as np

    from mecanum.report.files import write_json, write_text_atomic

    missions = [
        {"name": pm.mission.name, "goal": list(pm.mission.goal), "nominal_end": pm.nominal_end,
         "arrival_time": a, "delay_at_arrival": None if a is None else a - pm.nominal_end}
        for pm, a in zip(ex.nominal.missions, run.arrivals)
    ]
    doc = {
        "scenario": sc.name, "source": "ros2 drive", "sample_time": ex.ts, "samples": len(run.steps),
        "missions": missions, "final_delay": ex.delay, "max_delay": max((s.delay for s in run.steps), default=0.0),
        "events": [{"time": t, "kind": kind, "obstacles": list(names)} for t, kind, names in ex.events],
        "invalid_measurements": sum(not s.valid for s in run.steps), "plans": run.plans,
        "refused_odometry": dict(run.faults),
    }
    write_json(stage / "summary.json", doc)
    cols = "time,x_meas,y_meas,theta_meas,x_ref,y_ref,theta_ref,delay,vx_cmd,vy_cmd,wz_cmd,u_fl,u_fr,u_rl,u_rr,valid"
    lines = [cols]
    for s, m in zip(run.steps, run.measured):
        vals = [s.time, *m, *s.reference, s.delay, *s.twist, *s.wheel_speeds]
        lines.append(",".join(repr(float(v)) for v in vals) + ("," + str(int(s.valid))))
    write_text_atomic(stage / "trajectory.csv", "\n".join(lines) + "\n")
    del np
