# a robot over ROS 2 (rclpy: `pip install -e ".[ros2]"`), on the wall clock: the node of env=ros with the same
# topics, keys, outputs, faults and watchdog (safelang/ros/env.py; the transport is safelang/ros/ros2.py).
# `python -m safelang.run config=hardware env=ros2 detector=owlv2 env.topics.map=/map env.base_from_camera=[[...]]`.
# QoS: sensor data for images, camera info and the pose; reliable for cmd_vel and commands; transient local for
# /map, /goal and the published maps. The wheels carry no tf2: the camera mount is env.base_from_camera and the
# pose a topic (pose_source odometry | pose_with_covariance). Discovery stays on this machine unless
# ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise.
defaults: [ros, _self_]
name: ros2
