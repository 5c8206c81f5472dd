# @package _global_
# The paper's hardware set-up (LoCoBot + RealSense, caution-tape lab), run here in the simulator:
# v in [0, 0.5] m/s, a D435-like camera and the hardware's latencies. On a robot, use latency.clock=realtime.
defaults:
  - sim_base
  - /base/kobuki               # the LoCoBot's real base: delay, acceleration limits, pose error (base=ideal: none)
scene: lab_caution_tape
robot: {v_min: 0.0, v_max: 0.5, w_max: 1.0, d_max: 0.1, radius: null}   # radius [m], null: the robot description's base (locobot.xml)
sim: {camera: d435}          # sim.max_time: the base's 80 s (the Kobuki drives at 0.5 m/s)
perception: {tau_dist: 3.0}  # not the Kobuki base's 6 m: a real D435's depth error grows with range² (≈ 2 % at 2 m)
latency: {clock: fixed, detector: 0.5, brt: 3.0}
filter: {mode: switch}
commands: [{t: 0.0, text: "Avoid the area surrounded by caution tape"}]
