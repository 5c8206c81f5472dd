name: plan_lang
planner_map: null      # inferred | slam | null (the method's default)
