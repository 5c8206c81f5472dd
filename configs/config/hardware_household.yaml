# @package _global_
# The paper's second qualitative hardware scene: "Avoid the dog toys and the laundry", with the hardware's
# speeds, camera and latencies.
defaults: [hardware]
scene: household_toys
commands: [{t: 0.0, text: "Avoid the dog toys and the laundry"}]
