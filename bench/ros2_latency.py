"""Benchmark: cmd_vel round-trip latency over loopback DDS (cyclonedds), at 100 Hz.

Run from the repository root after ``pip install '.[test]'``:

    python bench/ros2_latency.py            # 1,000 Twists (10 s)
    python bench/ros2_latency.py --quick    # 300

This process publishes geometry_msgs/Twist on ``rt/cmd_vel`` every 10 ms (ROS 2's default QoS:
reliable, keep-last 10) with a sequence number in ``linear.z``; an echo process (a second
participant, as ``mecanum ros2 sim`` is) takes each and publishes it back on ``rt/cmd_vel_echo``.
Printed: the round-trip time (ms) p50 / p99 / max and the messages lost. cyclonedds runs on the
loopback interface only (its own config, multicast off) in a random domain.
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    n = 300 if ap.parse_args().quick else 1000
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
            # wait for discovery: send until one comes back
            deadline = time.monotonic() + 20
            while not back.take(rd, ws, 0.1):
                wr.write(Twist(Vector3(0, 0, -1.0)))
                if time.monotonic() > deadline:
                    raise SystemExit("no echo within 20 s")
            time.sleep(0.2)
            back.take(rd, ws, 0)
            sent: dict[int, float] = {}
            rtt: list[float] = []
            t_next = time.monotonic()
            for i in range(n):
                sent[i] = time.perf_counter()
                wr.write(Twist(Vector3(0.5, 0.0, float(i)), Vector3(0.0, 0.0, 0.1)))
                t_next += 0.01
                while (left := t_next - time.monotonic()) > 0:
                    for s in back.take(rd, ws, left):
                        k = int(s.linear.z)
                        if k in sent:
                            rtt.append(time.perf_counter() - sent.pop(k))
            end = time.monotonic() + 1.0
            while sent and time.monotonic() < end:
                for s in back.take(rd, ws, 0.05):
                    k = int(s.linear.z)
                    if k in sent:
                        rtt.append(time.perf_counter() - sent.pop(k))
        finally:
            echo.kill()
            echo.wait()
    ms = np.array(rtt) * 1e3
    print(f"cmd_vel round trip over loopback at 100 Hz, {n} Twists: p50 {np.percentile(ms, 50):.3f} ms, "
          f"p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms, lost {len(sent)}")


if __name__ == "__main__":
    main()
