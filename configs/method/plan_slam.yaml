# the paper's methods: what the failure set, the planner and the safety filter know
name: plan_slam
language: false           # the failure set includes language constraints (a detector runs)
filtered: false           # a safety filter shields the planner
planner_map: slam     # what the planner avoids: inferred (the failure set, with language) | slam (mapped obstacles)
