"""ROS for safelang: the robot as an :class:`~safelang.env.Env` (:mod:`safelang.ros.env`, ``env=ros`` over ROS 1,
``env=ros2`` over ROS 2), the simulator behind the same topics (``python -m safelang.ros_sim --ros 1|2``), a
keyboard teleop for filter-only driving (:mod:`safelang.ros.teleop`) and the message conversions
(:mod:`safelang.ros.convert`). One node, two transports: everything but subscribing, publishing, the clock and
shutdown is written once; :mod:`safelang.ros.ros1` (rospy) and :mod:`safelang.ros.ros2` (rclpy) are the adapters.

ROS 1 is not a pip dependency: :func:`require_ros` finds Debian's packages (``python3-rospy`` & co. under
``/usr/lib/python3/dist-packages``) or a ROS install under ``/opt/ros/*``, appending them to ``sys.path`` —
after the project's own packages, so ROS's copies of numpy or yaml never shadow the environment's. ROS 2 comes
from PyPI (``pip install -e ".[ros2]"``: rclpy of Jazzy and the message packages) or a sourced ROS 2 install.

ROS 1's and ROS 2's message packages share their names (``std_msgs``, ``geometry_msgs``, …) but not their
classes, so one process speaks one ROS version: :func:`require_ros` loads ROS 1's message packages ahead of
ROS 2's wheels, and each refuses, in one line, a process that already imported the other's.
"""
from __future__ import annotations

import glob
import importlib
import importlib.machinery
import importlib.util
import os
import sys

ROS_PATHS = ("/usr/lib/python3/dist-packages", *sorted(glob.glob("/opt/ros/*/lib/python3*/*-packages")))
APT_PACKAGES = ("python3-rospy", "python3-rosmaster", "python3-sensor-msgs", "python3-geometry-msgs",
                "python3-nav-msgs", "python3-std-msgs", "python3-tf2-ros")
INSTALL_HINT = "apt-get install " + " ".join(APT_PACKAGES)
ROS2_INSTALL_HINT = 'pip install -e ".[ros2]"'
SHARED_MESSAGE_PACKAGES = ("std_msgs", "geometry_msgs", "sensor_msgs", "nav_msgs", "rosgraph_msgs")
"""Message packages both ROS versions ship under the same name."""

VERSIONS = (1, 2)


class RosUnavailableError(ImportError):
    """The ROS client library asked for is not installed where safelang looks (its reason in one line)."""


def require_ros():
    """Import and return ``rospy`` (with the message packages safelang uses importable), appending
    :data:`ROS_PATHS` to ``sys.path`` if needed; :class:`RosUnavailableError` (one line, what to install) if not."""
    _refuse_other(1)
    try:
        return _import_ros1()
    except ImportError:
        pass
    for path in ROS_PATHS:
        if path not in sys.path:
            sys.path.append(path)               # appended: never ahead of the project's own packages
    importlib.invalidate_caches()
    try:
        return _import_ros1()
    except ImportError as e:
        raise RosUnavailableError(f"env=ros needs ROS 1's Python client ({e.name or e} is missing): "
                                  f"{INSTALL_HINT}, or source a ROS install under /opt/ros") from None


def require_ros2():
    """Import and return ``rclpy`` with the message packages safelang uses; :class:`RosUnavailableError` (one
    line: the install command) if they are missing."""
    _refuse_other(2)
    try:
        import geometry_msgs.msg  # noqa: F401
        import nav_msgs.msg  # noqa: F401
        import rclpy
        import sensor_msgs.msg  # noqa: F401
        import std_msgs.msg  # noqa: F401
    except ImportError as e:
        raise RosUnavailableError(f"env=ros2 needs ROS 2's rclpy and message packages ({e.name or e} is missing): "
                                  f"{ROS2_INSTALL_HINT}, or source a ROS 2 install") from None
    return rclpy


def require(version: int):
    """:func:`require_ros` (``1``) or :func:`require_ros2` (``2``)."""
    if version not in VERSIONS:
        raise ValueError(f"ROS version {version!r}: 1 or 2")
    return require_ros() if version == 1 else require_ros2()


def _import_ros1():
    for name in SHARED_MESSAGE_PACKAGES:        # ROS 1's, not ROS 2's wheels of the same name
        if name not in sys.modules:
            spec = importlib.machinery.PathFinder.find_spec(name, list(ROS_PATHS))
            if spec is not None:
                module = importlib.util.module_from_spec(spec)
                sys.modules[name] = module
                try:
                    spec.loader.exec_module(module)
                except BaseException:
                    del sys.modules[name]
                    raise
    import geometry_msgs.msg  # noqa: F401
    import nav_msgs.msg  # noqa: F401
    import rospy
    import sensor_msgs.msg  # noqa: F401
    import std_msgs.msg  # noqa: F401
    import tf2_ros  # noqa: F401

    return rospy


def _refuse_other(version: int) -> None:
    """One process, one ROS version (module docstring)."""
    other = "rclpy" if version == 1 else "rospy"
    if other in sys.modules:
        raise RosUnavailableError(f"this process already uses ROS {3 - version} ({other}); ROS {version} runs in a "
                                  f"process of its own (their message packages share names)")
    module = sys.modules.get("std_msgs")
    if module is not None:
        origin = os.path.realpath(getattr(module, "__file__", "") or "")
        ros1 = any(origin.startswith(os.path.realpath(p) + os.sep) for p in ROS_PATHS)
        if ros1 != (version == 1):
            raise RosUnavailableError(f"this process already imported ROS {3 - version}'s message packages "
                                      f"({origin}); ROS {version} runs in a process of its own")


def ros_available() -> bool:
    """Whether ROS 1's rospy can be found (without importing it: a test process may speak ROS 2)."""
    return any(importlib.machinery.PathFinder.find_spec("rospy", [p]) is not None for p in ROS_PATHS) or \
        ("rospy" in sys.modules)


def ros2_available() -> bool:
    """Whether rclpy and the message packages can be found (without importing them)."""
    if importlib.util.find_spec("rclpy") is None:
        return False
    paths = [p for p in sys.path if p not in ROS_PATHS]         # ROS 1's packages of the same names do not count
    return all(importlib.machinery.PathFinder.find_spec(name, paths) is not None
               for name in ("std_msgs", "geometry_msgs", "sensor_msgs", "nav_msgs"))
