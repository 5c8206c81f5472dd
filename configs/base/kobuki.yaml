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
# The filter's sound level is derived from them (filter.level: auto, printed at start-up).
robot:
  v_min: 0.0
  v_max: 0.5
  w_max: 1.0
  delay_s: 0.1
  accel_limits: [1.0, 3.0]
  pose_error_m: 0.02
  heading_error_rad: 0.03
