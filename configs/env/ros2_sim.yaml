# the node over ROS 2 against the simulator behind ROS 2 (`python -m safelang.ros_sim --ros 2 config=NAME` in
# another shell): env=ros2 plus the simulator's segmentation, ground truth and camera mount (from the robot
# description: ROS 2's wheels have no tf)
defaults: [ros_sim, _self_]
name: ros2
