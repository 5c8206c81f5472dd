# Filter-only mode: the nominal action comes from a topic (env.topics.nominal_in, default /cmd_vel_nav) — the
# robot's own planner (Nav2) or a person's joystick (python -m safelang.ros.teleop) — and the filtered action goes
# to cmd_vel. No goal. Needs env=ros | ros2 | ros_sim | ros2_sim. The MPPI keys below are unused.
defaults: [mppi, _self_]
name: external
max_age_s: 0.5              # s: a nominal older than this is a stop (as base firmware does)
