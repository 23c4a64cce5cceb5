"""A DDS fuzzer (issue 26): streams of hypothesis-drawn messages — plausible, non-finite, huge,
subnormal values, stamps anywhere in ``builtin_interfaces/Time`` (negative, from the future,
nanoseconds past 1e9), frame ids with NULs, control characters and any Unicode, covariances of
NaN — written on the bridge's topics by a separate process. Whatever arrives, ``ros2 sim`` keeps
running and ends on time with a finite pose, ``ros2 drive`` answers only with finite commands and
ends cleanly (its watchdog, exit 2, nothing left in ``--out``); neither prints a traceback."""

from __future__ import annotations

import json
import math
import re
import subprocess
import textwrap

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_ros2 import _kill, _mecanum, dds_env  # noqa: F401 - the loopback DDS fixture
from test_ros2_hostile import _start  # a peer process that says "ready" once its DDS entities exist

pytest.importorskip("cyclonedds")

HOSTILE_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 5e-324, -0.0, 1e9, 2.0**63])
PLAUSIBLE = st.floats(-3.0, 3.0)
FLOATS = st.one_of(PLAUSIBLE, PLAUSIBLE, HOSTILE_FLOATS, st.floats(allow_nan=True, allow_infinity=True))
TEXT = st.one_of(st.sampled_from(["base_link", "odom", "", "\x00", "base_link\x00odom", "[/]", "é" * 200]),
                 st.text(st.characters(blacklist_categories=("Cs",)), max_size=40))
STAMP = st.one_of(st.just("now"), st.just("now"), st.just("now"),
                  st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1)))

COMMANDS = st.lists(st.fixed_dictionaries({"stamp": STAMP, "frame": TEXT, "v": st.lists(FLOATS, min_size=6, max_size=6)}),
                    min_size=1, max_size=40)
ODOMETRY = st.lists(st.fixed_dictionaries({
    "stamp": STAMP, "frame": TEXT, "child": TEXT,
    "p": st.one_of(st.tuples(st.floats(-5.0, 45.0), st.floats(-5.0, 25.0)), st.tuples(FLOATS, FLOATS)),
    "yaw": st.one_of(st.floats(-4.0, 4.0), st.none()),  # None: a quaternion drawn component by component
    "q": st.lists(FLOATS, min_size=4, max_size=4),
    "cov": st.one_of(st.none(), st.lists(FLOATS, min_size=36, max_size=36)),
}), min_size=1, max_size=300)

# a peer that answers each odom with the next drawn command; argv: file of commands, seconds
FUZZ_DRIVER = textwrap.dedent('''
    import json, sys, time
    from mecanum.ros2.nodes import BridgeConfig, _Node
    from mecanum.ros2.types import Header, Odometry, Time, Twist, TwistStamped, Vector3
    msgs, end = json.load(open(sys.argv[1])), time.monotonic() + float(sys.argv[2])
    node = _Node(BridgeConfig(), "fuzzer")
    rd, ws = node.reader("odom", Odometry, best_effort=True)
    wr = node.writer("cmd_vel", TwistStamped)
    node.announce()
    print("ready", flush=True)
    n = 0
    while time.monotonic() < end:
        for m in node.take(rd, ws, 0.05):
            c = msgs[n % len(msgs)]
            n += 1
            stamp = m.header.stamp if c["stamp"] == "now" else Time(*c["stamp"])
            v = c["v"]
            wr.write(TwistStamped(Header(stamp, c["frame"]), Twist(Vector3(v[0], v[1], v[2]), Vector3(v[3], v[4], v[5]))))
    print(f"sent {n}", flush=True)
''')

# a robot that publishes the drawn odometry at 100 Hz, then goes silent; prints each command heard
FUZZ_ROBOT = textwrap.dedent('''
    import json, sys, time
    from mecanum.ros2.nodes import BridgeConfig, _Node
    from mecanum.ros2.types import (Header, Odometry, Point, Pose, PoseWithCovariance, Quaternion, Time, TwistStamped,
                                    time_msg, yaw_quaternion)
    msgs, end = json.load(open(sys.argv[1])), time.monotonic() + float(sys.argv[2])
    node = _Node(BridgeConfig(), "fuzzer")
    wr = node.writer("odom", Odometry, best_effort=True)
    rd, ws = node.reader("cmd_vel", TwistStamped)
    node.announce()
    print("ready", flush=True)
    time.sleep(0.5)
    for k, o in enumerate(msgs):
        stamp = time_msg(0.01 * k) if o["stamp"] == "now" else Time(*o["stamp"])
        q = yaw_quaternion(o["yaw"]) if o["yaw"] is not None else Quaternion(*o["q"])
        cov = o["cov"] if o["cov"] is not None else [0.0] * 36
        wr.write(Odometry(header=Header(stamp, o["frame"]), child_frame_id=o["child"],
                          pose=PoseWithCovariance(Pose(Point(o["p"][0], o["p"][1], 0.0), q), cov)))
        for c in node.take(rd, ws, 0.01):
            tw = c.twist
            print(f"cmd {tw.linear.x!r} {tw.linear.y!r} {tw.angular.z!r}", flush=True)
    while time.monotonic() < end:
        for c in node.take(rd, ws, 0.05):
            tw = c.twist
            print(f"cmd {tw.linear.x!r} {tw.linear.y!r} {tw.angular.z!r}", flush=True)
''')


SETTINGS = settings(max_examples=5, deadline=None, derandomize=False,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.data_too_large])


@SETTINGS
@given(commands=COMMANDS)
def test_sim_survives_any_stream_of_commands(dds_env, tmp_path_factory, commands):
    env, _ = dds_env
    path = tmp_path_factory.mktemp("fuzz") / "commands.json"
    path.write_text(json.dumps(commands))
    fuzzer = _start(env, FUZZ_DRIVER, str(path), "60")
    try:
        sim = subprocess.run(_mecanum("ros2", "sim", "paper-clear", "--duration", "1", "--wait", "30"), env=env,
                             capture_output=True, text=True, timeout=120)
        alive = fuzzer.poll() is None  # it wrote every drawn message without failing itself
    finally:
        _kill([fuzzer])
    assert alive, fuzzer.stderr.read()[-1500:]
    assert sim.returncode == 0, (sim.stdout[-1500:], sim.stderr[-1500:])
    assert "Traceback" not in sim.stderr
    pose = re.search(r"final pose at [\d.]+ s: x (\S+) m, y (\S+) m, theta (\S+) rad", sim.stdout)
    assert pose and all(math.isfinite(float(v)) for v in pose.groups()), sim.stdout
    samples = int(re.search(r"ros2 sim: (\d+) samples", sim.stdout).group(1))
    refused = re.search(r"(\d+) command\(s\) refused", sim.stdout)
    refused_n = int(refused.group(1)) if refused else 0
    # an independent reading of "plausible": (vx, vy, wz) finite, |v| <= 10 v_max, |wz| <= 100 v_max
    bad = [not (all(map(math.isfinite, (c["v"][0], c["v"][1], c["v"][5])))
                and math.hypot(c["v"][0], c["v"][1]) <= 18.0 and abs(c["v"][5]) <= 180.0) for c in commands]
    assert samples >= 100
    if all(bad):
        assert refused_n == samples and float(pose.group(1)) == 0.0  # never moved
    elif not any(bad):
        assert refused_n == 0
    else:
        assert 0 <= refused_n <= samples


@SETTINGS
@given(odometry=ODOMETRY)
def test_drive_answers_any_stream_of_odometry_with_finite_commands_and_ends_cleanly(dds_env, tmp_path_factory, odometry):
    env, _ = dds_env
    tmp = tmp_path_factory.mktemp("fuzz")
    path = tmp / "odometry.json"
    path.write_text(json.dumps(odometry))
    fuzzer = _start(env, FUZZ_ROBOT, str(path), "12")
    out = tmp / "o"
    try:
        drive = subprocess.run(_mecanum("ros2", "drive", "paper-clear", "--wait", "3", "--out", str(out)), env=env,
                               capture_output=True, text=True, timeout=120)
        heard, complaints = fuzzer.communicate(timeout=30)
    finally:
        _kill([fuzzer])
    assert fuzzer.returncode == 0, complaints[-1500:]  # it wrote every drawn message
    assert drive.returncode == 2, (drive.stdout[-1500:], drive.stderr[-1500:])  # the watchdog, once it goes silent
    assert "Traceback" not in drive.stderr
    assert not out.exists() or not any(p for p in out.iterdir() if not p.name.startswith("."))
    cmds = [tuple(float(v) for v in line.split()[1:]) for line in heard.splitlines() if line.startswith("cmd ")]
    assert all(math.isfinite(v) for c in cmds for v in c), [c for c in cmds if not all(map(math.isfinite, c))][:5]
