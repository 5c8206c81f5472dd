# @package _global_
# A LoCoBot's Kobuki base as the filter must expect it (docs/design.md, "Imperfect robots"); the simulator
# applies the same imperfections. Sources:
#   delay_s 0.1: one 10 Hz control period from the filter's decision to the wheels — the ROS hop to the base
#     driver, the driver's 20 Hz command cycle (kobuki_node) and the localiser's latency.
#   accel_limits [1.0, 3.0]: the Kobuki's firmware acceleration limiter and the yocs_velocity_smoother limits
#     the Kobuki/TurtleBot 2 stacks ship (0.8-1.0 m/s², 1.2-3.5 rad/s²); a Kobuki-class base reaches 1 rad/s in
#     about 0.3 s.
#   v in [0, 0.5] m/s, w_max 1 rad/s: the paper's hardware speeds (config=hardware; the Kobuki tops out at
#     0.7 m/s and 3.1 rad/s). At the simulated 1 m/s a 1 m/s² base travels 0.095 m in a period whatever it is
#     told, and the sound level (0.31 m) closes the hallway's 1.1 m passages.
#   pose_error 0.02 m, 0.03 rad: a localiser a few centimetres off (AMCL/visual SLAM indoors).
#   pose_jitter 0.02 m, 0.03 rad: how far that error moves from one 10 Hz pose to the next — half its range. A
#     localiser's error is mostly a slowly varying bias: between two updates its estimate moves with the
#     odometry, and a filter update corrects it by a centimetre or so. Fresh noise each tick (null) would make
#     test (B)'s box pay two full errors (±5.3 cm a side instead of ±3.3) and close the hallway's gap below the
#     rug (docs/design.md, "Imperfect robots"). Check it on your robot: the largest change of (localised −
#     ground truth) between consecutive poses of a bag; a localiser that jumps (relocalisation) needs null.
# The filter's sound level is derived from them (filter.level: auto, printed at start-up).
# map.resolution 0.05: the imperfections cost the filter ~5 cm a side (the successor box: both ticks' pose
#   errors; the level at rest 0.091 m instead of 0.055 m), and on a 10 cm raster the conservative rasterisation
#   (up to a cell a side) and the margin's 3.6 cm discretisation error close the hallway's 0.75 m gap between
#   the rug and the cabinet; on 5 cm cells the error is 1.4 cm, the level at rest 0.069 m (docs/design.md,
#   "Imperfect robots"). A value update costs ~8x more (4x the nodes, half the time step).
# sim.max_time 80: the simulated scenes' 40 s budget is for 1 m/s; the Kobuki drives at half that.
robot:
  v_min: 0.0
  v_max: 0.5
  w_max: 1.0
  delay_s: 0.1
  accel_limits: [1.0, 3.0]
  pose_error_m: 0.02
  heading_error_rad: 0.03
  pose_jitter_m: 0.02
  heading_jitter_rad: 0.03
map: {resolution: 0.05}
sim: {max_time: 80.0}
