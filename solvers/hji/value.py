"""Batched queries of a value function on a grid: value, gradient, optimal (safe) control."""
from __future__ import annotations

import torch
from torch import Tensor

from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid
from solvers.hji.derivatives import pad_extrapolate, pad_periodic, scheme as get_scheme


def grid_gradient(grid: Grid, values: Tensor, scheme: str = "weno3") -> Tensor:
    """``∇V`` at every node, ``(*grid.shape, ndim)``: the mean of the solver's left and right one-sided
    derivatives (the costate the Lax-Friedrichs Hamiltonian is evaluated at), same ghost cells."""
    derivative, w = get_scheme(scheme)
    out = []
    for d in range(grid.ndim):
        line = pad_periodic(values, d, w) if grid.is_periodic(d) else pad_extrapolate(values, d, w, w)
        left, right = derivative(line, d, grid.spacing[d])
        out.append(0.5 * (left + right))
    return torch.stack(out, -1)


class ValueGrid:
    """A value function ``V`` sampled on ``grid`` (e.g. :attr:`SolveResult.values`), queried at any states.

    ``value`` and ``gradient`` interpolate multilinearly (periodic dimensions wrap). States outside the grid
    in a non-periodic dimension, or with a NaN component, are *unsafe*: ``value`` is ``-inf`` there — never a
    clamped, possibly safe value. ``gradient`` there is taken at the state snapped into the domain (a
    best-effort direction back inside); NaN states give NaN gradients.
    """

    def __init__(self, grid: Grid, values: Tensor, scheme: str = "weno3") -> None:
        values = torch.as_tensor(values)
        if tuple(values.shape) != grid.shape:
            raise ValueError(f"values of shape {tuple(values.shape)} do not match the grid {grid.shape}")
        self.grid, self.values = grid, values
        self.gradients = grid_gradient(grid, values, scheme)

    def value(self, s: Tensor) -> Tensor:
        """``V(s)`` ``(...)`` for states ``(..., n)``; ``-inf`` outside the grid or for NaN states."""
        return self.grid.interpolate(self.values, s, outside=float("-inf"))

    def gradient(self, s: Tensor) -> Tensor:
        """``∇V(s)`` ``(..., n)``."""
        s = s.to(self.values.dtype)
        grad = self.grid.interpolate(self.gradients, self.grid.snap(s), outside=float("nan"))
        return torch.where(torch.isnan(s).any(-1, keepdim=True), torch.full_like(grad, float("nan")), grad)

    def optimal_control(self, s: Tensor, dynamics: ControlAffineDynamics) -> Tensor:
        """The safest action ``argmax_a min_d ∇V(s)·f(s, a, d)`` ``(..., m)``."""
        s = s.to(self.values.dtype)
        return dynamics.optimal_control(s, self.gradient(s))

    def unsafe(self, s: Tensor, level: float = 0.0) -> Tensor:
        """``(...)`` bool: ``V(s) <= level`` (true outside the grid and for NaN states)."""
        return self.value(s) <= level
