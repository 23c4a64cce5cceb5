"""Benchmark: cmd_vel round-trip latency over loopback DDS (cyclonedds), at 100 Hz.

Run from the repository root after ``pip install '.[test]'``:

    python bench/ros2_latency.py            # 1,000 Twists (10 s)
    python bench/ros2_latency.py --quick    # 300

This process publishes geometry_msgs/Twist on ``rt/cmd_vel`` every 10 ms (ROS 2's default QoS:
reliable, keep-last 10) with a sequence number in ``linear.z``; an echo process (a second
participant, as ``mecanum ros2 sim`` is) takes each and publishes it back on ``rt/cmd_vel_echo``.
Printed: the round-trip time (ms) p50 / p99 / max and the messages lost. cyclonedds runs on the
loopback interface only (its own config, multicast off) in a random domain.

Against real ROS 2 (``--ros-python PATH``: the python of a venv with rclpy, e.g. the one
tests/test_ros2_peers.py makes under ``~/.cache/mecanum/ros2-venvs``; found there by default), in
the same run, with no DDS configuration: the bridge's ``cmd_vel`` (TwistStamped) answered by an
rclpy robot's ``odom`` (Odometry, sensor-data QoS; the sequence number in the stamp), and the same
round trip between two rclpy processes (rclpy ↔ rclpy), side by side.

The lock-step answer (``--answers``, in the same run unless ``--quick``): ``mecanum ros2 sim`` times
each sample from its odom written to the command that answers it (``answers p50 … p99``), against
``ros2 drive`` (one executor) on ``paper-clear`` and against ``ros2 fleet`` (the fleet coordinator
deciding, then the robot's executor) on ``fleet-handoff`` with a sim process per robot.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CONFIG = (
    "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>"
)

ECHO = """
import sys, time
from mecanum.ros2.nodes import BridgeConfig, _Node
from mecanum.ros2.types import Twist
node = _Node(BridgeConfig())
rd, ws = node.reader("cmd_vel", Twist)
out = _Node(BridgeConfig(cmd_vel="cmd_vel_echo")).writer("cmd_vel", Twist)
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    for s in node.take(rd, ws, 0.05):
        out.write(s)
"""


RCLPY_ROBOT = """
import sys, time
import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
rclpy.init()
n = Node("latency_robot")
pub = n.create_publisher(Odometry, "odom", qos_profile_sensor_data)
def answer(m):
    o = Odometry()
    o.header.stamp = m.header.stamp
    pub.publish(o)
n.create_subscription(TwistStamped, "cmd_vel", answer, 10)
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
"""

RCLPY_DRIVER = """
import sys, time
import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
rclpy.init()
n = Node("latency_driver")
pub = n.create_publisher(TwistStamped, "cmd_vel", 10)
sent, rtt = {}, []
def back(o):
    k = o.header.stamp.sec
    if k in sent:
        rtt.append(time.perf_counter() - sent.pop(k))
n.create_subscription(Odometry, "odom", back, qos_profile_sensor_data)
count = int(sys.argv[1])
deadline = time.monotonic() + 30
while not rtt and time.monotonic() < deadline:  # discovery: until one comes back
    sent[10**6] = time.perf_counter()
    m = TwistStamped(); m.header.stamp.sec = 10**6; pub.publish(m)
    rclpy.spin_once(n, timeout_sec=0.1)
rtt.clear(); sent.clear()
t_next = time.monotonic()
for i in range(count):
    m = TwistStamped(); m.header.stamp.sec = i; m.twist.linear.x = 0.5
    sent[i] = time.perf_counter(); pub.publish(m)
    t_next += 0.01
    while (left := t_next - time.monotonic()) > 0:
        rclpy.spin_once(n, timeout_sec=left)
end = time.monotonic() + 1.0
while sent and time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
ms = np.array(rtt) * 1e3
print(f"{np.percentile(ms, 50):.3f} {np.percentile(ms, 99):.3f} {ms.max():.3f} {len(sent)}", flush=True)
"""


def _round_trips(n: int, send, back, probe) -> tuple[np.ndarray, int]:  # type: ignore[no-untyped-def]
    """``n`` round trips at 100 Hz: ``send(i)`` publishes message i, ``back(timeout)`` returns the
    numbers of the messages come back; ``probe()`` is sent until one comes back (discovery). The
    round-trip times (ms) and how many never came back."""
    deadline = time.monotonic() + 30
    while not back(0.1):
        probe()
        if time.monotonic() > deadline:
            raise SystemExit("no answer within 30 s")
    time.sleep(0.2)
    back(0)
    sent: dict[int, float] = {}
    rtt: list[float] = []

    def drain(timeout: float) -> None:
        for k in back(timeout):
            if k in sent:
                rtt.append(time.perf_counter() - sent.pop(k))

    t_next = time.monotonic()
    for i in range(n):
        sent[i] = time.perf_counter()
        send(i)
        t_next += 0.01
        while (left := t_next - time.monotonic()) > 0:
            drain(left)
    end = time.monotonic() + 1.0
    while sent and time.monotonic() < end:
        drain(0.05)
    return np.array(rtt) * 1e3, len(sent)


def _figure(ms: np.ndarray, lost: int) -> str:
    return f"p50 {np.percentile(ms, 50):.3f} ms, p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms, lost {lost}"


def _ros_python(given: str | None) -> str | None:
    """The rclpy venv's python: ``given``, else one of tests/test_ros2_peers.py's cached venvs."""
    if given:
        return given
    base = Path(os.environ.get("MECANUM_ROS_VENVS", Path.home() / ".cache" / "mecanum" / "ros2-venvs"))
    found = sorted(base.glob("*/bin/python"))
    return str(found[-1]) if found else None


def _against_rclpy(py: str, n: int) -> list[tuple[str, str]]:
    """The bridge's cmd_vel → an rclpy robot's odom, and rclpy ↔ rclpy, the same round trip."""
    from mecanum.ros2.nodes import BridgeConfig, _Node
    from mecanum.ros2.types import Header, Odometry, Time, Twist, TwistStamped, Vector3

    env = {k: v for k, v in os.environ.items() if k != "CYCLONEDDS_URI"}
    env["ROS_DOMAIN_ID"] = str(random.Random().randrange(200, 233))  # apart from the tests' domains
    os.environ.pop("CYCLONEDDS_URI", None)
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    rows = []
    robot = subprocess.Popen([py, "-c", RCLPY_ROBOT, str(2 * n * 0.01 + 90)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert robot.stdout.readline().strip() == "ready"
        node = _Node(BridgeConfig(domain=int(env["ROS_DOMAIN_ID"])), "latency_bridge")
        wr = node.writer("cmd_vel", TwistStamped)
        rd, ws = node.reader("odom", Odometry, best_effort=True)
        ms, lost = _round_trips(
            n, lambda i: wr.write(TwistStamped(Header(Time(i, 0), "base_link"), Twist(Vector3(0.5, 0.0, 0.0), Vector3()))),
            lambda timeout: [int(m.header.stamp.sec) for m in node.take(rd, ws, timeout)],
            lambda: wr.write(TwistStamped(Header(Time(10**6, 0), "base_link"))))
        rows.append(("bridge cmd_vel → rclpy robot → odom", _figure(ms, lost)))
        got = subprocess.run([py, "-c", RCLPY_DRIVER, str(n)], capture_output=True, text=True, env=env, timeout=600)
        p50, p99, mx, lost = got.stdout.split()
        rows.append(("rclpy cmd_vel → rclpy robot → odom", f"p50 {float(p50):.3f} ms, p99 {float(p99):.3f} ms, "
                     f"max {float(mx):.3f} ms, lost {lost}"))
    finally:
        robot.kill()
        robot.wait()
    return rows


def _lock_step_answers(env: dict[str, str]) -> list[tuple[str, str]]:
    """``ros2 sim`` ↔ ``ros2 drive`` (paper-clear) and ``ros2 sim --fleet --robot R`` ↔ ``ros2 fleet``
    (fleet-handoff): the answer times ``sim`` prints, per robot."""
    import re

    def mec(*args: str) -> list[str]:
        return [sys.executable, "-m", "mecanum", *args]

    def answers(text: str) -> list[str]:
        return [f"p50 {m.group(2)} ms, p99 {m.group(3)} ms ({m.group(1)} samples)"
                for m in re.finditer(r"(\d+) samples.*?answers p50 ([\d.]+) ms, p99 ([\d.]+) ms", text)]

    rows = []
    with tempfile.TemporaryDirectory() as out:
        sim = subprocess.Popen(mec("ros2", "sim", "paper-clear"), stdout=subprocess.PIPE, text=True, env=env)
        subprocess.run(mec("ros2", "drive", "paper-clear", "--out", out), capture_output=True, env=env, timeout=900)
        rows += [("odom → ros2 drive → cmd_vel (paper-clear)", a) for a in answers(sim.communicate(timeout=120)[0])]
    from mecanum.fleet.schema import load_fleet

    sims = [subprocess.Popen(mec("ros2", "sim", "--fleet", "fleet-handoff", "--robot", r), stdout=subprocess.PIPE,
                             text=True, env=env) for r in load_fleet("fleet-handoff").names]
    subprocess.run(mec("ros2", "fleet", "fleet-handoff"), capture_output=True, env=env, timeout=900)
    for i, p in enumerate(sims):
        rows += [(f"odom → ros2 fleet (coordinator) → cmd_vel, robot {i + 1}", a)
                 for a in answers(p.communicate(timeout=120)[0])]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--ros-python", help="python of a venv with rclpy (default: tests/test_ros2_peers.py's cached venv)")
    args = ap.parse_args()
    n = 300 if args.quick else 1000
    from mecanum.ros2.nodes import BridgeConfig, _Node
    from mecanum.ros2.types import Twist, Vector3

    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "cyclonedds.xml"
        cfg.write_text(CONFIG)
        os.environ["CYCLONEDDS_URI"] = cfg.as_uri()
        os.environ["ROS_DOMAIN_ID"] = str(random.Random().randrange(100, 230))
        echo = subprocess.Popen([sys.executable, "-c", ECHO, str(n * 0.01 + 30)], stdout=subprocess.PIPE, text=True)
        try:
            assert echo.stdout.readline().strip() == "ready"
            node = _Node(BridgeConfig())
            wr = node.writer("cmd_vel", Twist)
            back = _Node(BridgeConfig(cmd_vel="cmd_vel_echo"))
            rd, ws = back.reader("cmd_vel", Twist)
            ms, lost = _round_trips(
                n, lambda i: wr.write(Twist(Vector3(0.5, 0.0, float(i)), Vector3(0.0, 0.0, 0.1))),
                lambda timeout: [int(m.linear.z) for m in back.take(rd, ws, timeout)],
                lambda: wr.write(Twist(Vector3(0, 0, -1.0))))
        finally:
            echo.kill()
            echo.wait()
        print(f"cmd_vel round trip over loopback at 100 Hz, {n} Twists: {_figure(ms, lost)}")
        if not args.quick:
            print("lock-step answers (simulation time; sim's odom written → the command answering it):")
            for what, figure in _lock_step_answers(dict(os.environ)):
                print(f"  {what:52s} {figure}")
    py = _ros_python(args.ros_python)
    if py is None:
        print("against rclpy: no rclpy venv (run tests/test_ros2_peers.py once, or pass --ros-python)")
        return
    print(f"against real ROS 2 ({py}), {n} round trips at 100 Hz, no DDS configuration:")
    for what, figure in _against_rclpy(py, n):
        print(f"  {what:40s} {figure}")


if __name__ == "__main__":
    main()
