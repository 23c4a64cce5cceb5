"""The DDS bridge (mecanum ros2): ROS 2 types and their CDR bytes, topic names, the controller YAML and
the wheel order at the boundary, and `ros2 sim` + `ros2 drive` as two processes on loopback, with a
third process that decodes the Twists with its own IDL definitions.

The sim draws its measurement noise from default_rng(seed) in the order simulate's compiled loop
does (three normals per sample, Y = X + L z summed in the same order), so the loopback run is the
in-process `simulate` run: the test compares against `simulate` itself, not a re-implementation."""

from __future__ import annotations

import json
import math
import os
import random
import re
import struct
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("cyclonedds")

from mecanum.model.kinematics import body_jacobian_pinv  # noqa: E402
from mecanum.ros2 import types as T  # noqa: E402
from mecanum.ros2.conventions import JOINT_NAMES, to_ros2_order  # noqa: E402
from mecanum.ros2.nodes import BridgeConfig, domain_id, topic_name  # noqa: E402
from mecanum.scenario.files import load_scenario  # noqa: E402
from mecanum.sim.simulate import simulate  # noqa: E402

CYCLONE_LO = (
    "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<Peers><Peer address=\"127.0.0.1\"/></Peers><MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>"
    "</Discovery></Domain></CycloneDDS>"
)

# The listener's own definitions of the ROS 2 types (not mecanum's): if drive's types were not
# ROS 2's names and layout, this process would not match the topic or would decode garbage.
#: The listeners' own imports and builtin_interfaces/Time (shared by the listener scripts of the tests).
LISTENER_BASE = textwrap.dedent('''
    import sys, time
    from dataclasses import dataclass, field
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.topic import Topic
    from cyclonedds.sub import DataReader
    from cyclonedds.core import Qos, Policy
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import float64, int32, sequence, uint32

    @dataclass
    class Stamp(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
        sec: int32
        nanosec: uint32
''')

LISTENER = LISTENER_BASE + textwrap.dedent('''
    @dataclass
    class V3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
        x: float64
        y: float64
        z: float64

    @dataclass
    class Tw(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
        linear: V3
        angular: V3

    @dataclass
    class Head(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
        stamp: Stamp
        frame_id: str

    @dataclass
    class TwS(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
        header: Head
        twist: Tw

    stamped = sys.argv[3] == "stamped"
    dp = DomainParticipant(int(sys.argv[1]))
    rd = DataReader(dp, Topic(dp, "rt/cmd_vel", TwS if stamped else Tw),
                    qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(100)))
    print("ready", flush=True)
    first = None
    last = time.monotonic()
    end = time.monotonic() + float(sys.argv[2])
    while time.monotonic() < end:
        got = [s for s in rd.take(N=100) if s is not None and hasattr(s, "twist" if stamped else "linear")]
        if stamped:
            assert all(s.header.frame_id == "base_link" for s in got)
            got = [s.twist for s in got]
        for s in got:
            print(repr(s.linear.x), repr(s.linear.y), repr(s.linear.z), repr(s.angular.x), repr(s.angular.y), repr(s.angular.z))
        if got:
            last = time.monotonic()
            first = first or last
        elif first is not None and time.monotonic() - last > 3.0:
            break
        time.sleep(0.002)
''')


@pytest.fixture
def dds_env(tmp_path):
    """The tests' own cyclonedds config (loopback only, no multicast) and a random domain."""
    cfg = tmp_path / "cyclonedds.xml"
    cfg.write_text(CYCLONE_LO)
    domain = random.Random().randrange(100, 230)
    env = dict(os.environ, CYCLONEDDS_URI=cfg.as_uri(), ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    return env, domain


def _mecanum(*args):
    return [sys.executable, "-m", "mecanum", *args]


def _kill(procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)


# ------------------------------------------------------------------ types, names, params (no network)

def _ros_shape_of_idl(tp):  # the field type of a cyclonedds IDL struct, as rosbags describes it
    import typing

    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl import types as idl

    if tp is str:
        return ("string",)
    if isinstance(tp, type) and issubclass(tp, IdlStruct):
        pkg, msg, _, name = tp.__idl_typename__.split("::")
        return ("name", f"{pkg}/{msg}/{name.rstrip('_')}")
    meta = typing.get_args(tp)[1]
    if isinstance(meta, idl.bounded_str):
        return ("string",)
    if isinstance(meta, idl.array):
        return ("array", _ros_shape_of_idl(meta.subtype), meta.length)
    if isinstance(meta, idl.sequence):
        return ("sequence", _ros_shape_of_idl(meta.subtype))
    return (meta,)  # a primitive: Annotated[float, "float64"]


def _ros_shape(node):  # a field type of rosbags' message definitions (ROS 2 Jazzy's)
    from rosbags.typesys.base import Nodetype

    kind, detail = node
    if kind == Nodetype.NAME:
        return ("name", detail)
    if kind == Nodetype.BASE:  # a .msg ``char`` is an IDL uint8 (rosidl's mapping; rmw_dds_common/Gid's bytes)
        return ("uint8",) if detail[0] == "char" else (detail[0],)
    return ("array", _ros_shape(detail[0]), detail[1]) if kind == Nodetype.ARRAY else ("sequence", _ros_shape(detail[0]))


def test_the_dds_types_are_the_ros_2_message_definitions():
    """Every IDL struct of mecanum.ros2.types has the fields of its ROS 2 message, in order and of the
    same types, as the message definitions rosbags ships (the bag's layouts are built from them)."""
    import dataclasses
    import typing

    from cyclonedds.idl import IdlStruct
    from rosbags.typesys import Stores, get_typestore

    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.ROS2_JAZZY)
    for f in sorted(T.MSG_DIR.glob("*.msg")):  # the project's own messages, parsed from their .msg text
        store.register(get_types_from_msg(f.read_text(encoding="utf-8"), f"mecanum_msgs/msg/{f.stem}"))
    defs = store.fielddefs
    structs = [c for c in vars(T).values() if isinstance(c, type) and issubclass(c, IdlStruct) and c is not IdlStruct]
    assert len(structs) >= 17
    for cls in structs:
        name = _ros_shape_of_idl(cls)[1]
        hints = typing.get_type_hints(cls, include_extras=True)
        ours = [(f.name, _ros_shape_of_idl(hints[f.name])) for f in dataclasses.fields(cls)]
        assert ours == [(n, _ros_shape(node)) for n, node in defs[name][1]], name


def test_type_names_are_ros2s():
    assert T.Twist.__idl_typename__ == "geometry_msgs::msg::dds_::Twist_"
    assert T.Odometry.__idl_typename__ == "nav_msgs::msg::dds_::Odometry_"
    assert T.Float64MultiArray.__idl_typename__ == "std_msgs::msg::dds_::Float64MultiArray_"
    assert T.Clock.__idl_typename__ == "rosgraph_msgs::msg::dds_::Clock_"
    assert T.Path.__idl_typename__ == "nav_msgs::msg::dds_::Path_"


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_twist_cdr_is_six_little_endian_doubles_after_the_encapsulation(xi):
    raw = T.Twist(T.Vector3(xi[0], xi[1], 0.5), T.Vector3(0.25, -0.125, xi[2])).serialize()
    assert raw == b"\x00\x01\x00\x00" + struct.pack("<6d", xi[0], xi[1], 0.5, 0.25, -0.125, xi[2])
    back = T.Twist.deserialize(raw)
    assert (back.linear.x, back.angular.z) == (xi[0], xi[2])


def test_clock_and_float64_multiarray_cdr():
    assert T.Clock(T.time_msg(12.5)).serialize() == b"\x00\x01\x00\x00" + struct.pack("<iI", 12, 500_000_000)
    raw = T.Float64MultiArray(data=[1.0, -2.0]).serialize()
    # dim (empty sequence), data_offset, data length, padding to 8, two doubles
    assert raw == b"\x00\x01\x00\x00" + struct.pack("<III", 0, 0, 2) + b"\x00" * 4 + struct.pack("<2d", 1.0, -2.0)


@settings(max_examples=30, deadline=None)
@given(st.floats(-math.pi + 1e-9, math.pi))
def test_yaw_survives_the_quaternion(theta):
    assert math.isclose(T.quaternion_yaw(T.yaw_quaternion(theta)), theta, abs_tol=1e-12)


def test_topic_names_and_domain():
    assert topic_name("", "cmd_vel") == "rt/cmd_vel"
    assert topic_name("/robot1", "cmd_vel") == "rt/robot1/cmd_vel"
    assert topic_name("/fab/robot1/", "odom") == "rt/fab/robot1/odom"
    assert topic_name("/robot1", "/clock") == "rt/clock"
    assert BridgeConfig(namespace="r2").topic("odom") == "rt/r2/odom"
    assert domain_id({}) == 0 and domain_id({"ROS_DOMAIN_ID": "42"}) == 42
    for bad in ("x", "-1", "233"):
        with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
            domain_id({"ROS_DOMAIN_ID": bad})


@settings(max_examples=40, deadline=None)
@given(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3, 3))
def test_wheel_order_is_ros2_controllers(vx, vy, wz):
    """ros2_controllers' mecanum_drive_controller inverse kinematics, written out from its source
    (front_left, front_right, rear_right, rear_left), against ours remapped."""
    g = load_scenario("paper").geometry
    ours = body_jacobian_pinv(g) @ np.array([vx, vy, wz])
    r, l = g.wheel_radius, g.lx + g.ly
    theirs = [(vx - vy - l * wz) / r, (vx + vy + l * wz) / r, (vx - vy + l * wz) / r, (vx + vy - l * wz) / r]
    np.testing.assert_allclose(to_ros2_order(ours), theirs, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="wheel_speeds"):
        to_ros2_order(ours[:3])


@pytest.mark.parametrize("name", ["paper", "fab-bay"])
def test_params_yaml(name):
    yaml = pytest.importorskip("yaml")
    sc = load_scenario(name)
    res = subprocess.run(_mecanum("ros2", "params", name), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    doc = yaml.safe_load(res.stdout)["mecanum_drive_controller"]["ros__parameters"]
    assert doc["kinematics"]["wheels_radius"] == sc.geometry.wheel_radius
    assert doc["kinematics"]["sum_of_robot_center_projection_on_X_Y_axis"] == pytest.approx(sc.geometry.lx + sc.geometry.ly, abs=1e-15)
    joints = [doc[f"{w}_wheel_command_joint_name"] for w in ("front_left", "front_right", "rear_right", "rear_left")]
    assert joints == list(JOINT_NAMES) and len(set(joints)) == 4
    assert doc["pose_covariance_diagonal"][0] == sc.sensor.matrix[0][0]


def test_bad_options_are_named(dds_env, tmp_path):
    env, _ = dds_env
    res = subprocess.run(_mecanum("ros2", "drive", "paper-clear", "--domain", "999", "--out", str(tmp_path / "o")),
                         capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 2 and "--domain" in res.stderr and not (tmp_path / "o").exists()
    res = subprocess.run(_mecanum("ros2", "sim", "paper-clear"), capture_output=True, text=True, timeout=120,
                         env=dict(env, ROS_DOMAIN_ID="nope"))
    assert res.returncode == 2 and "ROS_DOMAIN_ID" in res.stderr
    for cmd in ("drive", "sim"):
        res = subprocess.run(_mecanum("ros2", cmd, "paper-clear", "--cmd-vel-type", "twisty", "--out", str(tmp_path / "o"))
                             if cmd == "drive" else _mecanum("ros2", cmd, "paper-clear", "--cmd-vel-type", "twisty"),
                             capture_output=True, text=True, timeout=120, env=env)
        assert res.returncode == 2 and "--cmd-vel-type: must be one of stamped, unstamped" in res.stderr, res.stderr
        assert not (tmp_path / "o").exists()


def test_cyclone_config_keeps_the_users_and_ignores_fast_dds_type_information():
    from mecanum.ros2.nodes import CYCLONE_COMPATIBILITY, cyclone_config

    assert "<IgnoreTypeInformation>1.15</IgnoreTypeInformation>" in CYCLONE_COMPATIBILITY  # eProsima's vendor id
    assert cyclone_config({}) == CYCLONE_COMPATIBILITY
    assert cyclone_config({"CYCLONEDDS_URI": "file:///etc/dds.xml"}) == f"file:///etc/dds.xml,{CYCLONE_COMPATIBILITY}"


# ------------------------------------------------------------------------------ loopback processes

@pytest.mark.parametrize("name, cmd_type", [("paper-clear", "stamped"), ("paper", "unstamped")])
def test_sim_and_drive_on_loopback_give_the_in_process_run(name, cmd_type, dds_env, tmp_path):
    env, domain = dds_env
    out = tmp_path / "out"
    procs = []
    try:
        listener = subprocess.Popen([sys.executable, "-c", LISTENER, str(domain), "240", cmd_type], env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(listener)
        assert listener.stdout.readline().strip() == "ready"
        typed = () if cmd_type == "stamped" else ("--cmd-vel-type", cmd_type)  # stamped is the default
        sim = subprocess.Popen(_mecanum("ros2", "sim", name, "--idle", "3", *typed), env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(sim)
        drive = subprocess.Popen(_mecanum("ros2", "drive", name, "--out", str(out), *typed), env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(drive)
        d_out, d_err = drive.communicate(timeout=240)
        s_out, s_err = sim.communicate(timeout=60)
        l_out, _ = listener.communicate(timeout=60)
    finally:
        _kill(procs)
    assert drive.returncode == 0, d_err
    assert sim.returncode == 0, s_err
    assert sorted(p.name for p in out.iterdir()) == ["ros2-drive.manifest.json", "summary.json", "trajectory.csv"]

    res = simulate(load_scenario(name))
    ts = res.scenario.controller.sample_time
    summary = json.loads((out / "summary.json").read_text())
    got = [m["arrival_time"] for m in summary["missions"]]
    want = res.arrival_times()
    assert len(got) == len(want) and all(g is not None and abs(g - w) <= ts + 1e-9 for g, w in zip(got, want)), (got, want)
    # the sim's final true pose (printed at full precision) against simulate's
    m = re.search(r"final pose at ([\d.]+) s: x (\S+) m, y (\S+) m, theta (\S+) rad", s_out)
    assert m, s_out
    final = np.array([float(m.group(2)), float(m.group(3)), float(m.group(4))])
    assert np.hypot(*(final[:2] - res.state[-1, :2])) < 0.02, (final, res.state[-1])
    # the measurements drive answered: the same noise stream as simulate's, sample by sample
    traj = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    n = min(len(traj), res.time.size)
    assert n >= res.time.size - 1
    np.testing.assert_allclose(traj[:n, 0], res.time[:n], rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:n, 1:4], res.measurement[:n], rtol=0, atol=1e-6)
    np.testing.assert_allclose(traj[:n, 11:15], res.wheel_speeds[:n], rtol=0, atol=1e-6)
    if name == "paper":
        assert [e["kind"] for e in summary["events"]] == [e.kind for e in res.events]
    # the third process decoded drive's Twists with its own IDL: each is one of drive's commands
    rows = [tuple(float(v) for v in line.split()) for line in l_out.splitlines() if line.strip()]
    assert len(rows) > 100, l_out[-500:]
    sent = {tuple(r) for r in traj[:, 8:11]} | {(0.0, 0.0, 0.0)}
    assert all(r[2] == 0.0 and r[3] == 0.0 and r[4] == 0.0 for r in rows)
    assert all((r[0], r[1], r[5]) in sent for r in rows)
    assert len({(r[0], r[1], r[5]) for r in rows}) > 50


def test_drive_without_a_robot_gives_up_and_leaves_no_files(dds_env, tmp_path):
    env, _ = dds_env
    t0 = time.monotonic()
    res = subprocess.run(_mecanum("ros2", "drive", "paper-clear", "--wait", "1.5", "--out", str(tmp_path / "o")),
                         capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 2 and "no odom on rt/odom" in res.stderr, res.stderr
    assert not (tmp_path / "o").exists() and time.monotonic() - t0 < 60


def test_params_namespace_through_the_cli():
    from typer.testing import CliRunner

    from mecanum.cli.app import app

    out = CliRunner().invoke(app, ["ros2", "params", "fab-bay", "--namespace", "/fab/robot_1"])
    assert out.exit_code == 0, out.output
    assert "\n/fab/robot_1/controller_manager:\n" in out.output and "\n/fab/robot_1/mecanum_drive_controller:\n" in out.output
    assert "sum_of_robot_center_projection_on_X_Y_axis: 0.6  #" in out.output  # 0.28 + 0.32 as written
    bad = CliRunner().invoke(app, ["ros2", "params", "paper", "--namespace", "/robot 1"])
    assert bad.exit_code == 2 and "--namespace: must be a ROS namespace" in bad.output
