"""The ROS 2 message types the bridge uses, as cyclonedds IDL structs (wire-compatible with ROS 2).

ROS 2's rmw layers map ``pkg/msg/Type`` to the DDS type ``pkg::msg::dds_::Type_`` with the same
fields in the same order, serialised as XCDR1 (plain CDR), so a DataReader of these types on topic
``rt/cmd_vel`` receives what ``ros2 topic pub /cmd_vel geometry_msgs/msg/Twist`` sends, and back.
Units are ROS's (REP-103): m, m/s, rad, rad/s; stamps in s + ns.
"""

# no "from __future__ import annotations": cyclonedds resolves the field types at run time

import math
from dataclasses import dataclass, field
from pathlib import Path

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, bounded_str, float64, int32, sequence, uint8, uint32

#: The project's own message definitions (``mecanum_msgs``), as ROS 2 ``.msg`` files.
MSG_DIR = Path(__file__).resolve().parent / "msg"

__all__ = [
    "Time", "Header", "Vector3", "Twist", "TwistStamped", "Point", "Quaternion", "Pose", "PoseStamped",
    "PoseWithCovariance", "TwistWithCovariance", "Odometry", "Path", "Float64",
    "MultiArrayDimension", "MultiArrayLayout", "Float64MultiArray", "Clock",
    "Gid", "NodeEntitiesInfo", "ParticipantEntitiesInfo", "FleetEvent", "MSG_DIR",
    "time_msg", "seconds", "yaw_quaternion", "quaternion_yaw",
]


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """builtin_interfaces/Time: ``sec`` (s) + ``nanosec`` (ns, < 1e9)."""

    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    """std_msgs/Header: stamp and frame id."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    """geometry_msgs/Vector3."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    """geometry_msgs/Twist: linear (m/s) and angular (rad/s) velocity; on ``cmd_vel`` in the body frame."""

    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    """geometry_msgs/TwistStamped: a header (stamp = the sample's time, frame ``base_link``) and the
    body twist (m/s, rad/s) — what ros2_controllers' ``mecanum_drive_controller`` takes on
    ``~/reference`` since Jazzy."""

    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    """geometry_msgs/Point (m)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    """geometry_msgs/Quaternion (x, y, z, w; ROS's default is the identity)."""

    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    """geometry_msgs/Pose: position (m) and orientation."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    """geometry_msgs/PoseStamped."""

    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    """geometry_msgs/PoseWithCovariance: 6×6 row-major covariance of (x, y, z, roll, pitch, yaw) (m², rad²)."""

    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    """geometry_msgs/TwistWithCovariance."""

    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    """nav_msgs/Odometry: pose in ``header.frame_id`` (odom), twist in ``child_frame_id`` (base_link)."""

    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    """nav_msgs/Path: a sequence of stamped poses."""

    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


@dataclass
class Float64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    """std_msgs/Float64."""

    data: float64 = 0.0


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    """std_msgs/MultiArrayDimension."""

    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    """std_msgs/MultiArrayLayout."""

    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    """std_msgs/Float64MultiArray (forward_command_controller's command)."""

    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float64] = field(default_factory=list)


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    """rosgraph_msgs/Clock: the simulation time on ``/clock``."""

    clock: Time = field(default_factory=Time)


@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    """rmw_dds_common/Gid: a DDS entity's GUID (16 bytes), as ROS 2's graph names entities."""

    data: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    """rmw_dds_common/NodeEntitiesInfo: a ROS node (namespace, name) and its readers and writers."""

    node_namespace: bounded_str[256] = "/"
    node_name: bounded_str[256] = ""
    reader_gid_seq: sequence[Gid] = field(default_factory=list)
    writer_gid_seq: sequence[Gid] = field(default_factory=list)


@dataclass
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    """rmw_dds_common/ParticipantEntitiesInfo: what a participant says on ``ros_discovery_info`` so
    that ROS 2's graph (``ros2 node list``, rclpy's ``get_node_names``) shows its nodes."""

    gid: Gid = field(default_factory=Gid)
    node_entities_info_seq: sequence[NodeEntitiesInfo] = field(default_factory=list)


@dataclass
class FleetEvent(IdlStruct, typename="mecanum_msgs::msg::dds_::FleetEvent_"):
    """mecanum_msgs/FleetEvent (``mecanum/ros2/msg/FleetEvent.msg``): what a live fleet's coordinator
    decided or learnt — ``kind`` held / released / delay / swap / lost / rejoined, the ``robot``, the graph
    ``event`` (a gate, a zone), the ``others`` involved, a ``value`` in s."""

    stamp: Time = field(default_factory=Time)
    kind: str = ""
    robot: str = ""
    event: str = ""
    others: sequence[str] = field(default_factory=list)
    value: float64 = 0.0


def time_msg(t: float) -> Time:
    """A builtin_interfaces/Time for ``t`` seconds (≥ 0), rounded to the nanosecond."""
    ns = int(round(float(t) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(stamp: Time) -> float:
    """A Time as seconds (s)."""
    return stamp.sec + stamp.nanosec * 1e-9


def yaw_quaternion(theta: float) -> Quaternion:
    """The quaternion of a rotation by ``theta`` (rad) about z."""
    return Quaternion(0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0))


def quaternion_yaw(q: Quaternion) -> float:
    """The yaw (rad, in (−π, π]) of a quaternion (rotation about z taken as is)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
