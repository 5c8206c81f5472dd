# @package _global_
# The ideal robot: exact pose, every command acting the instant it is issued, at once at its velocity
# (the experiment's speeds stay).
robot: {delay_s: 0.0, accel_limits: null, pose_error_m: 0.0, heading_error_rad: 0.0, pose_jitter_m: null,
        heading_jitter_rad: null}
map: {resolution: 0.1}         # the simulation's 10 cm raster (base=kobuki: 5 cm)
