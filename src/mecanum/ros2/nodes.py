"""The bridge's two nodes on cyclonedds: ``drive`` (the live executor) and ``sim`` (a simulated robot).

Wire: DDS topics ``rt/<namespace>/<name>`` (``/clock`` is absolute: ``rt/clock``), the ROS 2 types of
:mod:`mecanum.ros2.types` (CDR), domain ``ROS_DOMAIN_ID`` (default 0). QoS as ROS 2's: reliable,
keep-last 10, volatile for ``cmd_vel``, ``delay``, ``joint_commands`` and ``/clock`` (the default
profile); best-effort keep-last 5 for ``odom`` (the sensor-data profile); reliable, keep-last 1,
transient-local for ``plan`` (a subscriber that comes later gets the current plan). ``cmd_vel`` is
geometry_msgs/TwistStamped by default (``BridgeConfig.cmd_vel_type``). The participants run with
:func:`cyclone_config`: Cyclone ignores Fast DDS's XTypes type information, so today's ROS 2
(Jazzy, Kilted) matches every topic with no configuration by the user.

Simulation time (the default): ``sim`` publishes ``odom`` for t_k and waits for the ``cmd_vel``
answering it; ``drive`` answers each new odom stamp once. If no answer comes within ``resend`` s
(an odom lost on the best-effort topic, or a drive not yet matched), ``sim`` publishes t_k again;
``drive`` ignores a stamp it has answered. So the pair runs as fast as the loop allows, and each
command is held exactly Ts. ``sim`` ends when no command has come for ``idle`` s after the first
(``drive`` has finished) or after ``duration`` s of simulated time. With ``real_time`` ``sim``
advances on the wall clock every Ts holding the latest command; ``drive`` then steps once per new odom.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mecanum.executor import ExecutorStep, MissionExecutor
from mecanum.model.kinematics import body_jacobian, body_jacobian_pinv, se2_exp_step, wheel_limit_scale, wrap_angle
from mecanum.model.missions import plan
from mecanum.ros2.conventions import JOINT_NAMES, to_ros2_order
from mecanum.scenario.spec import Scenario

__all__ = ["BridgeConfig", "DriveRun", "SimRun", "topic_name", "domain_id", "run_drive", "run_sim"]


def domain_id(environ: dict[str, str] | None = None) -> int:
    """The DDS domain: ``ROS_DOMAIN_ID`` (an integer 0–232), default 0. Raises ValueError naming it."""
    env = os.environ if environ is None else environ
    raw = env.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        d = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID: must be an integer 0-232, got {raw!r}") from None
    if not 0 <= d <= 232:
        raise ValueError(f"ROS_DOMAIN_ID: must be an integer 0-232, got {d}")
    return d


def topic_name(namespace: str, name: str) -> str:
    """The DDS topic of a ROS 2 topic: ``rt/`` + the namespace + name; a name starting with ``/``
    is absolute (the namespace is not applied)."""
    if name.startswith("/"):
        parts = [name.strip("/")]
    else:
        parts = [p for p in namespace.strip("/").split("/") if p] + [name.strip("/")]
    return "rt/" + "/".join(parts)


@dataclass(frozen=True)
class BridgeConfig:
    """Names and timing of the bridge.

    namespace : str — ROS namespace of the topics ("" none; "/robot1" → ``rt/robot1/cmd_vel``).
    cmd_vel, odom, delay, plan, joint_commands, clock : str — topic names (relative to the namespace
    unless they start with "/").
    domain : int or None — DDS domain (None: ``ROS_DOMAIN_ID``).
    cmd_vel_type : {"stamped", "unstamped"} — ``cmd_vel`` as geometry_msgs/TwistStamped (stamp = the
    sample's time, frame ``base_link``; what ``mecanum_drive_controller``'s ``~/reference`` takes) or
    geometry_msgs/Twist.
    real_time : bool — wall-clock mode (see the module notes).
    wait : float — s to wait for the other node before giving up.
    idle : float — s without a command after which ``sim`` ends (sim-time mode).
    resend : float — s after which ``sim`` publishes the same odom again (sim-time mode).
    odom_loss : float — impairment ``sim`` injects (sim-time mode): each odom it writes is dropped
    with this probability (0 ≤ p < 1; its own stream, ``default_rng([seed, 9])``), as a lossy link
    drops best-effort samples; the resend recovers the sample.
    latency : float — impairment ``sim`` injects (sim-time mode): s every odom (and /clock) is held
    before it is written, a one-way link delay.
    """

    namespace: str = ""
    cmd_vel: str = "cmd_vel"
    odom: str = "odom"
    delay: str = "delay"
    plan: str = "plan"
    joint_commands: str = "joint_commands"
    clock: str = "/clock"
    domain: int | None = None
    cmd_vel_type: str = "stamped"
    real_time: bool = False
    wait: float = 30.0
    idle: float = 2.0
    resend: float = 0.25
    odom_loss: float = 0.0
    latency: float = 0.0

    def topic(self, which: str) -> str:
        """The DDS topic name of ``which`` (a field name, e.g. "cmd_vel")."""
        return topic_name(self.namespace, getattr(self, which))

    def command_type(self) -> type:
        """The IDL type of ``cmd_vel``: :class:`~mecanum.ros2.types.TwistStamped` or ``Twist``."""
        from mecanum.ros2.types import Twist, TwistStamped

        if self.cmd_vel_type not in CMD_VEL_TYPES:
            raise ValueError(f"cmd_vel_type: must be one of {', '.join(CMD_VEL_TYPES)}, got {self.cmd_vel_type!r}")
        return TwistStamped if self.cmd_vel_type == "stamped" else Twist

    def command(self, xi, t: float):  # type: ignore[no-untyped-def]
        """The ``cmd_vel`` message of body twist ``xi`` (m/s, m/s, rad/s) at time ``t`` (s)."""
        from mecanum.ros2.types import Header, Twist, TwistStamped, Vector3, time_msg

        tw = Twist(Vector3(float(xi[0]), float(xi[1]), 0.0), Vector3(0.0, 0.0, float(xi[2])))
        return TwistStamped(Header(time_msg(t), "base_link"), tw) if self.cmd_vel_type == "stamped" else tw


#: The wire types of ``cmd_vel`` (``--cmd-vel-type``).
CMD_VEL_TYPES = ("stamped", "unstamped")


def body_twist(msg) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The body twist (vx, vy, wz; m/s, m/s, rad/s) of a ``cmd_vel`` message, stamped or not."""
    tw = getattr(msg, "twist", msg)
    return np.array([tw.linear.x, tw.linear.y, tw.angular.z])


#: Cyclone DDS's settings for today's ROS 2 (docs/ros2.md, "Interoperability"): ignore the XTypes
#: type information of eProsima's participants (vendor id 1.15: Fast DDS, ROS 2's default RMW). Fast
#: DDS 3 (ROS 2 Kilted) refuses Cyclone's TypeObjects of types with a sequence or an array
#: ("Inconsistent TypeObject") and Cyclone Fast DDS's ("invalid type object"), so no Odometry, Path
#: or Float64MultiArray crossed either way; without type information both match on the type's name,
#: as ROS 2's own RMWs do with each other (Fast DDS 2 / Jazzy too).
CYCLONE_COMPATIBILITY = ('<CycloneDDS><Domain Id="any"><Compatibility>'
                         '<IgnoreTypeInformation>1.15</IgnoreTypeInformation>'
                         '</Compatibility></Domain></CycloneDDS>')


def cyclone_config(environ: dict[str, str] | None = None) -> str:
    """The Cyclone DDS configuration of the bridge's domain: the user's ``CYCLONEDDS_URI`` (network
    interfaces, peers, …) when set, then :data:`CYCLONE_COMPATIBILITY` (Cyclone merges the parts)."""
    env = os.environ if environ is None else environ
    user = env.get("CYCLONEDDS_URI", "").strip()
    return f"{user},{CYCLONE_COMPATIBILITY}" if user else CYCLONE_COMPATIBILITY


#: The Cyclone domains this process created with :func:`cyclone_config`, by id: a Cyclone domain is
#: process-wide and deleting it deletes its participants, so it is kept for the process's life.
_DOMAINS: dict[int, object] = {}


def participant(domain: int):  # type: ignore[no-untyped-def]
    """A DDS participant on ``domain`` whose domain runs with :func:`cyclone_config` (created at the
    first participant of the process on that domain)."""
    from cyclonedds.core import DDSException
    from cyclonedds.domain import Domain, DomainParticipant

    if domain not in _DOMAINS:
        try:
            _DOMAINS[domain] = Domain(domain, cyclone_config())
        except DDSException:  # the domain exists already in this process (created outside the bridge)
            _DOMAINS[domain] = None
    return DomainParticipant(domain)


class _Node:
    """A participant with ROS 2's QoS profiles and readers that can be waited on."""

    def __init__(self, cfg: BridgeConfig, name: str = "mecanum") -> None:
        from cyclonedds.core import Policy, Qos
        from cyclonedds.util import duration

        self.cfg = cfg
        self.name = name
        self.dp = participant(domain_id() if cfg.domain is None else cfg.domain)
        self.gids: dict[str, list[bytes]] = {"reader": [], "writer": []}
        self._graph = None
        self.reliable = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10),
                            Policy.Durability.Volatile)
        self.sensor = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5), Policy.Durability.Volatile)
        # "latched", as ROS 2's transient-local topics (/map, /robot_description): a subscriber that
        # comes later still gets the last sample
        self.latched = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(1),
                           Policy.Durability.TransientLocal)

    def writer(self, which: str, kind: type, best_effort: bool = False, latched: bool = False):
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        qos = self.latched if latched else self.sensor if best_effort else self.reliable
        w = DataWriter(self.dp, Topic(self.dp, self.cfg.topic(which), kind), qos=qos)
        self.gids["writer"].append(w.guid.bytes)
        return w

    def reader(self, which: str, kind: type, best_effort: bool = False):
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        qos = self.sensor if best_effort else self.reliable
        rd = DataReader(self.dp, Topic(self.dp, self.cfg.topic(which), kind), qos=qos)
        self.gids["reader"].append(rd.guid.bytes)
        ws = WaitSet(self.dp)
        ws.attach(ReadCondition(rd, SampleState.Any | ViewState.Any | InstanceState.Any))
        return rd, ws

    def announce(self) -> None:
        """Say on ``ros_discovery_info`` that this participant is the ROS node ``name`` in the
        namespace, with its readers and writers — how ROS 2's graph learns node names (reliable,
        transient-local, keep-last 1, as rmw_dds_common's): ``ros2 node list`` and rclpy's
        ``get_node_names_and_namespaces`` then show it, and its topics' endpoints name it."""
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        from mecanum.ros2.types import Gid, NodeEntitiesInfo, ParticipantEntitiesInfo

        if self._graph is None:
            self._graph = DataWriter(self.dp, Topic(self.dp, "ros_discovery_info", ParticipantEntitiesInfo), qos=self.latched)
        ns = "/" + "/".join(p for p in self.cfg.namespace.strip("/").split("/") if p)
        info = NodeEntitiesInfo(ns, self.name, [Gid(list(g)) for g in self.gids["reader"]],
                                [Gid(list(g)) for g in self.gids["writer"]])
        self._graph.write(ParticipantEntitiesInfo(Gid(list(self.dp.guid.bytes)), [info]))

    @staticmethod
    def take(rd, ws, timeout: float) -> list:
        """Samples on ``rd``, waiting up to ``timeout`` s for the first."""
        from cyclonedds.util import duration

        got = [s for s in rd.take(N=64) if s is not None and not _is_invalid(s)]
        if got or timeout <= 0:
            return got
        ws.wait(duration(nanoseconds=int(timeout * 1e9)))
        return [s for s in rd.take(N=64) if s is not None and not _is_invalid(s)]


def answer_reaches(writer, reader, sample) -> bool:  # type: ignore[no-untyped-def]
    """Whether ``writer`` (cmd_vel) is matched to a reader of the participant that published
    ``sample`` (an odom taken from ``reader``). Lock-step answers each odom stamp once: an answer
    written before the robot's cmd_vel reader is matched (discovery is not symmetric: Fast DDS peers
    often match one direction first) would be dropped on a volatile topic and the pair would wait for
    ever; so a stamp is answered only once the answer can reach it (the robot resends it meanwhile)."""
    matched = writer.get_matched_subscriptions()
    if not matched:
        return False
    try:
        pub = reader.get_matched_publication_data(sample.sample_info.publication_handle)
        if pub is None:
            return True
        keys = {writer.get_matched_subscription_data(h).participant_key for h in matched}
        return pub.participant_key in keys
    except Exception:  # noqa: BLE001 - the DDS's discovery data not at hand: any match will do
        return True


#: How far a quaternion's norm may be from 1 and still be taken as a rotation (odometry).
QUATERNION_TOL = 0.01
#: How far beyond the scenario's path (m) an odometry position is still plausible.
EXTENT_MARGIN = 100.0


def path_extent(executor: MissionExecutor) -> float:
    """The largest |x| or |y| (m) odometry may report for ``executor``'s mission: its path's
    farthest coordinate plus :data:`EXTENT_MARGIN`."""
    pts = np.asarray(executor.nominal.path.points, dtype=float)
    return float(np.max(np.abs(pts))) + EXTENT_MARGIN if pts.size else EXTENT_MARGIN


def odom_pose(msg, extent: float) -> tuple[tuple[float, float, float], str]:  # type: ignore[no-untyped-def]
    """(x, y, θ) (m, m, rad) of a nav_msgs/Odometry, and "" — or, for an implausible one, NaNs (the
    executor then commands zero and flags a measurement fault) and why: a coordinate or quaternion
    component not finite, a position beyond ``extent`` (m), a quaternion whose norm is not 1 within
    :data:`QUATERNION_TOL` (a zero quaternion is no rotation)."""
    from mecanum.ros2.types import quaternion_yaw

    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    why = ""
    if not all(math.isfinite(v) for v in (p.x, p.y, q.x, q.y, q.z, q.w)):
        why = "odometry not finite"
    elif abs(p.x) > extent or abs(p.y) > extent:
        why = f"odometry position ({p.x:.3g}, {p.y:.3g}) m beyond the mission's extent ({extent:.3g} m)"
    elif abs(math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) - 1.0) > QUATERNION_TOL:
        why = "odometry orientation is not a unit quaternion"
    if why:
        return (math.nan, math.nan, math.nan), why
    return (p.x, p.y, quaternion_yaw(q)), ""


def twist_problem(xi: np.ndarray, v_max: float) -> str:
    """Why a commanded body twist (m/s, m/s, rad/s) is refused by ``sim``, or "": a component not
    finite, a speed over 10 × the robot's v_max (m/s), or a turn rate over 100 × v_max (rad/s, per m)."""
    if not np.all(np.isfinite(xi)):
        return "cmd_vel not finite"
    limit = 10.0 * v_max
    if math.hypot(xi[0], xi[1]) > limit or abs(xi[2]) > 10.0 * limit:
        return f"cmd_vel implausible (over {limit:g} m/s)"
    return ""


def _is_invalid(sample) -> bool:
    info = getattr(sample, "sample_info", None)
    return info is not None and not info.valid_data


# --------------------------------------------------------------------------------------------- sim

def save_sim_state(path: str | os.PathLike, doc: dict) -> None:
    """Write ``ros2 sim``'s state ``doc`` to ``path`` (JSON), replacing the file atomically (a kill
    leaves the previous state or the new one, never half of one)."""
    import json

    tmp = f"{os.fspath(path)}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(doc))
    os.replace(tmp, path)


def load_sim_state(path: str | os.PathLike) -> dict:
    """The state :func:`save_sim_state` wrote; ValueError naming the file when it is not one."""
    import json

    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        if not isinstance(doc, dict) or not {"k", "pose", "held", "rng", "loss_rng"} <= set(doc):
            raise ValueError("not a ros2 sim state")
        return doc
    except (OSError, ValueError) as exc:
        raise ValueError(f"{os.fspath(path)}: cannot resume from it ({exc})") from None


@dataclass
class SimRun:
    """What ``sim`` did: samples published (pose at each stamp), commands received; in sim-time mode
    each sample's answer time (s, wall clock: the sample's first odom written → its command taken,
    resends and the injected latency included) and the odoms dropped by ``cfg.odom_loss``."""

    times: list[float] = field(default_factory=list)
    states: list[np.ndarray] = field(default_factory=list)
    commands: int = 0
    reason: str = ""
    answer_times: list[float] = field(default_factory=list)
    dropped: int = 0
    refused: int = 0

    def answer_percentiles(self) -> tuple[float, float] | None:
        """p50 and p99 of :attr:`answer_times` (s), None with no answer."""
        if not self.answer_times:
            return None
        p50, p99 = np.percentile(np.asarray(self.answer_times), [50, 99])
        return float(p50), float(p99)


def run_sim(scenario: Scenario, cfg: BridgeConfig, *, seed: int | None = None, duration: float | None = None,
            should_stop: Callable[[], bool] = lambda: False, state: str | os.PathLike | None = None,
            resume: bool = False) -> SimRun:
    """The simulated robot: start at the plan's start pose; at each t_k = t0 + k Ts publish ``odom``
    (the true pose plus e_k ~ N(0, W) drawn from ``default_rng(seed)`` exactly as ``simulate`` draws
    it, covariance W; the twist field is the body twist last applied) and ``/clock``; move with the
    received body twist (m/s, m/s, rad/s) scaled within the wheel-speed limit, slip and wheel noise
    of the scenario, by the exact SE(2) step over Ts. ``duration`` (s of simulated time) bounds it.
    ``cfg.odom_loss`` and ``cfg.latency`` impair the link (sim-time mode only). A non-finite or implausible
    command (:func:`twist_problem`) is refused: the robot holds still for that sample, counted in
    ``refused``, never integrated.

    ``state`` (a file path): the simulated world is saved there before each sample (the sample
    index, the true pose, the command held, the noise generators' states; JSON, replaced
    atomically), and with ``resume`` read back first, so that a sim killed and started again goes
    on from the sample it was at — the robot where it stood, its noise stream where it was."""
    from mecanum.ros2.types import (
        Clock,
        Header,
        Odometry,
        Point,
        Pose,
        PoseWithCovariance,
        Twist,
        TwistWithCovariance,
        Vector3,
        time_msg,
        yaw_quaternion,
    )

    geom, act = scenario.geometry, scenario.actuation
    ts = float(scenario.controller.sample_time)
    t0 = float(scenario.global_mission.start_time)
    seed = scenario.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    wheel_rng = np.random.default_rng([seed, 2]) if act.wheel_speed_noise > 0 else None
    f = np.asarray(scenario.sensor.factor, dtype=float)
    w = np.asarray(scenario.sensor.matrix, dtype=float)
    cov = [0.0] * 36
    for i, a in enumerate((0, 1, 5)):
        for j, b in enumerate((0, 1, 5)):
            cov[6 * a + b] = float(w[i, j])
    jac, jpinv = body_jacobian(geom), body_jacobian_pinv(geom)
    v_max = float(scenario.limits.v_max)
    pose = plan(scenario.global_mission, scenario.limits, geom).path.pose(0.0)
    pose[2] = wrap_angle(pose[2])
    node = _Node(cfg, "mecanum_sim")
    odom_w = node.writer("odom", Odometry, best_effort=True)
    clock_w = node.writer("clock", Clock)
    cmd_r, cmd_ws = node.reader("cmd_vel", cfg.command_type())
    node.announce()
    if cfg.real_time and (cfg.odom_loss or cfg.latency):
        raise ValueError("odom_loss, latency: injected in simulation-time mode only")
    if not (0.0 <= cfg.odom_loss < 1.0 and 0.0 <= cfg.latency < math.inf):
        raise ValueError(f"odom_loss must be in [0, 1) and latency ≥ 0 s, got {cfg.odom_loss}, {cfg.latency}")
    loss_rng = np.random.default_rng([seed, 9])
    run = SimRun()
    held = np.zeros(3)
    last_cmd = time.monotonic()
    started = False
    k = 0
    if resume and state is not None:
        saved = load_sim_state(state)
        k, pose, held = int(saved["k"]), np.array(saved["pose"], dtype=float), np.array(saved["held"], dtype=float)
        rng.bit_generator.state = saved["rng"]
        loss_rng.bit_generator.state = saved["loss_rng"]
        if wheel_rng is not None and saved.get("wheel_rng") is not None:
            wheel_rng.bit_generator.state = saved["wheel_rng"]

    def measure() -> Odometry:
        z0, z1, z2 = rng.standard_normal(), rng.standard_normal(), rng.standard_normal()
        y = [pose[i] + ((z0 * f[i, 0] + z1 * f[i, 1]) + z2 * f[i, 2]) for i in range(3)]
        t = t0 + ts * k
        return Odometry(
            header=Header(stamp=time_msg(t), frame_id="odom"), child_frame_id="base_link",
            pose=PoseWithCovariance(Pose(Point(y[0], y[1], 0.0), yaw_quaternion(y[2])), cov),
            twist=TwistWithCovariance(Twist(Vector3(held[0], held[1], 0.0), Vector3(0.0, 0.0, held[2]))),
        )

    def move(xi: np.ndarray) -> None:
        nonlocal pose
        xi = xi * float(wheel_limit_scale(geom, xi))
        if act.slip > 0 or wheel_rng is not None:
            u = (1.0 - act.slip) * (jpinv @ xi)
            if wheel_rng is not None:
                u = u + act.wheel_speed_noise * wheel_rng.standard_normal(4)
            xi = jac @ u
        pose = se2_exp_step(pose, xi, ts)

    def publish(msg: Odometry) -> None:
        if cfg.latency > 0:
            time.sleep(cfg.latency)
        clock_w.write(Clock(msg.header.stamp))
        if cfg.odom_loss > 0 and loss_rng.random() < cfg.odom_loss:
            run.dropped += 1
            return
        odom_w.write(msg)

    deadline = time.monotonic() + cfg.wait
    next_tick = time.monotonic()
    while True:
        if should_stop():
            run.reason = "stopped"
            break
        if duration is not None and ts * k > duration + 1e-9:
            run.reason = "duration"
            break
        if state is not None:  # the world before sample k: what a restarted sim goes on from
            save_sim_state(state, {"k": k, "pose": [float(v) for v in pose], "held": [float(v) for v in held],
                                   "rng": rng.bit_generator.state, "loss_rng": loss_rng.bit_generator.state,
                                   "wheel_rng": None if wheel_rng is None else wheel_rng.bit_generator.state})
        msg = measure()
        run.times.append(t0 + ts * k)
        run.states.append(pose.copy())
        first_sent = time.monotonic()
        publish(msg)
        if cfg.real_time:
            next_tick += ts
            while True:
                for s in node.take(cmd_r, cmd_ws, max(0.0, next_tick - time.monotonic())):
                    held = body_twist(s)
                    run.commands += 1
                    started, last_cmd = True, time.monotonic()
                    if twist_problem(held, v_max):
                        run.refused += 1
                        held = np.zeros(3)
                if time.monotonic() >= next_tick:
                    break
            if started and time.monotonic() - last_cmd > cfg.idle:
                run.reason = "idle"
                break
            if not started and time.monotonic() > deadline:
                run.reason = "no command"
                break
            move(held)
            k += 1
            continue
        # simulation time: wait for the command answering t_k, publishing t_k again if it is slow
        answer = None
        sent = time.monotonic()
        while answer is None:
            got = node.take(cmd_r, cmd_ws, min(cfg.resend, 0.05))
            if got:
                answer = got[0]  # lock-step: one command per odom
                break
            now = time.monotonic()
            if started and now - last_cmd > cfg.idle:
                break
            if not started and now > deadline:
                break
            if should_stop():
                break
            if now - sent >= cfg.resend:
                publish(msg)
                sent = now
        if answer is None:
            run.reason = "idle" if started else "no command"
            run.times.pop()
            run.states.pop()
            break
        started, last_cmd = True, time.monotonic()
        run.answer_times.append(last_cmd - first_sent)
        run.commands += 1
        held = body_twist(answer)
        if twist_problem(held, v_max):
            run.refused += 1
            held = np.zeros(3)
        move(held)
        k += 1
    return run


# ------------------------------------------------------------------------------------------- drive

@dataclass
class DriveRun:
    """What ``drive`` did: one executor step per sample, the odom it answered, arrivals (s)."""

    steps: list[ExecutorStep] = field(default_factory=list)
    measured: list[tuple[float, float, float]] = field(default_factory=list)
    arrivals: list[float | None] = field(default_factory=list)
    plans: int = 0
    done: bool = False
    reason: str = ""
    faults: dict[str, int] = field(default_factory=dict)


def _path_msg(ex: MissionExecutor, t: float, spacing: float = 0.5):
    """The reference from ``t`` (s) to its end, a pose every ``spacing`` s, as nav_msgs/Path."""
    from mecanum.ros2.types import Header, Path, Point, Pose, PoseStamped, time_msg, yaw_quaternion

    prof = ex.reference_profile
    end = max(float(prof.t_end), t)
    times = np.append(np.arange(t, end, spacing), end)
    poses = []
    for tk in times:
        s = prof.state(float(tk))[0]
        x, y, th = ex.nominal.path.pose(float(s))
        poses.append(PoseStamped(Header(time_msg(float(tk)), "odom"), Pose(Point(float(x), float(y), 0.0), yaw_quaternion(float(th)))))
    return Path(Header(time_msg(t), "odom"), poses)


def run_drive(executor: MissionExecutor, cfg: BridgeConfig, *, should_stop: Callable[[], bool] = lambda: False,
              max_samples: int | None = None) -> DriveRun:
    """The executor as a node: for each new ``odom`` (x, y from the position, θ from the quaternion's
    yaw; its stamp, s, is the measurement's time in simulation-time mode, the reception's in
    real-time mode) one :meth:`MissionExecutor.step`, then ``cmd_vel`` (body twist J u, m/s, rad/s),
    ``delay`` (δ, s), ``joint_commands`` (rad/s, ros2_controllers' order FL, FR, RR, RL) and, at the
    start and at each stop or re-plan, ``plan``. Ends when the mission is done (then a zero twist),
    after ``cfg.wait`` s without a valid odom (a watchdog: hostile messages do not keep it alive),
    or at ``max_samples``. An implausible odom (:func:`odom_pose`) is answered with a zero command
    (the executor's measurement fault); in simulation time a stamp beyond the sample due next (plus
    ``cfg.wait``) is not answered: it cannot freeze the run. Both are counted in ``faults``."""
    from mecanum.ros2.types import (
        Float64,
        Float64MultiArray,
        MultiArrayDimension,
        MultiArrayLayout,
        Odometry,
        seconds,
    )

    ex = executor
    extent = path_extent(ex)
    node = _Node(cfg, "mecanum_drive")
    odom_r, odom_ws = node.reader("odom", Odometry, best_effort=True)
    cmd_w = node.writer("cmd_vel", cfg.command_type())
    delay_w = node.writer("delay", Float64)
    plan_w = node.writer("plan", type(_path_msg(ex, ex.t0)), latched=True)
    joints_w = node.writer("joint_commands", Float64MultiArray)
    layout = MultiArrayLayout([MultiArrayDimension("wheels: " + ",".join(JOINT_NAMES), 4, 4)], 0)
    run = DriveRun()
    ends = [pm.s_end for pm in ex.nominal.missions]
    run.arrivals = [None] * len(ends)
    node.announce()
    plan_w.write(_path_msg(ex, ex.t0))
    run.plans = 1
    answered = -math.inf
    last_odom = time.monotonic()
    while not ex.done:
        if should_stop():
            run.reason = "stopped"
            break
        if max_samples is not None and ex.k >= max_samples:
            run.reason = "max_samples"
            break
        got = node.take(odom_r, odom_ws, 0.05)
        if not got:
            if time.monotonic() - last_odom > cfg.wait:
                run.reason = f"no odom on {cfg.topic('odom')} for {cfg.wait:g} s"
                break
            continue
        msg = got[-1]
        stamp = seconds(msg.header.stamp)
        if not cfg.real_time:
            due = ex.t0 + ex.ts * ex.k
            ahead = [m for m in got if seconds(m.header.stamp) > due + cfg.wait]
            for _ in ahead:  # judged on arrival: a stamp from the future is no measurement of now
                run.faults["odom stamp from the future"] = run.faults.get("odom stamp from the future", 0) + 1
            fresh = [m for m in got if answered + 1e-12 < seconds(m.header.stamp) <= due + cfg.wait]
            if not fresh:
                continue  # a resend of a stamp already answered
            msg = fresh[0]
            if not answer_reaches(cmd_w, odom_r, msg):
                continue  # the robot's cmd_vel reader is not matched yet: answer its resend
            stamp = seconds(msg.header.stamp)
            answered = stamp
        meas, why = odom_pose(msg, extent)
        if why:
            run.faults[why.split(" (")[0]] = run.faults.get(why.split(" (")[0], 0) + 1
        else:
            last_odom = time.monotonic()  # the watchdog counts valid odometry only
        out = ex.step(meas, stamp=stamp if not cfg.real_time else None)
        xi = out.twist
        cmd_w.write(cfg.command(xi, out.time))
        delay_w.write(Float64(float(out.delay)))
        joints_w.write(Float64MultiArray(layout, to_ros2_order(out.wheel_speeds)))
        if out.replanned:
            plan_w.write(_path_msg(ex, out.time))
            run.plans += 1
        for i, s_end in enumerate(ends):
            if run.arrivals[i] is None and out.progress >= s_end - 1e-9:
                run.arrivals[i] = out.time
        run.steps.append(out)
        run.measured.append(meas)
    run.done = ex.done
    if run.done:
        run.reason = "done"
        cmd_w.write(cfg.command((0.0, 0.0, 0.0), ex.t0 + ex.ts * ex.k))  # stop the robot
        time.sleep(0.05)
    return run


# ------------------------------------------------------------------------------------------- fleet

def robot_config(cfg: BridgeConfig, robot: str) -> BridgeConfig:
    """The bridge config of a fleet's robot: its topics under ``<namespace>/<robot>`` (its own
    ``clock`` too: each robot of a simulated fleet runs its own lock-step)."""
    from dataclasses import replace

    ns = "/" + "/".join(p for p in (*cfg.namespace.strip("/").split("/"), robot) if p)
    return replace(cfg, namespace=ns, clock="clock")


def fleet_name_problems(names: Sequence[str]) -> list[str]:
    """The robots whose names cannot be ROS namespaces (letters, digits, ``_``; not starting with a
    digit), one line each naming the robot."""
    from mecanum.ros2.params import namespace_problem

    return [f"robots: {name!r} cannot name a ROS namespace ({namespace_problem(name)})" for name in names
            if namespace_problem(name) is not None or not name]


def run_sim_fleet(fleet, cfg: BridgeConfig, *, seed: int | None = None,  # type: ignore[no-untyped-def]
                  duration: float | None = None, should_stop: Callable[[], bool] = lambda: False,
                  robots: Sequence[str] | None = None, state: str | os.PathLike | None = None,
                  resume: bool = False) -> dict[str, SimRun]:
    """Every robot of ``fleet`` (or those named in ``robots``) simulated (:func:`run_sim`, one thread
    each) on its own topics (:func:`robot_config`), robot i's noise from
    :func:`~mecanum.fleet.scenario.robot_seed` as ``simulate_fleet`` draws it. ``state`` (a folder):
    each robot's state in ``<state>/<robot>.json``, read back with ``resume``."""
    import threading

    from mecanum.fleet.scenario import robot_seed

    seed = fleet.seed if seed is None else int(seed)
    runs: dict[str, SimRun] = {}

    def one(i: int, name: str, sc: Scenario) -> None:
        file = None if state is None else os.path.join(os.fspath(state), f"{name}.json")
        runs[name] = run_sim(sc, robot_config(cfg, name), seed=robot_seed(seed, i), duration=duration,
                             should_stop=should_stop, state=file, resume=resume)

    from mecanum.ros2.types import Clock, Odometry, Twist, TwistStamped

    for kind in (Odometry, Clock, Twist, TwistStamped):  # the types' XTypes data, built once before the threads
        kind.__idl__.populate()
        kind.__idl__.fill_type_data()
    participant(domain_id() if cfg.domain is None else cfg.domain)  # the domain, made once, before the threads
    chosen = [(i, r) for i, r in enumerate(fleet.robots) if robots is None or r.name in robots]
    if resume and state is not None:  # checked here, before the threads: ValueError naming the file
        for _, r in chosen:
            load_sim_state(os.path.join(os.fspath(state), f"{r.name}.json"))
    threads = [threading.Thread(target=one, args=(i, r.name, r.scenario), daemon=True) for i, r in chosen]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return {r.name: runs[r.name] for _, r in chosen}


@dataclass
class FleetRun:
    """What ``ros2 fleet`` did: per robot its arrivals (s) and samples answered; the robots lost
    (when, s) and those held at their gates by them when the run ended."""

    arrivals: dict[str, list[float | None]] = field(default_factory=dict)
    samples: dict[str, int] = field(default_factory=dict)
    lost: dict[str, float] = field(default_factory=dict)
    held: list[str] = field(default_factory=list)
    reason: str = ""
    faults: dict[str, int] = field(default_factory=dict)
    rejoined: dict[str, float] = field(default_factory=dict)


class _FleetEvents:
    """``<namespace>/fleet/events`` (mecanum_msgs/FleetEvent, reliable, keep-last 100): what the
    coordinator decided or learnt since the last :meth:`publish` — robots held at and released from
    gates, delay predictions, swaps, robots lost."""

    def __init__(self, cfg: BridgeConfig, fx) -> None:  # type: ignore[no-untyped-def]
        from cyclonedds.core import Policy, Qos
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        from mecanum.ros2.types import FleetEvent

        self.node = _Node(cfg, "mecanum_fleet")
        qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(100),
                  Policy.Durability.Volatile)
        self.writer = DataWriter(self.node.dp, Topic(self.node.dp, topic_name(cfg.namespace, "fleet/events"), FleetEvent),
                                 qos=qos)
        self.node.gids["writer"].append(self.writer.guid.bytes)
        self.node.announce()
        self.fx = fx
        self.held: dict[str, tuple[str, tuple[str, ...], float]] = {}
        self.seen = {"messages": 0, "swaps": 0}
        self.said: set[tuple] = set()

    def _send(self, t: float, kind: str, robot: str, event: str, others=(), value: float = 0.0) -> None:  # type: ignore[no-untyped-def]
        from mecanum.ros2.types import FleetEvent, time_msg

        self.writer.write(FleetEvent(time_msg(max(t, 0.0)), kind, robot, event, list(others), float(value)))

    def publish(self, t: float) -> None:
        """Publish what changed up to time ``t`` (s)."""
        co = self.fx.coordinator
        for m in co.messages[self.seen["messages"]:]:
            self._send(m.time, "delay", m.robot, m.event, (), m.delay)
        self.seen["messages"] = len(co.messages)
        for sw in co.swaps[self.seen["swaps"]:]:
            self._send(sw.time, "swap", sw.first, sw.zone, (sw.then,), sw.predicted_gain)
        self.seen["swaps"] = len(co.swaps)
        for name in self.fx.robots:
            gate = co.held_at(name)
            was = self.held.get(name)
            if was is not None and (gate is None or gate != was[0]):
                self._send(t, "released", name, was[0], was[1], t - was[2])
                del self.held[name]
            if gate is not None and name not in self.held:
                self.held[name] = (gate, co.waiting_for(name), t)
                self._send(t, "held", name, gate, self.held[name][1])
        for name, tl in self.fx.lost.items():
            if (name, tl) not in self.said:
                self.said.add((name, tl))
                self._send(tl, "lost", name, "lost", sorted(self.fx.held_by_lost()))
        for name, tr in self.fx.rejoined.items():
            if (name, tr, "rejoined") not in self.said:
                self.said.add((name, tr, "rejoined"))
                self._send(tr, "rejoined", name, "lost", ())


def run_fleet(fx, cfg: BridgeConfig, *, should_stop: Callable[[], bool] = lambda: False,  # type: ignore[no-untyped-def]
              rejoin: float = 0.0) -> FleetRun:
    """A fleet live over DDS: the fleet executor ``fx`` (:class:`~mecanum.executor.FleetExecutor`:
    the coordinator and one executor per robot) answers each robot's ``odom`` on its own topics
    (:func:`robot_config`) with its ``cmd_vel``, in time order across the robots (simulation time,
    lock-step: the robot whose sample is the earliest is answered first). A robot whose next odom
    does not come within ``cfg.wait`` s is lost (:meth:`FleetExecutor.lose`): the others go on, those
    that wait for it stop at their gate. With ``rejoin`` (s of wall clock), a lost robot whose odom
    comes again for the sample it was lost at (a restarted ``ros2 sim --resume``, a robot back on
    the network) rejoins (:meth:`FleetExecutor.rejoin`); the run waits that long for lost robots
    before it ends. What the coordinator decides is published on ``<namespace>/fleet/events``
    (:class:`~mecanum.ros2.types.FleetEvent`)."""
    from mecanum.ros2.types import Odometry, seconds

    nodes, readers, writers, answered = {}, {}, {}, {}
    extents = {name: path_extent(ex) for name, ex in fx.robots.items()}
    for name in fx.robots:
        rc = robot_config(cfg, name)
        node = _Node(rc, f"mecanum_fleet_{name}")
        nodes[name] = node
        readers[name] = node.reader("odom", Odometry, best_effort=True)
        writers[name] = (node.writer("cmd_vel", rc.command_type()), rc)
        node.announce()
        answered[name] = -math.inf
    run = FleetRun(arrivals={n: [None] * len(ex.nominal.missions) for n, ex in fx.robots.items()},
                   samples=dict.fromkeys(fx.robots, 0))
    events = _FleetEvents(cfg, fx)
    buffered: dict[str, dict[float, object]] = {n: {} for n in fx.robots}
    last_cmd: dict[str, object] = {}
    lost_at: dict[str, float] = {}  # wall clock

    def heard_again(name: str) -> bool:
        """A lost robot's odom for the sample it was lost at (or a resend of the one answered last,
        which the restarted robot never got: the command is sent again): it rejoins."""
        ex = fx.robots[name]
        due = ex.t0 + ex.ts * ex.k
        rd, ws = readers[name]
        for m in nodes[name].take(rd, ws, 0.0):
            st = seconds(m.header.stamp)
            if abs(st - answered[name]) < 1e-9 and name in last_cmd and answer_reaches(writers[name][0], rd, m):
                writers[name][0].write(last_cmd[name])
            elif abs(st - due) < 1e-9 and answer_reaches(writers[name][0], rd, m):
                buffered[name][round(st, 9)] = m
        return round(due, 9) in buffered[name]

    while not fx.done or (rejoin > 0 and fx.lost and any(time.monotonic() - lost_at[n] < rejoin for n in fx.lost)):
        if should_stop():
            run.reason = "stopped"
            break
        for name in list(fx.lost) if rejoin > 0 else ():
            if heard_again(name):
                run.rejoined[name] = fx.rejoin(name)
        if fx.lost:
            held = fx.held_by_lost()
            stuck = held and all(ex.done or n in fx.lost or n in held for n, ex in fx.robots.items())
            waiting = rejoin > 0 and any(time.monotonic() - lost_at[n] < rejoin for n in fx.lost)
            if (stuck or fx.done) and waiting:
                time.sleep(0.02)  # everyone left waits for a lost robot: give it time to come back
                continue
            if stuck:
                run.held = sorted(held)
                run.reason = "held by lost robots"
                break
        for name, t in fx.due():
            deadline = time.monotonic() + cfg.wait
            msg = None
            while msg is None:
                rd, ws = readers[name]
                for m in nodes[name].take(rd, ws, 0.02):
                    st = seconds(m.header.stamp)
                    if st > answered[name] + 1e-12 and answer_reaches(writers[name][0], rd, m):
                        buffered[name][round(st, 9)] = m
                msg = buffered[name].pop(round(t, 9), None)
                if msg is None and time.monotonic() > deadline:
                    break
            if msg is None:
                fx.lose(name, t)
                run.lost[name] = t
                run.rejoined.pop(name, None)
                lost_at[name] = time.monotonic()
                continue
            answered[name] = t
            buffered[name] = {k: v for k, v in buffered[name].items() if k > t}
            pose, why = odom_pose(msg, extents[name])
            if why:
                run.faults[why.split(" (")[0]] = run.faults.get(why.split(" (")[0], 0) + 1
            out = fx.step(name, pose, stamp=t)
            w, rc = writers[name]
            last_cmd[name] = rc.command(out.twist, out.time)
            w.write(last_cmd[name])
            run.samples[name] += 1
            ex = fx.robots[name]
            for i, pm in enumerate(ex.nominal.missions):
                if run.arrivals[name][i] is None and out.progress >= pm.s_end - 1e-9:
                    run.arrivals[name][i] = out.time
            if ex.done:
                w.write(rc.command((0.0, 0.0, 0.0), out.time + ex.ts))  # stop the robot
            events.publish(t)
    events.publish(max((ex.t0 + ex.ts * ex.k for ex in fx.robots.values()), default=0.0))
    run.reason = run.reason or ("done" if not fx.lost else "robots lost")
    time.sleep(0.05)
    return run
