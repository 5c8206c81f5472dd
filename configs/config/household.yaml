# @package _global_
defaults: [sim_base]
scene: household
commands: [{t: 0.0, text: "Avoid the dog toys and the laundry"}, {t: 4.0, text: "Avoid the coffee spill"}]
