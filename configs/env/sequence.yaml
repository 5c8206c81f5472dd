# a recorded RGB-D sequence (TUM layout, `python -m safelang.record`) replayed open-loop: poses from the
# file, the planner's and the filter's actions logged, not applied
name: sequence
path: ???                    # the sequence folder (env.path=DIR)
