"""ROS 1 messages ↔ arrays (safelang.ros.convert), on the real message classes (ROS 2's: test_ros2_convert.py): encodings, row padding, depth
units and no-data, malformed messages refused with their reason, an OccupancyGrid resampled conservatively
(checked against a brute-force cover), and the written messages read back."""
import math

import numpy as np
import pytest

from safelang.maps import MapSpec
from safelang.ros import ros_available

pytestmark = pytest.mark.skipif(not ros_available(), reason="ROS 1 not installed (apt-get install python3-rospy ...)")


@pytest.fixture(scope="module")
def ros():
    from safelang.ros import convert, require_ros

    rospy = require_ros()

    return rospy, convert


def test_images_decode_in_every_supported_encoding(ros):
    rospy, cv = ros
    from sensor_msgs.msg import Image

    rgb = np.random.default_rng(0).integers(0, 255, (5, 7, 3), dtype=np.uint8)
    for enc in ("rgb8", "bgr8"):
        np.testing.assert_array_equal(cv.colour_image(cv.image_message(rgb, enc, rospy.Time(1), "cam")), rgb)
    padded = Image(height=5, width=7, encoding="rgb8", step=7 * 3 + 4,
                   data=np.pad(rgb.reshape(5, 21), ((0, 0), (0, 4))).tobytes())          # rows padded to 25 bytes
    np.testing.assert_array_equal(cv.colour_image(padded), rgb)
    metres = np.array([[0.0, 1.234], [np.nan, 4.5]], np.float32)
    np.testing.assert_allclose(cv.depth_image(cv.image_message(metres, "32FC1", rospy.Time(1), "cam")),
                               [[0.0, 1.234], [0.0, 4.5]], atol=1e-6)                  # NaN: no measurement
    mm = np.array([[0, 1234], [65535, 4500]], np.uint16)
    np.testing.assert_allclose(cv.depth_image(cv.image_message(mm, "16UC1", rospy.Time(1), "cam")),
                               [[0.0, 1.234], [65.535, 4.5]], atol=1e-6)
    big = Image(height=1, width=2, encoding="16UC1", is_bigendian=1, step=4, data=np.array([1234, 10], ">u2").tobytes())
    np.testing.assert_allclose(cv.depth_image(big), [[1.234, 0.010]], atol=1e-6)
    labels = np.array([[0, 3], [1, 0]], np.uint16)
    np.testing.assert_array_equal(cv.label_image(cv.image_message(labels, "16UC1", rospy.Time(1), "cam")),
                                  labels.astype(int) - 1)


def test_malformed_messages_are_refused_with_their_reason(ros):
    rospy, cv = ros
    from geometry_msgs.msg import Pose, Quaternion
    from sensor_msgs.msg import CameraInfo, Image

    with pytest.raises(cv.MessageError, match="encoding 'mono8'"):
        cv.colour_image(Image(height=2, width=2, encoding="mono8", step=2, data=bytes(4)))
    with pytest.raises(cv.MessageError, match="needs step"):
        cv.depth_image(Image(height=2, width=2, encoding="32FC1", step=8, data=bytes(12)))        # 16 bytes needed
    with pytest.raises(cv.MessageError, match="expected 16UC1"):
        cv.depth_image(Image(height=1, width=1, encoding="8UC3", step=3, data=bytes(3)))
    with pytest.raises(cv.MessageError, match="not finite"):
        cv.planar_pose(Pose(orientation=Quaternion(0, 0, 0, 1), position=cv.pose_message((math.nan, 0, 0)).position))
    with pytest.raises(cv.MessageError, match="unit quaternion"):
        cv.planar_pose(Pose(orientation=Quaternion(0, 0, 0, 0)))
    with pytest.raises(cv.MessageError, match="fx, fy > 0"):
        cv.intrinsics(CameraInfo(K=[0.0] * 9))
    for th in np.linspace(-3.1, 3.1, 13):
        assert cv.planar_pose(cv.pose_message((1.0, -2.0, th)))[2] == pytest.approx(th)


def _brute_cover(grid: np.ndarray, src: MapSpec, spec: MapSpec) -> np.ndarray:
    """Failure where any of many sample points of a spec cell lies in a blocked or unknown source cell, or
    outside the source."""
    out = np.zeros(spec.shape, bool)
    s = np.linspace(0.001, 0.999, 9)
    for i in range(spec.shape[0]):
        for j in range(spec.shape[1]):
            xs = spec.origin[0] + (i + s) * spec.resolution
            ys = spec.origin[1] + (j + s) * spec.resolution
            ii = np.floor((xs - src.origin[0]) / src.resolution).astype(int)
            jj = np.floor((ys - src.origin[1]) / src.resolution).astype(int)
            for a in ii:
                for b in jj:
                    inside = 0 <= a < src.shape[0] and 0 <= b < src.shape[1]
                    out[i, j] |= not inside or grid[a, b] < 0 or grid[a, b] >= 50
    return out


def test_an_occupancy_grid_is_resampled_conservatively_and_unknown_is_failure(ros):
    rospy, cv = ros
    rng = np.random.default_rng(1)
    src = MapSpec((-0.3, 0.2), 0.05, (47, 33))
    grid = rng.choice([0, 0, 0, 0, 10, 65, 100, -1], size=src.shape).astype(np.int8)
    msg = cv.grid_message(grid, src, rospy.Time(0), "map")
    for spec in (MapSpec((-0.5, 0.0), 0.1, (30, 20)), MapSpec((-0.3, 0.2), 0.05, (47, 33)), MapSpec((0.0, 0.5), 0.2, (6, 5))):
        np.testing.assert_array_equal(cv.occupancy(msg, spec), _brute_cover(grid, src, spec))
    free = cv.grid_message(np.zeros((20, 10), bool), MapSpec((0.0, 0.0), 0.1, (20, 10)), rospy.Time(0), "map")
    assert not cv.occupancy(free, MapSpec((0.0, 0.0), 0.1, (20, 10))).any()
    assert cv.occupancy(free, MapSpec((0.0, 0.0), 0.1, (21, 10)))[20].all()                # beyond it: unknown
