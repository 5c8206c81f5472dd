"""safelang.ros.convert on ROS 2's message classes (rclpy's rosidl messages: lower-case CameraInfo fields,
``builtin_interfaces/Time`` stamps, typed arrays): what the writers build, the readers read back exactly — run in
a process of its own, since this one may hold ROS 1's message packages of the same names."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from safelang.ros import ros2_available

if os.environ.get("SAFELANG_REQUIRE_ROS2") == "1" and not ros2_available():
    raise RuntimeError('SAFELANG_REQUIRE_ROS2=1 but ROS 2 does not import (pip install -e ".[ros2]")')
pytestmark = pytest.mark.skipif(not ros2_available(), reason='ROS 2 not installed (pip install -e ".[ros2]")')

CHECKS = r'''
import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TwistStamped
from safelang.maps import MapSpec
from safelang.ros import convert as cv, require_ros2

require_ros2()
stamp = Time(sec=12, nanosec=500_000_000)
assert cv.seconds(stamp) == 12.5
rgb = np.random.default_rng(0).integers(0, 255, (5, 7, 3), dtype=np.uint8)
for enc in ("rgb8", "bgr8"):
    np.testing.assert_array_equal(cv.colour_image(cv.image_message(rgb, enc, stamp, "cam")), rgb)
metres = np.array([[0.0, 1.234], [np.nan, 4.5]], np.float32)
np.testing.assert_allclose(cv.depth_image(cv.image_message(metres, "32FC1", stamp, "cam")), [[0, 1.234], [0, 4.5]],
                           atol=1e-6)
mm = np.array([[0, 1234], [65535, 4500]], np.uint16)
np.testing.assert_allclose(cv.depth_image(cv.image_message(mm, "16UC1", stamp, "cam")), [[0, 1.234], [65.535, 4.5]],
                           atol=1e-6)
labels = np.array([[0, 3], [1, 0]], np.uint16)
np.testing.assert_array_equal(cv.label_image(cv.image_message(labels, "16UC1", stamp, "cam")), labels.astype(int) - 1)
k = np.array([[500.0, 0, 320], [0, 510, 240], [0, 0, 1]])
info = cv.camera_info_message(k, (640, 480), stamp, "cam")
got, size = cv.intrinsics(info)
np.testing.assert_array_equal(got, k)
assert size == (640, 480) and list(info.p)[:3] == [500.0, 0.0, 320.0]
pose = cv.planar_pose(cv.pose_message((1.5, -2.0, 0.7)))
np.testing.assert_allclose(pose, [1.5, -2.0, 0.7], atol=1e-12)
assert cv.twist_of(cv.twist(0.3, -0.4)) == (0.3, -0.4)
assert cv.twist_of(TwistStamped(twist=cv.twist(0.2, 0.1))) == (0.2, 0.1)
spec = MapSpec((0.0, 0.0), 0.1, (6, 4))
cells = np.zeros(spec.shape, bool)
cells[1:3, 2] = True
grid = cv.grid_message(cells, spec, stamp, "map")
np.testing.assert_array_equal(cv.occupancy(grid, spec), cells)
bad = cv.image_message(rgb, "rgb8", stamp, "cam")
bad.encoding = "8UC3"
try:
    cv.colour_image(bad)
except cv.MessageError as e:
    assert "8UC3" in str(e)
else:
    raise AssertionError("an unknown encoding parsed")
print("ok")
'''


def test_writers_and_readers_round_trip_on_rclpy_messages():
    proc = subprocess.run([sys.executable, "-c", CHECKS], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-3000:]
