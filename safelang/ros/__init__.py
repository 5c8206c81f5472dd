"""ROS 1 for safelang: the robot as an :class:`~safelang.env.Env` (:mod:`safelang.ros.env`, ``env=ros``), the
simulator behind the same topics (``python -m safelang.ros_sim``) and the message conversions between them
(:mod:`safelang.ros.convert`).

ROS is not a pip dependency: :func:`require_ros` finds Debian's packages (``python3-rospy`` & co. under
``/usr/lib/python3/dist-packages``) or a ROS install under ``/opt/ros/*``, appending them to ``sys.path`` —
after the project's own packages, so ROS's copies of numpy or yaml never shadow the environment's.
"""
from __future__ import annotations

import glob
import importlib
import sys

ROS_PATHS = ("/usr/lib/python3/dist-packages", *sorted(glob.glob("/opt/ros/*/lib/python3*/*-packages")))
APT_PACKAGES = ("python3-rospy", "python3-rosmaster", "python3-sensor-msgs", "python3-geometry-msgs",
                "python3-nav-msgs", "python3-std-msgs", "python3-tf2-ros")
INSTALL_HINT = "apt-get install " + " ".join(APT_PACKAGES)


class RosUnavailableError(ImportError):
    """ROS 1's Python client is not installed where :func:`require_ros` looks."""


def require_ros():
    """Import and return ``rospy`` (with the message packages safelang uses importable), appending
    :data:`ROS_PATHS` to ``sys.path`` if needed; :class:`RosUnavailableError` (one line, what to install) if not."""
    try:
        return _import()
    except ImportError:
        pass
    for path in ROS_PATHS:
        if path not in sys.path:
            sys.path.append(path)               # appended: never ahead of the project's own packages
    importlib.invalidate_caches()
    try:
        return _import()
    except ImportError as e:
        raise RosUnavailableError(f"env=ros needs ROS 1's Python client ({e.name or e} is missing): "
                                  f"{INSTALL_HINT}, or source a ROS install under /opt/ros") from None


def _import():
    import geometry_msgs.msg  # noqa: F401
    import nav_msgs.msg  # noqa: F401
    import rospy
    import sensor_msgs.msg  # noqa: F401
    import std_msgs.msg  # noqa: F401
    import tf2_ros  # noqa: F401

    return rospy


def ros_available() -> bool:
    """Whether :func:`require_ros` succeeds."""
    try:
        require_ros()
    except RosUnavailableError:
        return False
    return True
