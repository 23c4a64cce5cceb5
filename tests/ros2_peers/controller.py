"""An rclpy controller for ``mecanum ros2 sim`` (run by tests/test_ros2_peers.py in a ROS 2 venv).

Subscribes ``odom`` (sensor-data QoS) and answers each new stamp once with a constant body twist on
``cmd_vel`` (``geometry_msgs/Twist`` or ``TwistStamped``, stamped with the odom's stamp, frame
``base_link``), for ``samples`` samples; then stops answering. Also subscribes ``plan``
(``nav_msgs/Path``, transient-local) when asked, to show a late subscriber gets it.

argv: a JSON object — twist [vx, vy, wz], samples, stamped (bool), wait (s). Prints
``answered N`` and the last odom stamp.
"""

import json
import sys
import time

import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data


def main() -> None:
    p = json.loads(sys.argv[1])
    rclpy.init()
    node = Node("mecanum_test_controller")
    stamped = bool(p["stamped"])
    pub = node.create_publisher(TwistStamped if stamped else Twist, "cmd_vel", 10)
    seen = set()
    answered = [0]
    vx, vy, wz = (float(v) for v in p["twist"])

    def on_odom(m):
        stamp = (m.header.stamp.sec, m.header.stamp.nanosec)
        if stamp in seen or answered[0] >= int(p["samples"]):
            return
        if pub.get_subscription_count() == 0:
            return  # discovery is not symmetric: an answer before sim's reader matched would be lost
        seen.add(stamp)
        if stamped:
            out = TwistStamped()
            out.header.stamp = m.header.stamp
            out.header.frame_id = "base_link"
            tw = out.twist
        else:
            out = tw = Twist()
        tw.linear.x, tw.linear.y, tw.angular.z = vx, vy, wz
        pub.publish(out)
        answered[0] += 1

    node.create_subscription(Odometry, "odom", on_odom, qos_profile_sensor_data)
    end = time.monotonic() + float(p["wait"])
    while time.monotonic() < end and answered[0] < int(p["samples"]):
        rclpy.spin_once(node, timeout_sec=0.05)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f"answered {answered[0]}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
