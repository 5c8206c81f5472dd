# @package _global_
# The paper's language-timing study (Fig. 4): "Avoid the floor mat and weights" given at t = command_t
# (6, 9 or 12 s) with a 3 s value-update latency, in the long home gym (safelang/sim/scenes/home_gym_long.yaml).
defaults: [sim_base]
scene: home_gym_long
sim: {max_time: 60.0}
latency: {brt: 3.0}
command_t: 6.0
commands: [{t: "${command_t}", text: "Avoid the floor mat and weights"}]
