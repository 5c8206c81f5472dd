"""ROS messages ↔ the arrays safelang computes with (REP 103 axes, REP 118 depth images), for ROS 1 and ROS 2 alike
(and for the ``rosbags`` library's messages of either).

Readers read messages by their fields only, whichever version's classes they are (``CameraInfo.K`` in ROS 1,
``.k`` in ROS 2; stamps with ``to_sec()`` or ``sec``/``nanosec``). Writers build the classes of the message
packages this process imported (one ROS version per process, :mod:`safelang.ros`). Readers raise :class:`MessageError` (a ``ValueError``, one line) on a message they cannot trust — an
unsupported encoding, a buffer that does not match the declared size, a non-finite pose — so the node can fail
closed; writers build the messages the node and the simulator publish.
"""
from __future__ import annotations

from array import array as typed_array
import math

import numpy as np

from safelang.maps import MapSpec

COLOUR_ENCODINGS = ("rgb8", "bgr8")
DEPTH_ENCODINGS = {"16UC1": 1e-3, "mono16": 1e-3, "32FC1": 1.0}     # metres per unit (REP 118: 16-bit in mm)
OCCUPIED_AT = 50                 # nav_msgs/OccupancyGrid: 0-100 occupancy probability [%], -1 unknown


class MessageError(ValueError):
    """A message that does not parse (its reason in one line)."""


def seconds(stamp) -> float:
    """A stamp [s]: ROS 1's ``rospy.Time`` or ROS 2's ``builtin_interfaces/Time`` (also ``rosbags``' messages)."""
    if hasattr(stamp, "to_sec"):
        return float(stamp.to_sec())
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _is_ros2(cls) -> bool:
    """Whether ``cls`` is a ROS 2 (rosidl) message class."""
    return hasattr(cls, "get_fields_and_field_types")


def _buffer(msg, channels: int, itemsize: int) -> np.ndarray:
    """``(height, width * channels * itemsize)`` uint8 rows of an Image, its row padding removed."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * itemsize
    if h <= 0 or w <= 0:
        raise MessageError(f"image of {w}×{h} pixels")
    if step < row or len(msg.data) < step * h:
        raise MessageError(f"{msg.encoding} image of {w}×{h}: {len(msg.data)} bytes with step {step}, "
                           f"needs step ≥ {row} and {step * h} bytes")
    return np.frombuffer(bytes(msg.data), dtype=np.uint8, count=step * h).reshape(h, step)[:, :row]


def colour_image(msg) -> np.ndarray:
    """A ``sensor_msgs/Image`` in rgb8 or bgr8 → ``(H, W, 3)`` uint8 RGB."""
    if msg.encoding not in COLOUR_ENCODINGS:
        raise MessageError(f"colour image encoding {msg.encoding!r}: expected one of {', '.join(COLOUR_ENCODINGS)}")
    rgb = _buffer(msg, 3, 1).reshape(int(msg.height), int(msg.width), 3)
    return np.ascontiguousarray(rgb[..., ::-1] if msg.encoding == "bgr8" else rgb)


def depth_image(msg) -> np.ndarray:
    """A ``sensor_msgs/Image`` in 16UC1 (mm) or 32FC1 (m) → ``(H, W)`` float32 metres, 0 where nothing was
    measured (0, NaN or ±inf in the message)."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise MessageError(f"depth image encoding {msg.encoding!r}: expected 16UC1 (mm) or 32FC1 (m)")
    floating = msg.encoding == "32FC1"
    itemsize = 4 if floating else 2
    dtype = np.dtype(np.float32 if floating else np.uint16).newbyteorder(">" if msg.is_bigendian else "<")
    raw = _buffer(msg, 1, itemsize)
    depth = np.ascontiguousarray(raw).view(dtype).reshape(int(msg.height), int(msg.width)).astype(np.float32)
    depth *= DEPTH_ENCODINGS[msg.encoding]
    depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return depth


def label_image(msg) -> np.ndarray:
    """A 16UC1 segmentation ``sensor_msgs/Image`` (object index + 1, 0 = nothing) → ``(H, W)`` int64 indices
    (−1 = nothing), as :class:`~safelang.env.Observation` holds them."""
    if msg.encoding not in ("16UC1", "mono16"):
        raise MessageError(f"segmentation encoding {msg.encoding!r}: expected 16UC1 (object index + 1)")
    dtype = np.dtype(np.uint16).newbyteorder(">" if msg.is_bigendian else "<")
    raw = np.ascontiguousarray(_buffer(msg, 1, 2)).view(dtype).reshape(int(msg.height), int(msg.width))
    return raw.astype(np.int64) - 1


def intrinsics(msg) -> tuple[np.ndarray, tuple[int, int]]:
    """A ``sensor_msgs/CameraInfo`` → its ``(3, 3)`` matrix K and ``(width, height)``."""
    k = np.asarray(msg.K if hasattr(msg, "K") else msg.k, dtype=np.float64).reshape(-1)
    if k.shape != (9,) or not np.isfinite(k).all() or k[0] <= 0 or k[4] <= 0:
        raise MessageError(f"camera_info K={list(k)}: needs fx, fy > 0, all finite")
    return k.reshape(3, 3), (int(msg.width), int(msg.height))


def yaw(q) -> float:
    """Heading [rad] of a ``geometry_msgs/Quaternion`` (rotation about z; REP 103)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def planar_pose(pose) -> np.ndarray:
    """A ``geometry_msgs/Pose`` → ``(x, y, θ)``."""
    p, q = pose.position, pose.orientation
    out = np.array([p.x, p.y, yaw(q)], dtype=np.float64)
    if not np.isfinite(out).all() or not np.isfinite([q.x, q.y, q.z, q.w]).all():
        raise MessageError(f"pose ({p.x}, {p.y}, {p.z}; {q.x}, {q.y}, {q.z}, {q.w}) is not finite")
    if abs(math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2) - 1.0) > 0.05:
        raise MessageError(f"orientation ({q.x}, {q.y}, {q.z}, {q.w}) is not a unit quaternion")
    return out


def transform_matrix(transform) -> np.ndarray:
    """A ``geometry_msgs/Transform`` → ``(4, 4)``."""
    from safelang.sequence.tum import matrix_from_pose

    t, q = transform.translation, transform.rotation
    return matrix_from_pose(np.array([t.x, t.y, t.z]), np.array([q.x, q.y, q.z, q.w]))


def occupancy(msg, spec: MapSpec) -> np.ndarray:
    """A ``nav_msgs/OccupancyGrid`` → ``(W, H)`` bool on ``spec``: a cell is failure when any part of it covers
    an occupied (≥ 50 %) or unknown (−1) cell of the message, or lies outside it (unknown, too). Resampled, not
    rounded: each of ``spec``'s cells looks at every message cell it overlaps."""
    info = msg.info
    res, w, h = float(info.resolution), int(info.width), int(info.height)
    o = info.origin
    if res <= 0 or w <= 0 or h <= 0 or len(msg.data) != w * h:
        raise MessageError(f"occupancy grid {w}×{h} at {res} m with {len(msg.data)} cells")
    if abs(yaw(o.orientation)) > 1e-3:
        raise MessageError(f"occupancy grid origin rotated by {yaw(o.orientation):.3f} rad: only axis-aligned maps")
    source = np.asarray(msg.data, dtype=np.int16).reshape(h, w).T          # (W, H): [ix, iy]
    blocked = (source < 0) | (source >= OCCUPIED_AT)
    # a message cell index range per spec cell, inclusive, clipped: outside the message is unknown
    edges = [spec.origin[a] + spec.resolution * np.arange(spec.shape[a] + 1) for a in (0, 1)]
    first = [np.floor((edges[a][:-1] - (o.position.x, o.position.y)[a]) / res + 1e-9).astype(int) for a in (0, 1)]
    last = [np.ceil((edges[a][1:] - (o.position.x, o.position.y)[a]) / res - 1e-9).astype(int) - 1 for a in (0, 1)]
    size = (w, h)
    inside = [(first[a] >= 0) & (last[a] < size[a]) for a in (0, 1)]
    # any blocked cell in a rectangle: 2-D prefix sums
    table = np.zeros((w + 1, h + 1), dtype=np.int64)
    table[1:, 1:] = blocked.cumsum(0).cumsum(1)
    i0, i1 = np.clip(first[0], 0, w - 1), np.clip(last[0], 0, w - 1) + 1
    j0, j1 = np.clip(first[1], 0, h - 1), np.clip(last[1], 0, h - 1) + 1
    count = (table[i1][:, j1] - table[i0][:, j1] - table[i1][:, j0] + table[i0][:, j0])
    return (count > 0) | ~(inside[0][:, None] & inside[1][None, :])


# --- writers -------------------------------------------------------------------------------------------------
def header(stamp, frame: str):
    from std_msgs.msg import Header

    return Header(stamp=stamp, frame_id=frame)


def image_message(array: np.ndarray, encoding: str, stamp, frame: str):
    """``(H, W, 3)`` uint8 RGB (``rgb8``), ``(H, W)`` float metres (``32FC1``) or ``(H, W)`` uint16 (``16UC1``)
    → a ``sensor_msgs/Image``."""
    from sensor_msgs.msg import Image

    dtype = {"rgb8": np.uint8, "bgr8": np.uint8, "32FC1": np.float32, "16UC1": np.uint16}[encoding]
    a = np.ascontiguousarray(array, dtype=dtype)
    if encoding == "bgr8":
        a = np.ascontiguousarray(a[..., ::-1])
    h, w = a.shape[:2]
    data = typed_array("B", a.tobytes()) if _is_ros2(Image) else a.tobytes()   # rclpy's fast path for uint8[]
    return Image(header=header(stamp, frame), height=h, width=w, encoding=encoding, is_bigendian=0,
                 step=a.strides[0], data=data)


def camera_info_message(k: np.ndarray, size: tuple[int, int], stamp, frame: str):
    """A ``sensor_msgs/CameraInfo`` of a pinhole camera without distortion."""
    from sensor_msgs.msg import CameraInfo

    k = np.asarray(k, dtype=np.float64)
    p = np.zeros((3, 4))
    p[:, :3] = k
    fields = {"D": [0.0] * 5, "K": k.reshape(-1).tolist(), "R": np.eye(3).reshape(-1).tolist(), "P": p.reshape(-1).tolist()}
    if _is_ros2(CameraInfo):                    # ROS 2 spells them in lower case
        fields = {name.lower(): value for name, value in fields.items()}
    return CameraInfo(header=header(stamp, frame), width=int(size[0]), height=int(size[1]), distortion_model="plumb_bob",
                      **fields)


def pose_message(xyt, z: float = 0.0):
    """``(x, y, θ)`` → a ``geometry_msgs/Pose``."""
    from geometry_msgs.msg import Point, Pose, Quaternion

    x, y, th = (float(v) for v in xyt)
    return Pose(position=Point(x=x, y=y, z=float(z)),
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)))


def twist(v: float, w: float):
    """A ``geometry_msgs/Twist``: forward speed ``v`` [m/s], turn rate ``w`` [rad/s]."""
    from geometry_msgs.msg import Twist, Vector3

    return Twist(linear=Vector3(x=float(v), y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=float(w)))


def twist_of(msg) -> tuple[float, float]:
    """``(v, ω)`` of a ``geometry_msgs/Twist`` or ``TwistStamped`` (its forward speed and turn rate)."""
    t = msg.twist if hasattr(msg, "twist") else msg
    return float(t.linear.x), float(t.angular.z)


def transform_message(msg, parent: str, child: str, matrix: np.ndarray, stamp):
    """``child``'s ``(4, 4)`` pose in ``parent`` → a ``geometry_msgs/TransformStamped`` (``msg``: the message
    classes, :attr:`~safelang.ros.transport.Transport.msg`)."""
    from safelang.sequence.tum import quaternion_from_matrix

    m = msg.TransformStamped()
    m.header = header(stamp, parent)
    m.child_frame_id = child
    t, q = m.transform.translation, m.transform.rotation
    t.x, t.y, t.z = (float(v) for v in matrix[:3, 3])
    q.x, q.y, q.z, q.w = (float(v) for v in quaternion_from_matrix(matrix[:3, :3]))
    return m


def grid_message(cells: np.ndarray, spec: MapSpec, stamp, frame: str):
    """``(W, H)`` bool (100 where ``True``, else 0) or int8 occupancy on ``spec`` → a ``nav_msgs/OccupancyGrid``."""
    from nav_msgs.msg import MapMetaData, OccupancyGrid

    cells = np.asarray(cells)
    values = np.where(cells, 100, 0) if cells.dtype == bool else cells
    info = MapMetaData(map_load_time=stamp, resolution=float(spec.resolution), width=int(spec.shape[0]),
                       height=int(spec.shape[1]), origin=pose_message((spec.origin[0], spec.origin[1], 0.0)))
    data = typed_array("b", values.astype(np.int8).T.tobytes())
    return OccupancyGrid(header=header(stamp, frame), info=info, data=data if _is_ros2(OccupancyGrid) else data.tolist())
