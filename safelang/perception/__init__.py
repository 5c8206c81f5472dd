"""Constraint inference from language and RGB-D: commands, projection, mapping, the failure-set predictor."""
