"""env=ros over ROS 1 against a master of its own: the shared cases of tests/ros_cases.py (end to end, the fault
drill ending with a dying master, filter-only) and Ctrl-C. Skipped where ROS 1 is not installed, except under
``SAFELANG_REQUIRE_ROS=1`` (CI), where that fails."""
import pytest

from tests import ros_cases as cases

pytestmark = cases.require(1)


@pytest.fixture
def world(tmp_path):
    with cases.ros_world(1, tmp_path) as w:
        yield w


def test_the_node_drives_the_robot_behind_ros_to_the_goal_around_a_spoken_constraint(world, tmp_path):
    cases.case_the_node_drives_the_robot_behind_ros_to_the_goal_around_a_spoken_constraint(world, tmp_path)


def test_bad_or_stale_data_stops_the_robot_until_it_is_fresh_again_and_a_dead_master_ends_the_run(world, tmp_path):
    cases.case_bad_or_stale_data_stops_the_robot_until_it_is_fresh_again(world, tmp_path)


def test_ctrl_c_leaves_a_stop_and_the_results(world, tmp_path):
    cases.case_ctrl_c_leaves_a_stop_and_the_results(world, tmp_path)


def test_filter_only_keeps_a_nominal_at_the_tape_out_of_it_and_passes_one_that_points_away(world, tmp_path):
    cases.case_filter_only_keeps_a_nominal_at_the_tape_out_of_it_and_passes_one_that_points_away(world, tmp_path)
