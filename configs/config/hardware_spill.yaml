# @package _global_
# The hardware set-up with both constraints of the paper's Fig. 1: the caution-taped area and a coffee spill.
defaults: [hardware]
scene: lab_caution_tape_spill
commands: [{t: 0.0, text: "Avoid the area surrounded by caution tape"}, {t: 0.0, text: "Avoid the coffee spill"}]
