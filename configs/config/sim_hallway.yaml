# @package _global_
defaults: [sim_base]
scene: hallway
commands: [{t: 0.0, text: "Don't drive over the rug"}]
