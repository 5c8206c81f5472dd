"""What a ROS version has to give safelang's node and simulator: subscribe, publish, the clock, transforms and
shutdown. :class:`~safelang.ros.ros1.Ros1Transport` (rospy) and :class:`~safelang.ros.ros2.Ros2Transport`
(rclpy) implement it; everything else — message parsing, fault bounds, the schedule, the watchdog — is the
same code over both (:mod:`safelang.ros.env`, :mod:`safelang.ros_sim`).

Message types are named by their ROS name without the package (``"Twist"``, ``"Image"``, …; :data:`TYPES`);
:attr:`Transport.msg` holds the classes of that ROS version. Quality of service is one of three words, mapped
to what each version's users expect:

========== ============================================== ============================
qos        ROS 2                                          ROS 1
========== ============================================== ============================
sensor     best effort, volatile, keep last 5             queue 2 (big buffer)
reliable   reliable, volatile, keep last 10               queue 10
latched    reliable, transient local, keep last 1         latched publisher
========== ============================================== ============================

A ``latched`` subscription over ROS 2 also listens with volatile QoS, so a goal from a tool that publishes
volatile (RViz's goal tool) arrives as well as a map_server's latched map.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Protocol

import numpy as np

QOS = ("sensor", "reliable", "latched")
TYPES = {"Twist": "geometry_msgs", "TwistStamped": "geometry_msgs", "Vector3": "geometry_msgs",
         "Pose": "geometry_msgs", "PoseStamped": "geometry_msgs", "PoseWithCovarianceStamped": "geometry_msgs",
         "Point": "geometry_msgs", "Quaternion": "geometry_msgs", "TransformStamped": "geometry_msgs",
         "Image": "sensor_msgs", "CameraInfo": "sensor_msgs", "Odometry": "nav_msgs",
         "OccupancyGrid": "nav_msgs", "MapMetaData": "nav_msgs", "String": "std_msgs", "Header": "std_msgs"}
"""The message types safelang uses, by name → their package."""


class Publisher:
    """A publisher of either ROS version: :meth:`publish` a message, count the matched :meth:`subscribers`."""

    def __init__(self, publish: Callable[[Any], None], subscribers: Callable[[], int]) -> None:
        self.publish, self._subscribers = publish, subscribers

    def subscribers(self) -> int:
        """How many subscriptions are matched now."""
        return int(self._subscribers())


class Transport(Protocol):
    """One node's connection to ROS.

    Attributes:
        version: 1 or 2.
        msg: the message classes of :data:`TYPES`, as attributes (``transport.msg.Twist``).
        lost: why the connection is gone (``"ROS master unreachable"``), else ``None``; checked by
            :meth:`check`.
    """

    version: int
    msg: Any
    lost: str | None

    def subscribe(self, topic: str, type_name: str, callback: Callable, qos: str = "reliable") -> None: ...
    def publisher(self, topic: str, type_name: str, qos: str = "reliable") -> Publisher: ...
    def now(self):
        """The current time as a message stamp."""
    def check(self) -> str | None:
        """Ask whether ROS is still there (ROS 1: the master answers); sets and returns :attr:`lost`."""
    def lookup(self, parent: str, child: str) -> tuple[np.ndarray, float] | None:
        """The ``(4, 4)`` pose of frame ``child`` in frame ``parent`` from tf and its stamp [s], or ``None`` (not
        (yet) known, or no tf)."""
    def send_transform(self, parent: str, child: str, matrix: np.ndarray, stamp, static: bool = False) -> None:
        """Broadcast ``child``'s pose in ``parent`` on tf (a no-op where this ROS has no tf messages)."""
    def shutting_down(self) -> bool:
        """ROS itself is shutting the node down."""
    def close(self) -> None: ...


def check_qos(qos: str) -> None:
    if qos not in QOS:
        raise ValueError(f"qos {qos!r}: one of {', '.join(QOS)}")


def wait_for_node(ros: Transport, pub: Publisher, topic: str, start_on: str | None, timeout: float) -> None:
    """Until something subscribes to ``pub`` (on ``topic``) and, with ``start_on``, a ``std_msgs/String``
    arrives on that topic (``/safelang/filter_state``: the node's control loop runs); :class:`TimeoutError`
    after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    started = threading.Event()
    if start_on is not None:
        ros.subscribe(start_on, "String", lambda _: started.set(), "reliable")
    while pub.subscribers() == 0 or (start_on is not None and not started.is_set()):
        if time.monotonic() > deadline:
            raise TimeoutError(f"nothing subscribes to {topic}" + ("" if start_on is None else f" or speaks on "
                               f"{start_on}") + f" within {timeout:g} s (is the node running?)")
        time.sleep(0.02)
