# a robot over ROS 1 (safelang/ros/env.py), on the wall clock: `python -m safelang.run config=hardware env=ros
# detector=owlv2 env.topics.map=/map` (env=ros2: the same node over ROS 2). The master is the one ROS_MASTER_URI names. Value and detector updates run beside the
# control loop (latency.clock is realtime whatever the config says); the robot is sent the stop whenever the
# data is stale or broken (faults).
name: ros
node: safelang               # the node's name
topics:                      # the defaults are the paper's code's names
  rgb: /rgb/image            # sensor_msgs/Image, rgb8 | bgr8
  depth: /depth/image        # sensor_msgs/Image aligned to rgb, 16UC1 (mm) | 32FC1 (m)
  camera_info: /rgb/camera_info
  segmentation: null         # sensor_msgs/Image 16UC1 (object index + 1): only a simulator has it (detector=semantic)
  pose: /odom                # nav_msgs/Odometry | geometry_msgs/PoseWithCovarianceStamped (pose_source)
  map: null                  # nav_msgs/OccupancyGrid, e.g. /map (RTAB-Map, map_server), read at start-up; unknown is failure
  language: /language_constraint   # std_msgs/String: each message one command, given when it arrives
  goal: /goal                # geometry_msgs/PoseStamped (not with planner=external)
  nominal_in: /cmd_vel_nav   # planner=external: the nominal from the robot's planner or a joystick (nominal_type)
  cmd_vel: /cmd_vel          # geometry_msgs/Twist, published at the control rate (1 / sim.dt)
  nominal: /safelang/nominal_cmd_vel       # geometry_msgs/Twist: the planner's action before the filter
  failure_set: /safelang/failure_set       # nav_msgs/OccupancyGrid: the inferred F̂
  value_slice: /safelang/value_slice       # nav_msgs/OccupancyGrid: the value's unsafe set at the robot's heading
  filter_state: /safelang/filter_state     # std_msgs/String, JSON: active, value, value_staleness_s, fault
nominal_type: Twist          # planner=external: geometry_msgs/Twist | TwistStamped (Nav2 with enable_stamped_cmd_vel)
pose_source: odometry        # odometry | pose_with_covariance | tf (frames.map -> frames.base; ROS 1 only)
frames: {map: map, base: base_link, camera: null}    # camera null: the colour image's frame_id
base_from_camera: null       # 4x4 camera optical frame in the base frame; null: from tf (frames.base -> camera; ROS 1)
map_region: {origin: null, size: null}   # [x, y] and [w, h] m of the solved map; size null: the OccupancyGrid's extent
goal: null                   # [x, y] m; null: wait for the goal topic
faults:
  max_pose_age: 0.5          # s without a pose: stop
  max_pose_jump: 0.3         # m between consecutive poses (a relocalisation): stop until it is steady for max_pose_age
  max_heading_jump: 0.5      # rad, likewise
  max_image_age: 1.0         # s without colour or depth (when the method perceives): stop
  command_timeout: 0.25      # s without an action from the loop (start-up, a stall): the watchdog sends the stop
  startup_timeout: 30.0      # s to wait for pose, camera info, map and goal
  master_check_period: 0.5   # s between checks that the master answers
maps_period: 1.0             # s between publications of the failure set and the value slice
ground_truth: false          # true: the robot is in the configured `scene` (a simulator behind ROS): F* and abides from it
