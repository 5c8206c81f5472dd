"""The one place that picks a ROS version's transport (:mod:`safelang.ros.transport`)."""
from __future__ import annotations

from safelang.ros.transport import Transport


def connect(version: int, node: str, **options) -> Transport:
    """A connected transport named ``node`` over ROS ``version`` (1: :class:`~safelang.ros.ros1.Ros1Transport`,
    2: :class:`~safelang.ros.ros2.Ros2Transport`); ``options`` go to its constructor (``anonymous``, ``tf``)."""
    if version == 1:
        from safelang.ros.ros1 import Ros1Transport

        return Ros1Transport(node, **options)
    if version == 2:
        from safelang.ros.ros2 import Ros2Transport

        return Ros2Transport(node, **options)
    raise ValueError(f"ROS version {version!r}: 1 or 2")
