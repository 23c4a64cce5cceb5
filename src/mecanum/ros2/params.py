"""The ros2_controllers ``mecanum_drive_controller`` parameters of a scenario's robot, and the wheel
order at the ROS 2 boundary.

ros2_controllers orders the wheels front-left, front-right, rear-right, rear-left; mecanum orders
them FL, FR, RL, RR (the paper's eq. (4)). Both use the same kinematics
(ω_FL = (vx − vy − l ωz)/R, ω_FR = (vx + vy + l ωz)/R, ω_RL = (vx + vy − l ωz)/R,
ω_RR = (vx − vy + l ωz)/R with l = lx + ly), so only the order changes: :data:`mecanum.ros2.conventions.ROS2_FROM_OURS`.
"""

from __future__ import annotations

import re

from decimal import Decimal

from mecanum.ros2.conventions import JOINT_NAMES
from mecanum.scenario.spec import Scenario

__all__ = ["controller_yaml", "namespace_problem"]


def _f(x: float) -> str:
    """``x`` at its shortest round-trip decimal (``0.6``, ``1e-06``)."""
    return repr(float(x))


def _sum(*xs: float) -> str:
    """The sum of the decimals the values are written as (0.28 + 0.32 = ``0.6``, not the binary
    sum's ``0.6000000000000001``), at its shortest."""
    d = sum((Decimal(repr(float(x))) for x in xs), Decimal(0))
    return _f(float(d))


def namespace_problem(namespace: str) -> str | None:
    """None for a ROS namespace (``""``, ``robot1``, ``/robot1``, ``/fab/robot_1``: names of letters,
    digits and ``_``, not starting with a digit), else what it must be."""
    parts = [p for p in namespace.strip().strip("/").split("/")]
    if namespace.strip() in ("", "/"):
        return None
    if any(not p or not (p[0].isalpha() or p[0] == "_") or not all(c.isalnum() or c == "_" for c in p) or not p.isascii()
           for p in parts):
        return "must be a ROS namespace: names of letters, digits and _ separated by /, not starting with a digit"
    return None


_TOPIC = re.compile(r"(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def topic_problem(name: str) -> str | None:
    """None for a ROS 2 topic name (``cmd_vel``, ``/robot1/odom``,
    ``mecanum_drive_controller/reference``, ``~/reference``: names of ASCII letters, digits and
    ``_`` separated by ``/``, none starting with a digit, no empty part), else what it must be (as
    rcl's ``rcl_validate_topic_name`` rules)."""
    if _TOPIC.fullmatch(name) is None:
        return ("must be a ROS 2 topic name: names of letters, digits and _ separated by /, none starting with a "
                "digit, no spaces or other characters")
    return None


def controller_yaml(scenario: Scenario, name: str = "mecanum_drive_controller", namespace: str = "") -> str:
    """The controller_manager + ``mecanum_drive_controller`` YAML for the scenario's robot.

    ``kinematics.wheels_radius`` is R_w (m), ``kinematics.sum_of_robot_center_projection_on_X_Y_axis``
    is lx + ly (m), the update rate is 1/Ts (Hz), the pose covariance diagonal is the scenario's
    noise W (m², m², rad²) on (x, y, yaw); numbers at their shortest round-trip decimal. The
    reference (``~/reference``, geometry_msgs/TwistStamped in the body frame) is what ``mecanum ros2
    drive`` publishes on ``cmd_vel``: remap one onto the other. With ``namespace`` (``/robot1``) the
    nodes are named fully (``/robot1/mecanum_drive_controller``), as rcl matches a namespaced node.
    """
    if (problem := namespace_problem(namespace)) is not None:
        raise ValueError(f"namespace: {problem}, got {namespace!r}")
    ns = "/".join(p for p in namespace.strip().strip("/").split("/") if p)
    prefix = f"/{ns}/" if ns else ""
    g = scenario.geometry
    ts = float(scenario.controller.sample_time)
    w = scenario.sensor.matrix
    pose_cov = [float(w[0][0]), float(w[1][1]), 0.0, 0.0, 0.0, float(w[2][2])]
    lines = [
        f"# mecanum ros2 params {scenario.name}: ros2_controllers mecanum_drive_controller for this robot",
        "# wheel order FL, FR, RR, RL (mecanum's own is FL, FR, RL, RR)",
        f"{prefix}controller_manager:",
        "  ros__parameters:",
        f"    update_rate: {int(round(1.0 / ts))}  # Hz = 1 / Ts",
        f"    {name}:",
        "      type: mecanum_drive_controller/MecanumDriveController",
        "",
        f"{prefix}{name}:",
        "  ros__parameters:",
        "    reference_timeout: " + _f(max(3.0 * ts, 0.1)),
    ]
    for joint, key in zip(JOINT_NAMES, ("front_left", "front_right", "rear_right", "rear_left")):
        lines.append(f"    {key}_wheel_command_joint_name: \"{joint}\"")
    for joint, key in zip(JOINT_NAMES, ("front_left", "front_right", "rear_right", "rear_left")):
        lines.append(f"    {key}_wheel_state_joint_name: \"{joint}\"")
    lines += [
        "    kinematics:",
        "      base_frame_offset: {x: 0.0, y: 0.0, theta: 0.0}",
        f"      wheels_radius: {_f(g.wheel_radius)}  # m",
        f"      sum_of_robot_center_projection_on_X_Y_axis: {_sum(g.lx, g.ly)}  # m, lx + ly",
        "    base_frame_id: \"base_link\"",
        "    odom_frame_id: \"odom\"",
        "    enable_odom_tf: true",
        "    pose_covariance_diagonal: [" + ", ".join(_f(v) for v in pose_cov) + "]",
        "    twist_covariance_diagonal: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
    ]
    return "\n".join(lines) + "\n"
