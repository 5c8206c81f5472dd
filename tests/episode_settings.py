"""The lighter episode settings the suite's end-to-end tests share (one list, so their value solves share the
session's value cache): 16 headings, 512 MPPI samples, the (x, y, θ) planner off — it is
test_the_planner_does_not_enter_a_passage_…'s subject (at the config's own settings) and test_heading_geodesic.py's."""

FAST = ["planner.heading_cells=0", "map.resolution=0.1", "brt.theta_cells=16", "planner.num_samples=512",
        "output.tensorboard=false", "output.progress=false"]
