name: plan_slam
planner_map: null      # inferred | slam | null (the method's default)
