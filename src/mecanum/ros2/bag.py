"""A run as a rosbag2 directory (MCAP storage, ``metadata.yaml``) with ROS 2's standard messages.

:func:`write_bag` writes one :class:`~mecanum.sim.results.SimulationResult` through ``rosbags`` (pure
Python, the ``ros`` extra: ``pip install 'mecanum[ros]'``); Foxglove, ``ros2 bag`` (Jazzy and later)
and the ``mcap`` readers open it. Every timestamp — the bag's log time and each header's stamp — is
the simulation time t_k of the sample (ns, rounded), so a bag of a run that starts at 0 s starts at
the epoch. One message per topic per sample, except ``/plan`` (see :data:`TOPICS`):

============== ============================ ========= ==============================================
topic          type                         frame     content (SI units)
============== ============================ ========= ==============================================
/cmd_vel       geometry_msgs/msg/Twist      base_link body twist of the wheel speeds held over
                                                      [t_k, t_k+1] (m/s, rad/s), as a plain Twist
                                                      (the live bridge sends TwistStamped by
                                                      default: ``--cmd-vel-type``)
/odom          nav_msgs/msg/Odometry        odom →    true pose X (m, rad as a quaternion about z);
                                            base_link twist in base_link (REP 105): the one that
                                                      takes X_k to X_k+1 (exact SE(2) log / Ts), at
                                                      the last sample that of the wheel speeds
/odom_measured nav_msgs/msg/Odometry        odom →    measured pose Y = X + e with covariance W (x, y,
                                            base_link yaw rows/columns of the 6×6); twist of the
                                                      wheel speeds (zero covariance: not measured)
/joint_states  sensor_msgs/msg/JointState   —         the four wheels (ros2_controllers' order FL, FR,
                                                      RR, RL): angle ∫ω dt (rad), speed ω (rad/s)
/tf            tf2_msgs/msg/TFMessage       odom →    true pose X as a transform
                                            base_link
/plan          nav_msgs/msg/Path            odom      the nominal plan at the start, and at each
                                                      re-plan the reference tracked from then on;
                                                      poses every ``plan_period`` (s), each stamped
                                                      with its time
/reference     geometry_msgs/msg/PoseStamped odom     reference pose Y_ref (m, rad)
/delay         std_msgs/msg/Float64         —         δ(t) of the reference (s)
============== ============================ ========= ==============================================

Topics sit under :attr:`BagOptions.namespace` (``/<robot>/cmd_vel`` for a fleet's robot).

The fixed-size messages (all but ``/plan``) are serialised here, from numpy, straight into CDR bytes
(:func:`cdr_layout`): one template per topic, numbers written by column. The tests hold every byte
to rosbags' own serialiser. Only ``rosbags`` and numpy are used; ``rosbags`` is imported inside
:func:`write_bag`, so importing this module costs nothing.
"""

from __future__ import annotations

import functools
import math
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from mecanum.model.kinematics import body_twist
from mecanum.ros2.conventions import JOINT_NAMES, ROS2_FROM_OURS

if TYPE_CHECKING:  # pragma: no cover
    from mecanum.sim.results import SimulationResult

__all__ = [
    "BAG_DIR",
    "TOPICS",
    "BagOptions",
    "CdrLayout",
    "cdr_layout",
    "topic_name",
    "bag_messages",
    "write_bag",
]

Array = NDArray[np.float64]

#: The bag's folder inside a command's --out.
BAG_DIR = "bag"

#: (topic, message type) of a bag, in the order they are registered.
TOPICS: tuple[tuple[str, str], ...] = (
    ("cmd_vel", "geometry_msgs/msg/Twist"),
    ("odom", "nav_msgs/msg/Odometry"),
    ("odom_measured", "nav_msgs/msg/Odometry"),
    ("joint_states", "sensor_msgs/msg/JointState"),
    ("tf", "tf2_msgs/msg/TFMessage"),
    ("plan", "nav_msgs/msg/Path"),
    ("reference", "geometry_msgs/msg/PoseStamped"),
    ("delay", "std_msgs/msg/Float64"),
)

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
#: numpy codes of ROS's primitive types in little-endian CDR.
_CDR_CODES = {"float64": "<f8", "float32": "<f4", "int64": "<i8", "uint64": "<u8", "int32": "<i4", "uint32": "<u4",
              "int16": "<i2", "uint16": "<u2", "int8": "<i1", "uint8": "<u1", "byte": "<u1", "char": "<u1", "bool": "<u1"}
#: The message types the bag writes at a fixed size (every topic but /plan).
_FIXED = ("geometry_msgs/msg/Twist", "std_msgs/msg/Float64", "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry",
          "tf2_msgs/msg/TFMessage", "sensor_msgs/msg/JointState")


@functools.cache
def _typestore():  # type: ignore[no-untyped-def]
    """rosbags' store of the ROS 2 (Jazzy) message definitions: the bag's messages' layouts."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _ros_name(value: str, field: str, allow_empty: bool) -> str:
    """``value`` as a ROS name (tokens ``[A-Za-z_][A-Za-z0-9_]*`` joined by ``/``), without a
    leading or trailing slash; ValueError naming ``field`` otherwise."""
    if not isinstance(value, str):
        raise ValueError(f"{field}: must be a string, got {value!r}")
    inner = value.strip("/") if value.startswith("/") else value
    if inner == "" and allow_empty:
        return ""
    if not all(_NAME.fullmatch(tok) for tok in inner.split("/")):
        raise ValueError(f"{field}: must be a ROS name (letters, digits, '_' in tokens joined by '/'), got {value!r}")
    return inner


@dataclass(frozen=True, slots=True)
class BagOptions:
    """How a run is written as a bag.

    Parameters
    ----------
    namespace : str
        Prefix of every topic: ``""`` → ``/cmd_vel``, ``"robot_1"`` → ``/robot_1/cmd_vel``.
    odom_frame, base_frame : str
        The fixed frame of poses and plans and the robot's body frame (REP 105 names by default;
        a fleet's robot would use e.g. ``robot_1/odom``).
    joint_names : tuple of 4 str
        The wheels' joint names in ros2_controllers' order (FL, FR, RR, RL).
    plan_period : float
        Time between the poses of a ``/plan`` message (s), > 0; rounded to a whole number of samples.
    compress : bool
        zstd-compress the MCAP chunks (about 9× smaller for the paper run, ~0.15 s more); every
        MCAP reader and ros2 bag's mcap plugin read them.
    """

    namespace: str = ""
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    joint_names: tuple[str, str, str, str] = JOINT_NAMES
    plan_period: float = 0.1
    compress: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "namespace", _ros_name(self.namespace, "namespace", True))
        _ros_name(self.odom_frame, "odom_frame", False)
        _ros_name(self.base_frame, "base_frame", False)
        names = tuple(self.joint_names)
        if len(names) != 4 or len(set(names)) != 4:
            raise ValueError(f"joint_names: must be 4 distinct names, got {self.joint_names!r}")
        for n in names:
            _ros_name(n, "joint_names", False)
        object.__setattr__(self, "joint_names", names)
        p = self.plan_period
        if not (isinstance(p, (int, float)) and math.isfinite(p) and p > 0):
            raise ValueError(f"plan_period: must be a finite number > 0 (s), got {p!r}")


def topic_name(topic: str, namespace: str = "") -> str:
    """The full name of ``topic`` under ``namespace``: ``/cmd_vel``, ``/robot_1/cmd_vel``."""
    ns = namespace.strip("/")
    return f"/{ns}/{topic}" if ns else f"/{topic}"


# ---------------------------------------------------------------------------------------------
# CDR of fixed-size messages, from numpy


class CdrLayout:
    """The CDR bytes of a message type whose size is fixed (constant strings and sequence lengths):
    a template with its number fields at known offsets, filled for many messages at once.

    Built from the message's definition (:meth:`of`), or field by field in declaration order
    (:meth:`number`, :meth:`string`, :meth:`count`); alignment is CDR's (each primitive at a multiple of its size, counted from the
    byte after the 4-byte encapsulation header).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._fields: dict[str, tuple[int, str, int]] = {}

    def _align(self, size: int) -> None:
        self._buf += bytes((-len(self._buf)) % size)

    def number(self, name: str, code: str = "<f8", count: int = 1) -> CdrLayout:
        """A number field (numpy ``code``), or a fixed array of ``count`` of them, named ``name``."""
        size = np.dtype(code).itemsize
        self._align(size)
        self._fields[name] = (len(self._buf), code, count)
        self._buf += bytes(size * count)
        return self

    def count(self, n: int) -> CdrLayout:
        """The length of a sequence (uint32) that is always ``n``."""
        self._align(4)
        self._buf += struct.pack("<I", n)
        return self

    def string(self, text: str) -> CdrLayout:
        """A string that is always ``text``."""
        data = text.encode() + b"\x00"
        self.count(len(data))
        self._buf += data
        return self

    @classmethod
    def of(cls, msgtype: str, strings: dict[str, str | Sequence[str]] | None = None,
           lengths: dict[str, int] | None = None) -> CdrLayout:
        """The layout of ROS 2 message type ``msgtype`` from its definition as ROS ships it (rosbags'
        type store: the one source of every field's order and type). Number fields are named by
        their dotted path (``header.stamp.sec``, ``pose.pose.position.x``; a sequence's elements
        ``transforms[0].…``); ``strings`` gives each string field its constant text (a sequence of
        strings its texts) and ``lengths`` each other sequence its constant length, by path."""
        layout = cls()
        layout._walk(msgtype, "", strings or {}, lengths or {})
        return layout

    def _walk(self, msgtype: str, prefix: str, strings: dict, lengths: dict) -> None:
        from rosbags.typesys.base import Nodetype

        for name, (kind, detail) in _typestore().fielddefs[msgtype][1]:
            path = prefix + name
            if kind == Nodetype.NAME:
                self._walk(detail, path + ".", strings, lengths)
            elif kind == Nodetype.BASE:
                if detail[0] == "string":
                    self.string(strings[path])
                else:
                    self.number(path, _CDR_CODES[detail[0]])
            else:  # an array (fixed count) or a sequence (a count, then the items)
                (item_kind, item), count = detail
                if kind == Nodetype.SEQUENCE:
                    count = len(strings[path]) if path in strings else lengths[path]
                    self.count(count)
                if item_kind == Nodetype.NAME:
                    for k in range(count):
                        self._walk(item, f"{path}[{k}].", strings, lengths)
                elif item[0] == "string":
                    for text in strings[path]:
                        self.string(text)
                elif count:
                    self.number(path, _CDR_CODES[item[0]], count)

    @property
    def size(self) -> int:
        """Bytes of one message, the encapsulation header included."""
        return len(_ENCAPSULATION) + len(self._buf)

    def fill(self, n: int, values: dict[str, object]) -> NDArray[np.uint8]:
        """``n`` messages, shape (n, :attr:`size`) bytes: the template with each named field set
        from ``values`` (arrays of shape (n,) or (n, count), or scalars); fields not given stay 0."""
        unknown = set(values) - set(self._fields)
        if unknown:
            raise KeyError(f"no such fields: {sorted(unknown)}")
        raw = np.empty((n, self.size), dtype=np.uint8)
        raw[:] = np.frombuffer(_ENCAPSULATION + bytes(self._buf), dtype=np.uint8)
        names = list(self._fields)
        dtype = np.dtype(
            {
                "names": names,
                "formats": [(self._fields[k][1], (self._fields[k][2],)) if self._fields[k][2] > 1 else self._fields[k][1] for k in names],
                "offsets": [len(_ENCAPSULATION) + self._fields[k][0] for k in names],
                "itemsize": self.size,
            }
        )
        view = raw.view(dtype).reshape(n)
        for name, value in values.items():
            view[name] = value
        return raw


def cdr_layout(msgtype: str, options: BagOptions) -> CdrLayout:
    """The :class:`CdrLayout` of a fixed-size message type of the bag (every topic but ``/plan``),
    with the frames and joint names of ``options``: its fields as ROS defines them."""
    if msgtype not in _FIXED:
        raise ValueError(f"msgtype: {msgtype!r} has no fixed-size layout here")
    odom, base = options.odom_frame, options.base_frame
    strings: dict[str, str | Sequence[str]] = {
        "header.frame_id": "" if msgtype == "sensor_msgs/msg/JointState" else odom, "child_frame_id": base,
        "transforms[0].header.frame_id": odom, "transforms[0].child_frame_id": base, "name": options.joint_names,
    }
    return CdrLayout.of(msgtype, strings, {"transforms": 1, "position": 4, "velocity": 4, "effort": 0})


# ---------------------------------------------------------------------------------------------
# The run's messages


def _stamps(time: Array) -> NDArray[np.int64]:
    t = np.asarray(time, dtype=float)
    if t.size and not (np.all(np.isfinite(t)) and t[0] >= 0 and np.all(np.diff(t) >= 0)):
        raise ValueError("time: bag timestamps must be finite, >= 0 s and in order")
    return np.round(t * 1e9).astype(np.int64)


def _quaternion_z(theta: Array) -> tuple[Array, Array]:
    """(qz, qw) of a rotation by θ (rad) about z."""
    half = 0.5 * np.asarray(theta, dtype=float)
    return np.sin(half), np.cos(half)


def _se2_log_rate(pose: Array, time: Array, fallback: Array) -> Array:
    """Body twist (m/s, m/s, rad/s) that the exact SE(2) step turns X_k into X_k+1 over
    t_k+1 − t_k; the last row (and rows with no time step) is ``fallback``'s."""
    out = np.array(fallback, dtype=float, copy=True)
    if len(pose) < 2:
        return out
    x0, x1 = pose[:-1], pose[1:]
    dt = np.diff(time)
    dth = np.angle(np.exp(1j * (x1[:, 2] - x0[:, 2])))  # wrapped to (−π, π]
    c, s = np.cos(x0[:, 2]), np.sin(x0[:, 2])
    dx, dy = x1[:, 0] - x0[:, 0], x1[:, 1] - x0[:, 1]
    bx, by = c * dx + s * dy, -s * dx + c * dy  # displacement in the body frame at t_k
    h = 0.5 * dth
    small = np.abs(h) < 1e-4
    safe = np.where(small, 1.0, h)
    a = np.where(small, 1.0 - h * h / 3.0, safe * np.cos(safe) / np.sin(safe))  # (φ/2) cot(φ/2)
    vx, vy = a * bx + h * by, -h * bx + a * by  # V(φ)⁻¹ (bx, by)
    ok = dt > 0
    step = np.where(ok, dt, 1.0)
    out[:-1] = np.where(ok[:, None], np.stack([vx, vy, dth], axis=1) / step[:, None], out[:-1])
    return out


def _pose_covariance(w: Array) -> Array:
    """The 6×6 (x, y, z, roll, pitch, yaw) covariance, row-major (36,), of a 3×3 (x, y, θ) one."""
    cov = np.zeros((6, 6))
    idx = (0, 1, 5)
    for i, a in enumerate(idx):
        for j, b in enumerate(idx):
            cov[a, b] = w[i, j]
    return cov.reshape(36)


def _plan_indices(result: SimulationResult, period: float) -> tuple[int, list[int]]:
    """The sample stride of /plan poses and the samples at which a /plan is published: 0 and each
    re-plan (a ``clear`` event)."""
    time = np.asarray(result.time, dtype=float)
    ts = float(result.scenario.controller.sample_time)
    stride = max(1, int(round(period / ts)))
    at = [0]
    for e in result.events:
        if e.kind == "clear":
            k = int(np.clip(np.searchsorted(time, e.time - 0.5 * ts), 0, len(time) - 1))
            if k not in at:
                at.append(k)
    return stride, sorted(at)


def _columns(result: SimulationResult, options: BagOptions) -> dict[str, tuple[CdrLayout, dict[str, np.ndarray]]]:
    """Per fixed-size topic, its layout and its fields as arrays with one row per sample (N+1):
    computed once for the whole run, so the bytes do not depend on how the run is cut in blocks."""
    time = np.asarray(result.time, dtype=float)
    n = time.size
    ns = _stamps(time)
    def stamp(prefix: str = "") -> dict[str, np.ndarray]:
        return {f"{prefix}header.stamp.sec": ns // 1_000_000_000, f"{prefix}header.stamp.nanosec": ns % 1_000_000_000}

    geometry = result.scenario.geometry
    wheels = np.asarray(result.wheel_speeds, dtype=float)
    cmd = body_twist(geometry, wheels)
    X = np.asarray(result.state, dtype=float)
    Y = np.asarray(result.measurement, dtype=float)
    R = np.asarray(result.reference_pose, dtype=float)
    true_twist = _se2_log_rate(X, time, cmd * (1.0 - result.scenario.actuation.slip))
    w_cov = np.broadcast_to(_pose_covariance(np.asarray(result.scenario.sensor.covariance, dtype=float)), (n, 36))

    def pose_fields(p: Array, prefix: str, position: str = "position", orientation: str = "orientation") -> dict[str, np.ndarray]:
        qz, qw = _quaternion_z(p[:, 2])
        return {f"{prefix}{position}.x": p[:, 0], f"{prefix}{position}.y": p[:, 1],
                f"{prefix}{orientation}.z": qz, f"{prefix}{orientation}.w": qw}

    def twist_fields(xi: Array, prefix: str = "") -> dict[str, np.ndarray]:
        return {f"{prefix}linear.x": xi[:, 0], f"{prefix}linear.y": xi[:, 1], f"{prefix}angular.z": xi[:, 2]}

    ros = wheels[:, list(ROS2_FROM_OURS)]
    angle = np.zeros_like(ros)
    if n > 1:
        angle[1:] = np.cumsum(ros[:-1] * np.diff(time)[:, None], axis=0)
    layout = {msgtype: cdr_layout(msgtype, options) for _, msgtype in TOPICS if msgtype != "nav_msgs/msg/Path"}
    odom = layout["nav_msgs/msg/Odometry"]
    tf = "transforms[0]."
    return {
        "cmd_vel": (layout["geometry_msgs/msg/Twist"], twist_fields(cmd)),
        "odom": (odom, {**stamp(), **pose_fields(X, "pose.pose."), **twist_fields(true_twist, "twist.twist.")}),
        "odom_measured": (odom, {**stamp(), **pose_fields(Y, "pose.pose."), "pose.covariance": w_cov,
                                 **twist_fields(cmd, "twist.twist.")}),
        "joint_states": (layout["sensor_msgs/msg/JointState"], {**stamp(), "position": angle, "velocity": ros}),
        "tf": (layout["tf2_msgs/msg/TFMessage"],
               {**stamp(tf), **pose_fields(X, f"{tf}transform.", "translation", "rotation")}),
        "reference": (layout["geometry_msgs/msg/PoseStamped"], {**stamp(), **pose_fields(R, "pose.")}),
        "delay": (layout["std_msgs/msg/Float64"], {"data": np.asarray(result.delay, dtype=float)}),
    }


def bag_messages(
    result: SimulationResult, options: BagOptions = BagOptions(), start: int = 0, stop: int | None = None, *, columns=None
) -> dict[str, NDArray[np.uint8]]:
    """The CDR bytes of every fixed-size topic's messages for samples ``start … stop−1`` (default:
    all), one row per sample: topic (without namespace) → array (samples, bytes). ``/plan`` is not
    among them (its size varies). ``columns``: :func:`_columns` of the run, when already computed."""
    cols = _columns(result, options) if columns is None else columns
    n = len(result.time)
    a, b, _ = slice(start, stop).indices(n)
    m = max(b - a, 0)
    return {topic: layout.fill(m, {k: v[a:b] for k, v in fields.items()}) for topic, (layout, fields) in cols.items()}


def _path_message(typestore, poses: Array, times: NDArray[np.int64], stamp: int, frame: str) -> bytes:
    """CDR of a nav_msgs/Path of ``poses`` (m, rad) stamped ``times`` (ns), its header stamped
    ``stamp`` (ns), every frame ``frame``.

    From numpy when each PoseStamped starts 8-byte aligned (then all have one layout: the frames'
    usual lengths); otherwise through rosbags' serialiser.
    """
    n = len(poses)
    head = CdrLayout.of("std_msgs/msg/Header", {"frame_id": frame}).count(n)
    item = CdrLayout.of("geometry_msgs/msg/PoseStamped", {"header.frame_id": frame})
    qz, qw = _quaternion_z(poses[:, 2])
    if (head.size - 4) % 8 == 0 and (item.size - 4) % 8 == 0:
        h = head.fill(1, {"stamp.sec": stamp // 1_000_000_000, "stamp.nanosec": stamp % 1_000_000_000})
        items = item.fill(n, {
            "header.stamp.sec": times // 1_000_000_000, "header.stamp.nanosec": times % 1_000_000_000,
            "pose.position.x": poses[:, 0], "pose.position.y": poses[:, 1], "pose.orientation.z": qz, "pose.orientation.w": qw,
        })
        return h.tobytes() + items[:, len(_ENCAPSULATION):].tobytes()
    T = typestore.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    PoseStamped, Pose = T["geometry_msgs/msg/PoseStamped"], T["geometry_msgs/msg/Pose"]
    Point, Quaternion = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    msgs = [
        PoseStamped(
            Header(Time(int(t // 1_000_000_000), int(t % 1_000_000_000)), frame),
            Pose(Point(float(p[0]), float(p[1]), 0.0), Quaternion(0.0, 0.0, float(z), float(w))),
        )
        for p, t, z, w in zip(poses, times.tolist(), qz, qw)
    ]
    msg = T["nav_msgs/msg/Path"](Header(Time(stamp // 1_000_000_000, stamp % 1_000_000_000), frame), msgs)
    return bytes(typestore.serialize_cdr(msg, "nav_msgs/msg/Path"))


def _block_writer_class():
    """A rosbags ``Writer`` whose MCAP storage also takes whole blocks of fixed-size messages
    (:meth:`write_rows`): the records, chunks and message indexes are built with numpy, byte for byte
    what rosbags writes one message at a time (the tests compare the two files), in a fraction of
    the time. It uses rosbags' McapWriter internals; None when they are not the ones it knows."""
    from collections import defaultdict
    from io import BytesIO

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2 import storage_mcap as sm

    needed = ("PendingChunk", "McapWriter", "write_record", "write_uint64", "write_uint32", "write_uint16", "write_string")
    if not all(hasattr(sm, name) for name in needed) or not hasattr(sm.McapWriter, "close_chunk"):
        return None  # pragma: no cover - another rosbags: write message by message

    class BlockMcap(sm.McapWriter):
        def close_chunk(self) -> None:
            chunk = self.chunk
            rec = BytesIO()
            sm.write_uint64(rec, chunk.message_start_time)
            sm.write_uint64(rec, chunk.message_end_time)
            sm.write_uint64(rec, chunk.bio.tell())
            sm.write_uint32(rec, 0)
            compressed = self.compressor(chunk.bio.getvalue())
            sm.write_string(rec, self.compression)
            sm.write_uint64(rec, len(compressed))
            rec.write(compressed)
            chunk_start = self.bio.tell()
            sm.write_record(self.bio, 0x06, rec)
            chunk_end = self.bio.tell()
            offsets = []
            for cid, msgs in chunk.msgs.items():
                offsets.append((cid, self.bio.tell()))
                pairs = np.concatenate([np.asarray(m, dtype="<u8").reshape(-1, 2) for m in msgs]) if msgs else np.empty((0, 2), "<u8")
                rec = BytesIO()
                sm.write_uint16(rec, cid)
                sm.write_uint32(rec, len(pairs) * 16)
                rec.write(pairs.astype("<u8").tobytes())
                sm.write_record(self.bio, 0x07, rec)
            rec = BytesIO()
            sm.write_uint64(rec, chunk.message_start_time)
            sm.write_uint64(rec, chunk.message_end_time)
            sm.write_uint64(rec, chunk_start)
            sm.write_uint64(rec, chunk_end - chunk_start)
            sm.write_uint32(rec, len(offsets) * 10)
            for cid, offset in offsets:
                sm.write_uint16(rec, cid)
                sm.write_uint64(rec, offset)
            sm.write_uint64(rec, self.bio.tell() - chunk_end)
            sm.write_string(rec, self.compression)
            sm.write_uint64(rec, len(compressed))
            sm.write_uint64(rec, chunk.bio.tell())
            self.chunks.append(rec)
            self.chunk = sm.PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))

        def write_rows(self, cids: Sequence[int], stamps: NDArray[np.int64], rows: Sequence[NDArray[np.uint8]]) -> None:
            """Messages of samples k (``stamps`` (m,), ns), topic after topic within a sample:
            channel ``cids[j]`` gets ``rows[j][k]`` (fixed size per topic)."""
            m, J = len(stamps), len(cids)
            if m == 0:
                return
            sizes = [r.shape[1] for r in rows]
            rec = [1 + 8 + 22 + s for s in sizes]
            group = sum(rec)
            names, formats, offs = [], [], []
            at = 0
            for j, s in enumerate(sizes):
                for name, fmt, off in (("op", "u1", 0), ("len", "<u8", 1), ("cid", "<u2", 9), ("seq", "<u4", 11),
                                       ("log", "<u8", 15), ("pub", "<u8", 23), ("data", ("u1", (s,)), 31)):
                    names.append(f"{name}{j}")
                    formats.append(fmt)
                    offs.append(at + off)
                at += rec[j]
            blob = np.zeros(m, dtype=np.dtype({"names": names, "formats": formats, "offsets": offs, "itemsize": group}))
            for j in range(J):
                blob[f"op{j}"] = 0x05
                blob[f"len{j}"] = 22 + sizes[j]
                blob[f"cid{j}"] = cids[j]
                blob[f"log{j}"] = stamps
                blob[f"pub{j}"] = stamps
                blob[f"data{j}"] = rows[j]
            raw = memoryview(blob.view(np.uint8).reshape(-1))
            # every message's start and end in the block, in writing order
            rel = np.cumsum([0] + rec[:-1])
            starts = (np.arange(m)[:, None] * group + rel[None, :]).reshape(-1)
            ends = starts + np.tile(rec, m)
            msg_cid = np.tile(np.asarray(cids), m)
            msg_ts = np.repeat(stamps, J)
            first = 0
            total = m * J
            while first < total:
                chunk = self.chunk
                base = chunk.bio.tell() - int(starts[first])
                # rosbags closes the chunk after the first message that takes it past 2**20 bytes
                over = np.flatnonzero(base + ends[first:] > 2**20)
                last = first + int(over[0]) if over.size else total - 1
                sl = slice(first, last + 1)
                ts = msg_ts[sl]
                chunk.message_start_time = min(int(ts.min()), chunk.message_start_time)
                chunk.message_end_time = max(int(ts.max()), chunk.message_end_time)
                self.message_start_time = min(int(ts.min()), self.message_start_time)
                self.message_end_time = max(int(ts.max()), self.message_end_time)
                cid_sl = msg_cid[sl]
                for cid in [cids[(first + i) % J] for i in range(min(J, last + 1 - first))]:  # first-seen order
                    pick = cid_sl == cid
                    chunk.msgs[cid].append(np.stack([ts[pick], (base + starts[sl][pick])], axis=1).astype("<u8"))
                    self.channel_stats[cid] += int(pick.sum())
                chunk.bio.write(raw[int(starts[first]):int(ends[last])])
                first = last + 1
                if over.size:
                    self.close_chunk()

    class BlockWriter(Writer):
        STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: BlockMcap}

        def write_rows(self, connections, stamps: NDArray[np.int64], rows: Sequence[NDArray[np.uint8]]) -> None:
            """Write fixed-size messages of many samples at once (see ``BlockMcap.write_rows``)."""
            assert self.storage is not None
            self.storage.write_rows([c.id for c in connections], stamps, rows)
            if len(stamps):
                for c in connections:
                    self.counts[c.id] += len(stamps)
                self.min_timestamp = min(int(stamps.min()), self.min_timestamp)
                self.max_timestamp = max(int(stamps.max()), self.max_timestamp)

    return BlockWriter


def write_bag(
    result: SimulationResult,
    path: str | Path,
    options: BagOptions = BagOptions(),
    *,
    bulk: bool = True,
    block_samples: int = 4096,
) -> dict[str, int]:
    """Write ``result`` as a rosbag2 directory ``path`` (MCAP storage, ``metadata.yaml``).

    ``path`` must not exist (rosbags creates it). Messages are written in time order, sample by
    sample (a ``/plan`` first at its sample). Returns the number of messages per topic (full names).
    ``bulk``: write the fixed-size messages by blocks (the same bytes as one by one through rosbags'
    writer, much faster). The messages are built ``block_samples`` samples at a time (≥ 1), so the
    memory beyond the result's own arrays does not grow with the run. Needs ``rosbags`` (``pip install 'mecanum[ros]'``).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    time = np.asarray(result.time, dtype=float)
    ns = _stamps(time)
    if not (isinstance(block_samples, int) and block_samples >= 1):
        raise ValueError(f"block_samples: must be an integer >= 1, got {block_samples!r}")
    columns = _columns(result, options)
    stride, plan_at = _plan_indices(result, options.plan_period)
    nominal = np.asarray(result.nominal_pose, dtype=float)
    reference = np.asarray(result.reference_pose, dtype=float)
    n = time.size
    writer_class = (_block_writer_class() if bulk else None) or Writer
    counts: dict[str, int] = {}
    writer = writer_class(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
    if options.compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {
            topic: writer.add_connection(topic_name(topic, options.namespace), msgtype, typestore=typestore)
            for topic, msgtype in TOPICS
        }
        plans: dict[int, bytes] = {}
        for i, k in enumerate(plan_at):
            idx = np.unique(np.append(np.arange(k, n, stride), n - 1))
            source = nominal if i == 0 else reference
            plans[k] = _path_message(typestore, source[idx], ns[idx], int(ns[k]), options.odom_frame)
        order = [topic for topic, _ in TOPICS if topic in columns]
        plan_conn = conns["plan"]
        bounds = sorted(set(plans) | set(range(0, n, block_samples)) | {n})  # blocks: bytes in memory stay bounded
        for start, stop in zip(bounds[:-1], bounds[1:]):
            if start in plans:
                writer.write(plan_conn, int(ns[start]), plans[start])
            rows = bag_messages(result, options, start, stop, columns=columns)
            if hasattr(writer, "write_rows"):
                writer.write_rows([conns[t] for t in order], ns[start:stop], [rows[t] for t in order])
            else:
                streams = [(conns[t], memoryview(rows[t].reshape(-1)), rows[t].shape[1]) for t in order]
                for k, stamp in enumerate(ns[start:stop].tolist()):
                    for conn, data, size in streams:
                        writer.write(conn, stamp, data[k * size:(k + 1) * size])
        for topic in order:
            counts[topic_name(topic, options.namespace)] = n
        counts[topic_name("plan", options.namespace)] = len(plans)
    return counts
