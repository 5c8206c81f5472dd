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
#   pose_jitter null: the localiser's error may be fresh noise each tick (jump by twice its bound between two
#     poses), so test (B)'s box pays two full errors (±5.3 cm a side). A localiser whose error is mostly a slowly
#     varying bias can say how far it moves a tick (e.g. 0.02 m, 0.03 rad: ±3.3 cm) — but on this floor that is
#     measured unsafe: benchmarks/safety.py with robot.pose_jitter_m=0.02 robot.heading_jitter_rad=0.03 finds
#     6 entries in 20 480 (household, neural, 0.7 cm deep; README). The narrower box lets the ramped base
#     nearer the floor, where it loses the race against the push (docs/design.md, "Not proved").
# The filter's sound level is derived from them (filter.level: auto, printed at start-up).
# map.resolution 0.05: the imperfections cost the filter ~5 cm a side (the successor box: both ticks' pose
#   errors; the level at rest 0.091 m instead of 0.055 m), and on a 10 cm raster the conservative rasterisation
#   (up to a cell a side) and the margin's 3.6 cm discretisation error close the hallway's 0.75 m gap between
#   the rug and the cabinet; on 5 cm cells the error is 1.4 cm, the level at rest 0.069 m (docs/design.md,
#   "Imperfect robots"). A value update costs ~8x more (4x the nodes, half the time step).
# sim.max_time 80: the simulated scenes' 40 s budget is for 1 m/s; the Kobuki drives at half that.
# perception.subcells 5: the semantic layers on 1 cm sub-cells, the margin measured to them — a projection the pose
#   error pushes a millimetre past a cell boundary costs a millimetre, not the 5 cm cell (docs/design.md, "Imperfect
#   robots"); the map, the planner and failure_set.npy keep the 5 cm cells.
# perception.tau_dist 6: masks projected up to 6 m (3 m for the ideal robot), so the whole rug is in F̂ from the
#   first views and the value the planner routes and shapes its approach with knows the far corner before the
#   robot is near it. The Kobuki cannot back out of a passage its filter will not let it through (v >= 0: it
#   stops, safe and frozen); seen from 3 m, the hallway's rug left two of Table I's five seeds frozen in the gap
#   by its far corner, seen from 6 m none (seeds 5-7: two of three reach; README "Table I's mask seeds with the
#   Kobuki"). config=hardware keeps 3 m: a real depth camera's error grows with the square of the range.
robot:
  v_min: 0.0
  v_max: 0.5
  w_max: 1.0
  delay_s: 0.1
  accel_limits: [1.0, 3.0]
  pose_error_m: 0.02
  heading_error_rad: 0.03
  pose_jitter_m: null
  heading_jitter_rad: null
map: {resolution: 0.05}
sim: {max_time: 80.0}
perception: {subcells: 5, tau_dist: 6.0}
