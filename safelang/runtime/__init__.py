"""The closed loop: sense, infer constraints, update the value function, plan, filter, act."""
