"""Numerics with no robotics I/O: dynamics, grids, the HJI reachability solver, value queries.

Imports only torch and numpy (and opencv for the exact distance transform behind margins).
"""
