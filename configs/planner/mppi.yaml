# Nominal planner: keyword arguments of solvers.mppi.MPPI and the cost terms of solvers.costs.build_cost.
name: mppi                  # ours: cost-to-go around F̂, tube-aware (planner=paper: the paper's Euclidean-goal MPPI)
num_samples: 1024
horizon: 30
noise_sigma: [0.5, 0.8]     # std of (v, omega) samples
noise_mu: null              # e.g. [0.3, 0.0]: a forward bias explores faster but drifts at the goal
temperature: 1.0
control_cost: 0.015         # gamma of the u^T Sigma^-1 eps term (Nav2's default)
smoothing: null             # odd Savitzky-Golay window, e.g. 5
heading_cells: 12           # headings of the cost-to-go over (x, y, θ) through the states the published value certifies
                            # (value-aware planners; solved with each value, off the loop's thread): a rollout
                            # that ends facing into a passage the robot cannot turn round in costs the way out. 0: 2D only
stall_s: 6.0                # s without progress to where the robot is heading (for the goal: and no certified (x, y, θ)
                            # path to it from where the robot is) before it waits at the nearest place with room to
                            # hold, the goal counted unreachable until F̂ shrinks; null: never
obstacle_radius: null       # m the planner keeps the robot's centre from its map's obstacles; null: the robot's radius
avoid_value_unsafe: true    # filtered methods whose planner knows the filter's failure set also plan around the cells
                            # the published value rules out in most headings (V <= filter.level), rebuilt with each
                            # value, and their `value` cost term reads it: no aiming for gaps the tube closes
cost:
  cost_to_go: {weight: 1.0}     # path length to the goal around F̂ (goal: the paper's Euclidean distance)
  collision: {weight: 1.0e4}    # high penalty inside mapped obstacles (inflated by the robot radius)
  value: {weight: 1.0e4}        # per metre a rollout state's published value is below filter.level (filtered
                                # methods with avoid_value_unsafe; zero for the others): approach gaps aligned. A
                                # real base's reads the value at its worst over what its pose error and delay add
                                # to the filter's successor box: no planning where the filter will not move it
