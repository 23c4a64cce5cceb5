"""An rclpy robot for ``mecanum ros2 drive`` (run by tests/test_ros2_peers.py in a ROS 2 venv).

Speaks the bridge's simulation-time protocol with ROS 2's own client library: publishes
``nav_msgs/Odometry`` on ``odom`` (sensor-data QoS) and ``/clock`` for sample k, waits for the
``cmd_vel`` answering it (``geometry_msgs/Twist`` or ``TwistStamped``), moves by the exact SE(2) step
over Ts, publishes sample k + 1; publishes sample k again when no answer comes within 0.25 s. The
measurement is the pose plus the scenario's noise drawn as ``mecanum ros2 sim`` draws it
(``default_rng(seed)``, three normals a sample, Y = X + L z), so a drive against it is ``simulate``.

argv: a JSON object — ts, t0, pose [x, y, theta], seed, factor (3×3 L), stamped (bool), idle (s),
wait (s). Prints ``final pose at T s: x X m, y Y m, theta TH rad`` and the number of commands.
"""

import json
import math
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock


def se2_step(pose, xi, dt):
    """The exact pose after a constant body twist xi over dt (this peer's own closed form)."""
    x, y, th = pose
    vx, vy, wz = xi
    dth = wz * dt
    if abs(dth) < 1e-9:
        a, b = dt * (1.0 - dth * dth / 6.0), dt * dth / 2.0
    else:
        a, b = math.sin(dth) / wz, (1.0 - math.cos(dth)) / wz
    dx, dy = a * vx - b * vy, b * vx + a * vy
    c, s = math.cos(th), math.sin(th)
    th1 = math.atan2(math.sin(th + dth), math.cos(th + dth))
    return [x + c * dx - s * dy, y + s * dx + c * dy, th1]


def main() -> None:
    p = json.loads(sys.argv[1])
    ts, t0, seed = float(p["ts"]), float(p["t0"]), int(p["seed"])
    f = np.asarray(p["factor"], dtype=float)
    pose = [float(v) for v in p["pose"]]
    rng = np.random.default_rng(seed)
    rclpy.init()
    node = Node("mecanum_test_robot")
    odom_pub = node.create_publisher(Odometry, "odom", qos_profile_sensor_data)
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    answers = []
    kind = TwistStamped if p["stamped"] else Twist
    node.create_subscription(kind, "cmd_vel", answers.append, 10)

    def measured(k):
        z0, z1, z2 = rng.standard_normal(), rng.standard_normal(), rng.standard_normal()
        y = [pose[i] + ((z0 * f[i, 0] + z1 * f[i, 1]) + z2 * f[i, 2]) for i in range(3)]
        t = t0 + ts * k
        m = Odometry()
        m.header.stamp.sec = math.floor(t)
        m.header.stamp.nanosec = min(int(round((t - math.floor(t)) * 1e9)), 999_999_999)
        m.header.frame_id, m.child_frame_id = "odom", "base_link"
        m.pose.pose.position.x, m.pose.pose.position.y = y[0], y[1]
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(y[2] / 2.0), math.cos(y[2] / 2.0)
        return m

    k, commands, started = 0, 0, False
    deadline, last = time.monotonic() + float(p["wait"]), time.monotonic()
    msg = measured(k)
    while True:
        answers.clear()
        odom_pub.publish(msg)
        c = Clock()
        c.clock = msg.header.stamp
        clock_pub.publish(c)
        sent = time.monotonic()
        while not answers:
            rclpy.spin_once(node, timeout_sec=0.02)
            now = time.monotonic()
            if (started and now - last > float(p["idle"])) or (not started and now > deadline):
                break
            if now - sent > 0.25:
                odom_pub.publish(msg)
                sent = now
        if not answers:
            break
        a = answers[0].twist if p["stamped"] else answers[0]
        if p["stamped"]:
            assert answers[0].header.frame_id == "base_link", answers[0].header.frame_id
        started, last = True, time.monotonic()
        commands += 1
        pose = se2_step(pose, (a.linear.x, a.linear.y, a.angular.z), ts)
        k += 1
        msg = measured(k)
    print(f"final pose at {t0 + ts * k:.2f} s: x {pose[0]!r} m, y {pose[1]!r} m, theta {pose[2]!r} rad", flush=True)
    print(f"commands {commands}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
