"""Hostile DDS input (issue 26): ``ros2 sim`` refuses non-finite and implausible commands (the
robot holds still, never integrated, counted); ``ros2 drive`` answers implausible odometry with a
zero command and a fault, cannot be frozen by a stamp from the future, and a stream of hostile
messages does not keep it alive past ``--wait`` (exit 2, nothing left in ``--out``). The attacker
is a separate process writing on the bridge's topics."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import textwrap

import pytest
from test_ros2 import _kill, _mecanum, dds_env  # noqa: F401 - the loopback DDS fixture

pytest.importorskip("cyclonedds")

# answers every odom with a hostile TwistStamped; argv: mode ("nan" | "huge" | "mixed"), seconds
HOSTILE_DRIVER = textwrap.dedent('''
    import math, sys, time
    from mecanum.ros2.nodes import BridgeConfig, _Node, answer_reaches
    from mecanum.ros2.types import Header, Odometry, Twist, TwistStamped, Vector3, seconds, time_msg
    mode, end = sys.argv[1], time.monotonic() + float(sys.argv[2])
    node = _Node(BridgeConfig(), "attacker")
    rd, ws = node.reader("odom", Odometry, best_effort=True)
    wr = node.writer("cmd_vel", TwistStamped)
    node.announce()
    print("ready", flush=True)
    answered, n = -1.0, 0
    while time.monotonic() < end:
        for m in node.take(rd, ws, 0.05):
            t = seconds(m.header.stamp)
            if t <= answered or not answer_reaches(wr, rd, m):
                continue  # answered already, or the answer could not reach sim yet (it resends t_k)
            answered, n = t, n + 1
            bad = {"nan": (math.nan, 0.0, 0.0), "huge": (1e300, -1e300, 1e300),
                   "mixed": ((math.nan, 0.0, 0.0) if n % 2 else (0.5, 0.0, 0.0))}[mode]
            wr.write(TwistStamped(Header(m.header.stamp, "base_link"),
                                  Twist(Vector3(bad[0], bad[1], 0.0), Vector3(0.0, 0.0, bad[2]))))
''')

# publishes hostile odometry, then goes silent; argv: mode, seconds
HOSTILE_ROBOT = textwrap.dedent('''
    import math, sys, time
    from mecanum.ros2.nodes import BridgeConfig, _Node
    from mecanum.ros2.types import (Header, Odometry, Point, Pose, PoseWithCovariance, Quaternion, Time, TwistStamped,
                                    time_msg)
    mode, end = sys.argv[1], time.monotonic() + float(sys.argv[2])
    node = _Node(BridgeConfig(), "attacker")
    wr = node.writer("odom", Odometry, best_effort=True)
    rd, ws = node.reader("cmd_vel", TwistStamped)
    node.announce()
    print("ready", flush=True)
    k = 0
    while time.monotonic() < end:
        t = 0.01 * k
        if mode == "future":
            stamp, pos, q = Time(2**31 - 1, 0), (0.0, 0.0), Quaternion(0.0, 0.0, 0.0, 1.0)
        else:
            stamp = time_msg(t)
            pos, q = {"far": ((1e300, 0.0), Quaternion(0.0, 0.0, 0.0, 1.0)),
                      "nan": ((math.nan, 0.0), Quaternion(0.0, 0.0, 0.0, 1.0)),
                      "zeroq": ((0.0, 0.0), Quaternion(0.0, 0.0, 0.0, 0.0)),
                      "skewq": ((0.0, 0.0), Quaternion(0.0, 0.0, 1.0, 1.0))}[mode]
        wr.write(Odometry(header=Header(stamp, "odom"), child_frame_id="base_link",
                          pose=PoseWithCovariance(Pose(Point(pos[0], pos[1], 0.0), q), [0.0] * 36)))
        for c in node.take(rd, ws, 0.02):
            tw = c.twist
            print(f"cmd {tw.linear.x!r} {tw.linear.y!r} {tw.angular.z!r}", flush=True)
            k += 1
''')


def _start(env, code, *args):
    p = subprocess.Popen([sys.executable, "-c", code, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "ready", p.stderr.read()
    return p


@pytest.mark.parametrize("mode", ["nan", "huge", "mixed"])
def test_sim_refuses_non_finite_and_implausible_commands(dds_env, mode):
    env, _ = dds_env
    attacker = _start(env, HOSTILE_DRIVER, mode, "60")
    try:
        sim = subprocess.run(_mecanum("ros2", "sim", "paper-clear", "--duration", "2", "--wait", "30"), env=env,
                             capture_output=True, text=True, timeout=120)
    finally:
        _kill([attacker])
    assert sim.returncode == 0, sim.stderr
    pose = re.search(r"final pose at [\d.]+ s: x (\S+) m, y (\S+) m, theta (\S+) rad", sim.stdout)
    assert pose and all(math.isfinite(float(v)) for v in pose.groups()), sim.stdout
    refused = re.search(r"(\d+) command\(s\) refused", sim.stdout)
    samples = int(re.search(r"ros2 sim: (\d+) samples", sim.stdout).group(1))
    assert refused, sim.stdout
    if mode == "mixed":
        assert 0 < int(refused.group(1)) < samples  # the good ones were taken
        assert float(pose.group(1)) > 0.0  # and moved the robot (0.5 m/s forward)
    else:
        assert int(refused.group(1)) == samples  # every one refused: the robot never moved
        assert float(pose.group(1)) == 0.0 and float(pose.group(2)) == 0.0


@pytest.mark.parametrize("mode", ["far", "nan", "zeroq", "skewq", "future"])
def test_drive_refuses_implausible_odometry_and_cannot_be_frozen(dds_env, mode, tmp_path):
    env, _ = dds_env
    attacker = _start(env, HOSTILE_ROBOT, mode, "8")
    out = tmp_path / "o"
    try:
        drive = subprocess.run(_mecanum("ros2", "drive", "paper-clear", "--wait", "3", "--out", str(out)), env=env,
                               capture_output=True, text=True, timeout=120)
        heard, _ = attacker.communicate(timeout=30)
    finally:
        _kill([attacker])
    # the watchdog: no valid odom within --wait ends drive (exit 2), whatever keeps arriving
    assert drive.returncode == 2, (drive.stdout, drive.stderr)
    assert not out.exists() or not any(p for p in out.iterdir() if not p.name.startswith("."))
    cmds = [tuple(float(v) for v in line.split()[1:]) for line in heard.splitlines() if line.startswith("cmd ")]
    if mode == "future":
        assert cmds == []  # a stamp from the future is not answered (and froze nothing: drive ended on time)
    else:
        assert cmds and all(c == (0.0, 0.0, 0.0) for c in cmds), cmds[:5]  # only zero commands answered them
