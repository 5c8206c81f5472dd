"""env=ros2 over ROS 2 (rclpy, a DDS domain of its own, discovery on loopback): the shared cases of
tests/ros_cases.py (end to end, the fault drill ending with Ctrl-C, filter-only) and the keyboard teleop. Skipped
where ROS 2 is not installed, except under ``SAFELANG_REQUIRE_ROS2=1`` (CI), where that fails."""
import pytest

from tests import ros_cases as cases

pytestmark = cases.require(2)


@pytest.fixture
def world(tmp_path):
    with cases.ros_world(2, tmp_path) as w:
        yield w


def test_the_node_drives_the_robot_behind_ros2_to_the_goal_around_a_spoken_constraint(world, tmp_path):
    cases.case_the_node_drives_the_robot_behind_ros_to_the_goal_around_a_spoken_constraint(world, tmp_path)


def test_bad_or_stale_data_stops_the_robot_until_it_is_fresh_again_and_ctrl_c_leaves_a_stop(world, tmp_path):
    cases.case_bad_or_stale_data_stops_the_robot_until_it_is_fresh_again(world, tmp_path)


def test_filter_only_keeps_a_nominal_at_the_tape_out_of_it_and_passes_one_that_points_away(world, tmp_path):
    cases.case_filter_only_keeps_a_nominal_at_the_tape_out_of_it_and_passes_one_that_points_away(world, tmp_path)


def test_keyboard_teleop_drives_and_stops_the_robot(world, tmp_path):
    cases.case_keyboard_teleop_drives_and_stops_the_robot(world, tmp_path)
