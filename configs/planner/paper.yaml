# The paper's nominal planner (its code's MPPI): the summed Euclidean distance to the goal and a collision
# penalty inside the planner's map — no cost-to-go around obstacles, no knowledge of the safety filter's tube.
# planner=paper reproduces the paper's Plan-Lang / Safe-Lang; planner=mppi is ours.
name: paper
num_samples: 1024
horizon: 30
noise_sigma: [0.5, 0.8]     # std of (v, omega) samples
noise_mu: null
temperature: 1.0
control_cost: 0.015
smoothing: null
avoid_value_unsafe: false   # the paper's planner does not read the value function
heading_cells: 0            # nor plan over headings
obstacle_radius: 0.0        # m: the paper's collision term penalises the robot's position entering the obstacle zone
                            # (its text: "a high penalty for entering the obstacle zone and zero otherwise"); ours
                            # (null) keeps the robot's centre a radius from it. The filter and the judge use the disc
cost:
  goal: {weight: 1.0}           # the paper's cost: Euclidean distance to the goal, summed over the rollout
  collision: {weight: 1.0e4}    # high penalty inside mapped obstacles (the robot's centre: obstacle_radius)
