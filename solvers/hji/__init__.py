"""Grid-based Hamilton-Jacobi-Isaacs reachability: the solver and value-function queries."""
from solvers.hji.solver import HJISolver, SolveResult, SolverSettings
from solvers.hji.value import ValueGrid, grid_gradient

__all__ = ["HJISolver", "SolveResult", "SolverSettings", "ValueGrid", "grid_gradient"]
