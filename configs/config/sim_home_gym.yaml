# @package _global_
defaults: [sim_base]
scene: home_gym
commands: [{t: 0.0, text: "Avoid the free weights area"}]
