"""ROS conventions in one place: the wheel order and joint names of ros2_controllers'
``mecanum_drive_controller`` against ours.

Ours is FL, FR, RL, RR (the paper's); ros2_controllers' is FL, FR, RR, RL. The kinematics are the
same (ω_FL = (vx − vy − l ωz)/R, …, with l = lx + ly), so only the order changes.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["ROS2_FROM_OURS", "JOINT_NAMES", "to_ros2_order"]

#: ros2_controllers' wheel i is ours ROS2_FROM_OURS[i]: (FL, FR, RR, RL) ← (FL, FR, RL, RR).
ROS2_FROM_OURS = (0, 1, 3, 2)
#: Joint names in ros2_controllers' order (front_left, front_right, rear_right, rear_left).
JOINT_NAMES = ("front_left_wheel_joint", "front_right_wheel_joint", "rear_right_wheel_joint", "rear_left_wheel_joint")


def to_ros2_order(wheel_speeds: Sequence[float]) -> list[float]:
    """Wheel speeds (rad/s) in our order FL, FR, RL, RR → ros2_controllers' FL, FR, RR, RL."""
    if len(wheel_speeds) != 4:
        raise ValueError(f"wheel_speeds: need 4 values (FL, FR, RL, RR), got {len(wheel_speeds)}")
    return [float(wheel_speeds[i]) for i in ROS2_FROM_OURS]
