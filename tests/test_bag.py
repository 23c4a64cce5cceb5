"""rosbag2 / MCAP export (issue 13, part 2): ``simulate --bag`` and :mod:`mecanum.ros2.bag`.

The bag is read back with rosbags and with Foxglove's ``mcap`` + ``mcap-ros2-support``; its numbers
are held to trajectory.csv and to the result; the CDR written from numpy to rosbags' serialiser;
the block writer to rosbags' own writer, byte for byte; a folder output to the commit protocol.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import mecanum.ros2.bag as bagmod
from mecanum.cli.app import app
from mecanum.model.kinematics import ActuationModel, body_twist, se2_exp_step
from mecanum.report.outputs import COMMIT_PREFIX, STAGE_PREFIX, OutputFolder, read_manifest, recover
from mecanum.ros2.bag import (
    BAG_DIR,
    TOPICS,
    BagOptions,
    bag_messages,
    cdr_layout,
    topic_name,
    write_bag,
)
from mecanum.ros2.conventions import JOINT_NAMES, ROS2_FROM_OURS
from mecanum.scenario.files import load_scenario
from mecanum.sim.simulate import simulate

rosbags = pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
FIXED = [(t, m) for t, m in TOPICS if t != "plan"]


def _csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return {name: np.array([float(r[i]) for r in rows[1:]]) for i, name in enumerate(rows[0])}


def _read_rosbags(folder: Path) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([folder], default_typestore=TYPESTORE) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    out["__types__"] = types  # type: ignore[assignment]
    return out


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``mecanum simulate paper --bag --no-plots``: the out folder."""
    out = tmp_path_factory.mktemp("bag") / "out"
    res = CliRunner().invoke(app, ["simulate", "paper", "--bag", "--no-plots", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def paper_result():
    return simulate(load_scenario("paper"))


@pytest.fixture(scope="module")
def read_back(cli_run):
    return _read_rosbags(cli_run / BAG_DIR)


def test_simulate_bag_writes_a_rosbag2_folder_listed_in_the_manifest(cli_run):
    names = sorted(p.name for p in cli_run.iterdir())
    assert names == sorted(["bag", "report.md", "summary.json", "trajectory.csv", "simulate.manifest.json"])
    assert sorted(p.name for p in (cli_run / BAG_DIR).iterdir()) == ["bag.mcap", "metadata.yaml"]
    doc = read_manifest(cli_run, "simulate")
    entry = next(f for f in doc["files"] if f["name"] == "bag")
    assert entry["bytes"] == sum(p.stat().st_size for p in (cli_run / BAG_DIR).iterdir())
    meta = (cli_run / BAG_DIR / "metadata.yaml").read_text()
    assert "storage_identifier: mcap" in meta


def test_rosbags_reads_every_topic_with_its_type_and_one_message_per_sample(cli_run, read_back):
    traj = _csv(cli_run / "trajectory.csv")
    n = traj["time"].size
    assert read_back["__types__"] == {topic_name(t): m for t, m in TOPICS}
    for topic, _ in FIXED:
        assert len(read_back[f"/{topic}"]) == n, topic
    summary = json.loads((cli_run / "summary.json").read_text())
    assert summary  # the run's own files sit beside the bag
    stamps = [s for topic in read_back if topic.startswith("/") for s, _ in read_back[topic]]
    assert min(stamps) == round(traj["time"][0] * 1e9) and max(stamps) == round(traj["time"][-1] * 1e9)


def test_odom_equals_trajectory_csv(cli_run, read_back):
    traj = _csv(cli_run / "trajectory.csv")
    odom = read_back["/odom"]
    t = np.array([s for s, _ in odom]) * 1e-9
    hdr = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in odom])
    x = np.array([m.pose.pose.position.x for _, m in odom])
    y = np.array([m.pose.pose.position.y for _, m in odom])
    th = np.array([_yaw(m.pose.pose.orientation) for _, m in odom])
    np.testing.assert_allclose(t, traj["time"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(hdr, traj["time"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(x, traj["x"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(y, traj["y"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (th - traj["theta"]))), 0.0, atol=1e-9)
    assert {m.header.frame_id for _, m in odom} == {"odom"} and {m.child_frame_id for _, m in odom} == {"base_link"}


def test_other_topics_equal_trajectory_csv(cli_run, read_back):
    traj = _csv(cli_run / "trajectory.csv")
    meas = read_back["/odom_measured"]
    np.testing.assert_allclose([m.pose.pose.position.x for _, m in meas], traj["meas_x"], atol=1e-9, rtol=0)
    np.testing.assert_allclose([m.pose.pose.position.y for _, m in meas], traj["meas_y"], atol=1e-9, rtol=0)
    ref = read_back["/reference"]
    np.testing.assert_allclose([m.pose.position.x for _, m in ref], traj["ref_x"], atol=1e-9, rtol=0)
    dth = np.array([_yaw(m.pose.orientation) for _, m in ref]) - traj["ref_theta"]
    np.testing.assert_allclose(np.angle(np.exp(1j * dth)), 0.0, atol=1e-9)
    np.testing.assert_allclose([m.data for _, m in read_back["/delay"]], traj["delay"], atol=1e-9, rtol=0)
    tf = read_back["/tf"]
    assert all(len(m.transforms) == 1 for _, m in tf)
    np.testing.assert_allclose([m.transforms[0].transform.translation.x for _, m in tf], traj["x"], atol=1e-9, rtol=0)
    assert {(m.transforms[0].header.frame_id, m.transforms[0].child_frame_id) for _, m in tf} == {("odom", "base_link")}


def test_joint_states_use_ros2_controllers_names_and_order(cli_run, read_back):
    traj = _csv(cli_run / "trajectory.csv")
    assert JOINT_NAMES == ("front_left_wheel_joint", "front_right_wheel_joint", "rear_right_wheel_joint", "rear_left_wheel_joint")
    js = read_back["/joint_states"]
    assert {tuple(m.name) for _, m in js} == {JOINT_NAMES}
    column = {"front_left": "w_fl", "front_right": "w_fr", "rear_left": "w_rl", "rear_right": "w_rr"}
    vel = np.array([m.velocity for _, m in js])
    for i, name in enumerate(JOINT_NAMES):
        np.testing.assert_allclose(vel[:, i], traj[column[name.removesuffix("_wheel_joint")]], atol=1e-12, rtol=0)
    # position: the wheel angle, ∫ω dt with ω held over each sample
    pos = np.array([m.position for _, m in js])
    dt = np.diff(traj["time"])
    np.testing.assert_allclose(np.diff(pos, axis=0), vel[:-1] * dt[:, None], atol=1e-9, rtol=0)
    assert np.all(pos[0] == 0)


def test_wheel_order_mapping_is_a_permutation_swapping_the_rear_wheels():
    ours = ("FL", "FR", "RL", "RR")
    assert tuple(ours[i] for i in ROS2_FROM_OURS) == ("FL", "FR", "RR", "RL")


def test_twists_are_body_frame_and_odom_twist_moves_the_pose(paper_result, read_back):
    r = paper_result
    cmd = np.array([[m.linear.x, m.linear.y, m.angular.z] for _, m in read_back["/cmd_vel"]])
    np.testing.assert_allclose(cmd, body_twist(r.scenario.geometry, r.wheel_speeds), atol=1e-12, rtol=0)
    odom = read_back["/odom"]
    xi = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z] for _, m in odom])
    assert {m.twist.twist.linear.z for _, m in odom} == {0.0}
    # ideal wheels: the true twist is the command's
    np.testing.assert_allclose(xi, cmd, atol=1e-9, rtol=0)
    # and it is the twist that takes X_k to X_k+1 in one exact SE(2) step
    ts = r.scenario.controller.sample_time
    nxt = se2_exp_step(r.state[:-1], xi[:-1], ts)
    np.testing.assert_allclose(nxt[:, :2], r.state[1:, :2], atol=1e-9, rtol=0)
    np.testing.assert_allclose(np.angle(np.exp(1j * (nxt[:, 2] - r.state[1:, 2]))), 0, atol=1e-9)


def test_odom_twist_with_slipping_wheels_is_the_true_one():
    sc = load_scenario("paper").with_changes(obstacles=(), actuation=ActuationModel(slip=0.2))
    r = simulate(sc)
    rows = bag_messages(r)["odom"]
    msgs = [TYPESTORE.deserialize_cdr(rows[k].tobytes(), "nav_msgs/msg/Odometry") for k in range(0, len(rows) - 1, 97)]
    xi = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z] for m in msgs])
    cmd = body_twist(sc.geometry, r.wheel_speeds[: len(rows) - 1 : 97])
    np.testing.assert_allclose(xi, 0.8 * cmd, atol=1e-9, rtol=0)
    assert np.max(np.abs(cmd[:, 0])) > 0.5  # the robot moves: the test can fail


def test_odom_measured_carries_the_covariance_w(paper_result):
    r = paper_result
    row = bag_messages(r)["odom_measured"][5]
    m = TYPESTORE.deserialize_cdr(row.tobytes(), "nav_msgs/msg/Odometry")
    cov = np.array(m.pose.covariance).reshape(6, 6)
    w = np.array(r.scenario.sensor.covariance)
    idx = [0, 1, 5]
    np.testing.assert_array_equal(cov[np.ix_(idx, idx)], w)
    mask = np.ones((6, 6), bool)
    mask[np.ix_(idx, idx)] = False
    assert np.all(cov[mask] == 0) and np.any(w != 0)


def test_plan_is_the_nominal_then_each_replan(paper_result, read_back):
    r = paper_result
    plans = read_back["/plan"]
    clear = [e for e in r.events if e.kind == "clear"]
    assert len(clear) >= 2 and len(plans) == 1 + len(clear)
    ts = r.scenario.controller.sample_time
    stride = round(BagOptions().plan_period / ts)
    first = plans[0][1]
    idx = list(range(0, len(r.time), stride))
    idx = idx + [len(r.time) - 1] if idx[-1] != len(r.time) - 1 else idx
    np.testing.assert_allclose([p.pose.position.x for p in first.poses], r.nominal_pose[idx, 0], atol=1e-12, rtol=0)
    np.testing.assert_allclose(
        [p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in first.poses], r.time[idx], atol=1e-9, rtol=0
    )
    for (stamp, msg), e in zip(plans[1:], clear):
        assert abs(stamp * 1e-9 - e.time) <= 0.5 * ts
        k = int(np.argmin(np.abs(r.time - e.time)))
        np.testing.assert_allclose(msg.poses[0].pose.position.x, r.reference_pose[k, 0], atol=1e-12)
        np.testing.assert_allclose(msg.poses[-1].pose.position.y, r.reference_pose[-1, 1], atol=1e-12)
        assert msg.header.frame_id == "odom"


def test_mcap_ros2_support_decodes_the_bag(cli_run):
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    traj = _csv(cli_run / "trajectory.csv")
    counts: dict[str, int] = {}
    xs: list[float] = []
    with open(cli_run / BAG_DIR / "bag.mcap", "rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        summary = reader.get_summary()
        assert {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()} == {
            topic_name(t): m for t, m in TOPICS
        }
        for schema, channel, message, ros in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/odom":
                xs.append(ros.pose.pose.position.x)
                assert message.log_time == ros.header.stamp.sec * 10**9 + ros.header.stamp.nanosec
    n = traj["time"].size
    assert {t: c for t, c in counts.items() if t != "/plan"} == {topic_name(t): n for t, _ in FIXED}
    np.testing.assert_allclose(xs, traj["x"], atol=1e-9, rtol=0)


def _independent(topic: str, r, k: int, opts: BagOptions, twist_true: np.ndarray, angle: np.ndarray):
    """The message of ``topic`` at sample k, built with rosbags' own types from the result."""
    T = TYPESTORE.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    P, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"]
    ns = round(r.time[k] * 1e9)
    hdr = Header(Time(ns // 10**9, ns % 10**9), opts.odom_frame)
    cmd = body_twist(r.scenario.geometry, r.wheel_speeds)[k]  # the run's twists (a matmul rounds by batch shape)

    def pose(p):
        return Pose(P(p[0], p[1], 0.0), Q(0.0, 0.0, math.sin(p[2] / 2), math.cos(p[2] / 2)))

    def twist(xi):
        return T["geometry_msgs/msg/Twist"](V3(xi[0], xi[1], 0.0), V3(0.0, 0.0, xi[2]))

    if topic == "cmd_vel":
        return twist(cmd)
    if topic == "delay":
        return T["std_msgs/msg/Float64"](float(r.delay[k]))
    if topic == "reference":
        return T["geometry_msgs/msg/PoseStamped"](hdr, pose(r.reference_pose[k]))
    if topic in ("odom", "odom_measured"):
        cov = np.zeros(36)
        if topic == "odom_measured":
            w = np.array(r.scenario.sensor.covariance)
            for i, a in enumerate((0, 1, 5)):
                for j, b in enumerate((0, 1, 5)):
                    cov[6 * a + b] = w[i, j]
        p = r.state[k] if topic == "odom" else r.measurement[k]
        xi = twist_true[k] if topic == "odom" else cmd
        return T["nav_msgs/msg/Odometry"](
            hdr,
            opts.base_frame,
            T["geometry_msgs/msg/PoseWithCovariance"](pose(p), cov),
            T["geometry_msgs/msg/TwistWithCovariance"](twist(xi), np.zeros(36)),
        )
    if topic == "tf":
        p = r.state[k]
        tr = T["geometry_msgs/msg/Transform"](V3(p[0], p[1], 0.0), Q(0.0, 0.0, math.sin(p[2] / 2), math.cos(p[2] / 2)))
        return T["tf2_msgs/msg/TFMessage"]([T["geometry_msgs/msg/TransformStamped"](hdr, opts.base_frame, tr)])
    if topic == "joint_states":
        w = r.wheel_speeds[k][list(ROS2_FROM_OURS)]
        return T["sensor_msgs/msg/JointState"](
            Header(hdr.stamp, ""), list(opts.joint_names), np.ascontiguousarray(angle[k]), np.ascontiguousarray(w), np.zeros(0)
        )
    raise AssertionError(topic)


@pytest.mark.parametrize(
    "opts",
    [
        BagOptions(),
        BagOptions(namespace="robot_1", odom_frame="robot_1/odom", base_frame="robot_1/base_footprint"),
        BagOptions(odom_frame="o", base_frame="b", joint_names=("a", "bb", "ccc", "dddd_e")),
    ],
    ids=["default", "namespaced", "short-names"],
)
def test_cdr_from_numpy_equals_rosbags_serialiser_byte_for_byte(paper_result, opts):
    r = paper_result
    rows = bag_messages(r, opts)
    assert set(rows) == {t for t, _ in FIXED}
    odom = [TYPESTORE.deserialize_cdr(rows["odom"][k].tobytes(), "nav_msgs/msg/Odometry") for k in range(len(r.time))]
    twist_true = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z] for m in odom])
    angle = np.vstack([np.zeros(4), np.cumsum(r.wheel_speeds[:-1][:, list(ROS2_FROM_OURS)] * np.diff(r.time)[:, None], axis=0)])
    rng = np.random.default_rng(7)
    samples = sorted({0, len(r.time) - 1, *rng.integers(0, len(r.time), 40).tolist()})
    for topic, msgtype in FIXED:
        assert rows[topic].shape == (len(r.time), cdr_layout(msgtype, opts).size)
        for k in samples:
            want = bytes(TYPESTORE.serialize_cdr(_independent(topic, r, k, opts, twist_true, angle), msgtype))
            assert rows[topic][k].tobytes() == want, (topic, k)


def test_path_cdr_equals_rosbags_serialiser(paper_result):
    r = paper_result
    ns = np.round(r.time[:50] * 1e9).astype(np.int64)
    T = TYPESTORE.types
    for frame in ("odom", "robot_1/odom", "od", "abcdefghijk"):  # 8-aligned items, and not (rosbags path)
        got = bagmod._path_message(TYPESTORE, r.reference_pose[:50], ns, int(ns[3]), frame)
        hdr = lambda t: T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](int(t) // 10**9, int(t) % 10**9), frame)  # noqa: E731
        poses = [
            T["geometry_msgs/msg/PoseStamped"](
                hdr(t),
                T["geometry_msgs/msg/Pose"](
                    T["geometry_msgs/msg/Point"](p[0], p[1], 0.0),
                    T["geometry_msgs/msg/Quaternion"](0.0, 0.0, math.sin(p[2] / 2), math.cos(p[2] / 2)),
                ),
            )
            for p, t in zip(r.reference_pose[:50], ns)
        ]
        want = bytes(TYPESTORE.serialize_cdr(T["nav_msgs/msg/Path"](hdr(ns[3]), poses), "nav_msgs/msg/Path"))
        assert got == want, frame


@pytest.mark.parametrize("compress, block", [(True, 4096), (False, 4096), (False, 777)])
def test_block_writer_writes_the_bytes_of_rosbags_one_message_at_a_time(paper_result, tmp_path, compress, block):
    opts = BagOptions(compress=compress)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    ca = write_bag(paper_result, tmp_path / "a" / "bag", opts, bulk=True, block_samples=block)
    cb = write_bag(paper_result, tmp_path / "b" / "bag", opts, bulk=False, block_samples=10**6)
    assert ca == cb
    for name in ("bag.mcap", "metadata.yaml"):
        assert (tmp_path / "a" / "bag" / name).read_bytes() == (tmp_path / "b" / "bag" / name).read_bytes(), name


def test_namespace_prefixes_every_topic(paper_result, tmp_path):
    r = simulate(load_scenario("paper").with_changes(obstacles=()))
    counts = write_bag(r, tmp_path / "ns", BagOptions(namespace="/fleet/robot_2"))
    assert sorted(counts) == sorted(f"/fleet/robot_2/{t}" for t, _ in TOPICS)
    back = _read_rosbags(tmp_path / "ns")
    assert set(back["__types__"]) == set(counts)
    assert len(back["/fleet/robot_2/plan"]) == 1  # no obstacle, no re-plan
    assert topic_name("odom") == "/odom" and topic_name("odom", "r") == "/r/odom"


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"namespace": "1robot"}, "namespace"),
        ({"namespace": "a b"}, "namespace"),
        ({"odom_frame": ""}, "odom_frame"),
        ({"base_frame": "base link"}, "base_frame"),
        ({"joint_names": ("a", "a", "b", "c")}, "joint_names"),
        ({"joint_names": ("a", "b", "c")}, "joint_names"),
        ({"plan_period": 0.0}, "plan_period"),
        ({"plan_period": float("nan")}, "plan_period"),
    ],
)
def test_bag_options_refuse_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        BagOptions(**kwargs)


def test_messages_of_a_slice_are_the_rows_of_the_whole(paper_result):
    whole = bag_messages(paper_result)
    part = bag_messages(paper_result, BagOptions(), 100, 357)
    for topic in whole:
        assert part[topic].tobytes() == whole[topic][100:357].tobytes(), topic
    with pytest.raises(ValueError, match="^block_samples:"):
        write_bag(paper_result, "/nonexistent/never", block_samples=0)


def test_write_bag_refuses_an_existing_path(paper_result, tmp_path):
    (tmp_path / "bag").mkdir()
    with pytest.raises(Exception, match="exists"):
        write_bag(paper_result, tmp_path / "bag")


def test_importing_the_writer_and_validate_do_not_load_rosbags():
    code = (
        "import sys\n"
        "import mecanum.ros2.bag\n"
        "from mecanum.cli.app import main\n"
        "sys.argv = ['mecanum', 'validate', 'paper']\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert e.code in (0, None), e.code\n"
        "assert not [m for m in sys.modules if m.startswith('rosbags')], 'rosbags loaded'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_bag_without_rosbags_is_refused_before_any_work(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rosbags" else real(name, *a))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["simulate", "paper", "--bag", "--no-plots", "--out", str(out)])
    assert res.exit_code == 2
    assert "--bag: needs the rosbags package" in res.output
    assert not out.exists()


def test_bag_refuses_a_folder_that_is_not_an_earlier_runs_bag(tmp_path):
    out = tmp_path / "out"
    (out / "bag").mkdir(parents=True)
    (out / "bag" / "mine.txt").write_text("keep")
    res = CliRunner().invoke(app, ["simulate", "paper", "--bag", "--no-plots", "--out", str(out)])
    assert res.exit_code == 2
    assert "--bag:" in res.output and "bag" in res.output
    assert sorted(p.name for p in out.iterdir()) == ["bag"] and (out / "bag" / "mine.txt").read_text() == "keep"


def test_a_rerun_replaces_the_bag_and_a_run_without_bag_removes_it(cli_run, tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(cli_run, out)
    (out / "bag" / "stale.txt").write_text("from the previous bag")
    res = CliRunner().invoke(app, ["simulate", "paper", "--bag", "--no-plots", "--out", str(out), "--seed", "3"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (out / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
    traj = _csv(out / "trajectory.csv")
    back = _read_rosbags(out / "bag")
    np.testing.assert_allclose([m.pose.pose.position.x for _, m in back["/odom_measured"]], traj["meas_x"], atol=1e-9)
    res = CliRunner().invoke(app, ["simulate", "paper", "--no-plots", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == sorted(["report.md", "summary.json", "trajectory.csv", "simulate.manifest.json"])


# --- a folder output and the commit protocol -------------------------------------------------


def _stage_run(out: Path, tag: str) -> None:
    """A run writing a file and a folder (like a bag) through OutputFolder."""
    with OutputFolder(out, "simulate", ("summary.json",)) as folder:
        (folder.stage / "summary.json").write_text(tag)
        (folder.stage / "bag").mkdir()
        (folder.stage / "bag" / "bag.mcap").write_text(tag * 3)
        (folder.stage / "bag" / "metadata.yaml").write_text(tag)
        folder.commit()


def _state(out: Path) -> dict[str, str]:
    files = {}
    for p in sorted(out.rglob("*")):
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(out).parts):
            files[str(p.relative_to(out))] = p.read_text()
    return files


@pytest.mark.parametrize("cut", range(12))
def test_a_commit_killed_at_any_rename_is_rolled_forward_with_the_folder(tmp_path, monkeypatch, cut):
    out = tmp_path / "out"
    out.mkdir()
    _stage_run(out, "old")
    from mecanum.report import outputs

    calls = {"n": 0}
    real = os.replace

    class Killed(BaseException):
        pass

    def replace_or_die(a, b):
        calls["n"] += 1
        if calls["n"] == cut + 1:
            raise Killed
        return real(a, b)

    monkeypatch.setattr(outputs.os, "replace", replace_or_die)
    try:
        _stage_run(out, "new")
        killed = False
    except Killed:
        killed = True
    monkeypatch.setattr(outputs.os, "replace", real)
    recover(out)
    new = {"summary.json": "new", "bag/bag.mcap": "newnewnew", "bag/metadata.yaml": "new", "simulate.manifest.json": None}
    state = _state(out)
    manifest = json.loads(state.pop("simulate.manifest.json"))
    assert {f["name"] for f in manifest["files"]} == {"bag", "summary.json"}
    old = {k.replace("new", "old"): v.replace("new", "old") for k, v in new.items() if v}
    if state == {k: v for k, v in new.items() if v}:
        assert manifest["files"][0]["bytes"] == 12  # the new bag: 9 + 3 bytes
    else:
        assert killed and state == old, state  # killed before the commit point: the old run, whole
    assert not [p for p in out.iterdir() if p.name.startswith((STAGE_PREFIX, COMMIT_PREFIX))]


def test_a_simulate_bag_killed_while_writing_the_bag_leaves_the_previous_run(cli_run, tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(cli_run, out)
    before = {p.name: p.stat().st_size for p in out.iterdir()}
    proc = subprocess.Popen(
        [sys.executable, "-m", "mecanum", "simulate", "paper", "--bag", "--no-plots", "--seed", "5", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if any((s / "bag").exists() for s in out.glob(STAGE_PREFIX + "*")):
                break
            time.sleep(0.005)
        assert proc.poll() is None, "the run ended before its bag was being written"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert {p.name: p.stat().st_size for p in out.iterdir() if not p.name.startswith(".")} == before
    recover(out)
    assert {p.name: p.stat().st_size for p in out.iterdir()} == before
    traj = _csv(out / "trajectory.csv")
    back = _read_rosbags(out / "bag")
    np.testing.assert_allclose([m.pose.pose.position.x for _, m in back["/odom"]], traj["x"], atol=1e-9)
