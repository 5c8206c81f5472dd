# @package _global_
# The experiment's own base (its robot.* keys): the ideal robot in the simulated configs, the Kobuki on
# config=hardware.
