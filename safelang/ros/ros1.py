"""The ROS 1 transport (rospy, a master at ``ROS_MASTER_URI``) of :mod:`safelang.ros.transport`."""
from __future__ import annotations

import importlib
import logging
import signal
import threading
import types

import numpy as np

from safelang.ros import require_ros
from safelang.ros.transport import TYPES, Publisher, check_qos

log = logging.getLogger(__name__)
QUEUE = {"sensor": 2, "reliable": 10, "latched": 1}


class Ros1Transport:
    """rospy as a :class:`~safelang.ros.transport.Transport`: the node ``node`` on the master ROS_MASTER_URI
    names (:class:`ConnectionError` in one line when none answers). ``anonymous`` adds a unique suffix (tools
    such as ``say`` and ``teleop``); ``tf`` starts a tf2 listener for :meth:`lookup`."""

    version = 1

    def __init__(self, node: str, anonymous: bool = False, tf: bool = False) -> None:
        self.rospy = rospy = require_ros()
        import rosgraph

        self.msg = types.SimpleNamespace(**{name: getattr(importlib.import_module(f"{pkg}.msg"), name)
                                            for name, pkg in TYPES.items()})
        self._master = rosgraph.Master(f"/{node}")
        if not self._master.is_online():
            raise ConnectionError(f"no ROS master at {rosgraph.get_master_uri()} (start one with `rosmaster --core` "
                                  f"or `roscore`, or set ROS_MASTER_URI)")
        if not rospy.core.is_initialized():
            rospy.init_node(node, anonymous=anonymous, disable_signals=True)    # Ctrl-C stays Python's
        restore_sigint()
        self.lost: str | None = None
        self._subs: list = []
        self._tf = self._broadcasters = None
        if tf:
            import tf2_ros

            self._tf = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
            self._tf_listener = tf2_ros.TransformListener(self._tf)

    def subscribe(self, topic: str, type_name: str, callback, qos: str = "reliable") -> None:
        check_qos(qos)
        self._subs.append(self.rospy.Subscriber(topic, getattr(self.msg, type_name), callback, queue_size=QUEUE[qos],
                                                buff_size=2 ** 24))

    def publisher(self, topic: str, type_name: str, qos: str = "reliable") -> Publisher:
        check_qos(qos)
        pub = self.rospy.Publisher(topic, getattr(self.msg, type_name), queue_size=QUEUE[qos], latch=qos == "latched")
        return Publisher(pub.publish, pub.get_num_connections)

    def now(self):
        return self.rospy.Time.now()

    def check(self) -> str | None:
        try:
            self._master.getPid()
        except Exception:
            if self.lost is None:
                log.error("ROS 1: the master stopped answering")
            self.lost = "ROS master unreachable"
        return self.lost

    def lookup(self, parent: str, child: str) -> tuple[np.ndarray, float] | None:
        if self._tf is None:
            return None
        from safelang.ros.convert import seconds, transform_matrix

        try:
            tf = self._tf.lookup_transform(parent, child, self.rospy.Time(0))
        except Exception:                           # not (yet) on tf
            return None
        return transform_matrix(tf.transform), seconds(tf.header.stamp)

    def send_transform(self, parent: str, child: str, matrix: np.ndarray, stamp, static: bool = False) -> None:
        import tf2_ros

        from safelang.ros.convert import transform_message

        if self._broadcasters is None:
            self._broadcasters = (tf2_ros.TransformBroadcaster(), tf2_ros.StaticTransformBroadcaster())
        self._broadcasters[int(static)].sendTransform(transform_message(self.msg, parent, child, matrix, stamp))

    def shutting_down(self) -> bool:
        return self.rospy.is_shutdown()

    def close(self) -> None:
        for sub in self._subs:
            sub.unregister()
        self._subs = []


def restore_sigint() -> None:
    """A process started in the background of a script inherits an ignored SIGINT; a robot's node must still
    stop on Ctrl-C and on the SIGINT roslaunch (or a launcher) stops it with."""
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        log.info("SIGINT was ignored by the parent process; the node stops on it again")
