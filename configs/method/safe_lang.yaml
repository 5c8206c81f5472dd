# the paper's methods: what the failure set, the planner and the safety filter know
name: safe_lang
language: true           # the failure set includes language constraints (a detector runs)
filtered: true           # a safety filter shields the planner
planner_map: inferred     # what the planner avoids: inferred (the failure set, with language) | slam (mapped obstacles)
