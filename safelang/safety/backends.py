"""Value backends: one protocol for the grid HJI solver (and, later, a neural value function).

``update(margin, changed_region) -> UpdateReport`` recomputes the value function for a new failure margin;
``value``, ``gradient``, ``safe_control`` query the latest *valid* one. A failed update (an exception, or
values with NaN) is reported and the previous value function stays in force — safety fails closed.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import Tensor

from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid
from solvers.hji import HJISolver, SolveResult, ValueGrid

log = logging.getLogger(__name__)


@dataclass
class UpdateReport:
    """One value update: ``ok`` (published), wall ``seconds``, solver ``iterations``, the ``strategy``
    (cold / warm / local / unchanged) and an ``error`` message when it failed."""

    ok: bool
    seconds: float
    iterations: int = 0
    strategy: str = ""
    error: str = ""


class ValueBackend(Protocol):
    def update(self, margin: Tensor, changed_region=None) -> UpdateReport: ...
    def value(self, s: Tensor) -> Tensor: ...
    def gradient(self, s: Tensor) -> Tensor: ...
    def safe_control(self, s: Tensor) -> Tensor: ...
    @property
    def ready(self) -> bool: ...


class GridBackend:
    """The grid HJI solver behind :class:`ValueBackend`: warm starts and local updates between calls.

    Args:
        dynamics: the reachability model (with the disturbance bound).
        grid: the solver grid (one node per map cell, see :meth:`safelang.maps.MapSpec.solver_grid`).
        settings: :class:`~solvers.hji.HJISolver` keyword arguments.
    """

    def __init__(self, dynamics: ControlAffineDynamics, grid: Grid, **settings) -> None:
        self.dynamics, self.grid = dynamics, grid
        self.solver = HJISolver(dynamics, grid, **settings)
        self.result: SolveResult | None = None
        self._query: ValueGrid | None = None

    @property
    def ready(self) -> bool:
        return self._query is not None

    def compute(self, margin: Tensor) -> SolveResult:
        """Solve (warm or local from the last valid result); raises on failure. Pure with respect to the
        published state, so it can run on a worker thread; :meth:`publish` swaps the result in."""
        return self.solver.solve(margin, init=self.result)

    def publish(self, result: SolveResult) -> None:
        """Make ``result`` the value function in force (checked: NaN values are rejected)."""
        if not torch.isfinite(result.values).all():
            raise ValueError("value update produced NaN/inf values")
        self.result, self._query = result, ValueGrid(self.grid, result.values, self.solver.settings.scheme)

    def update(self, margin: Tensor, changed_region=None) -> UpdateReport:
        start = time.perf_counter()
        try:
            result = self.compute(margin)
            self.publish(result)
        except Exception as e:              # keep the last valid value function
            log.exception("value update failed; keeping the previous value function")
            return UpdateReport(False, time.perf_counter() - start, error=f"{type(e).__name__}: {e}")
        return UpdateReport(True, time.perf_counter() - start, result.iterations, result.strategy)

    def value(self, s: Tensor) -> Tensor:
        if self._query is None:
            return torch.full(s.shape[:-1], float("-inf"))
        return self._query.value(s)

    def gradient(self, s: Tensor) -> Tensor:
        if self._query is None:
            return torch.full(s.shape, float("nan"))
        return self._query.gradient(s)

    def safe_control(self, s: Tensor) -> Tensor:
        return self.dynamics.optimal_control(s.to(self.grid.dtype), self.gradient(s))

    def worst_disturbance(self, s: Tensor) -> Tensor:
        """The disturbance the value function fears most at ``s`` (for adversarial simulation)."""
        p = torch.nan_to_num(self.gradient(s))
        return self.dynamics.optimal_disturbance(s.to(self.grid.dtype), p)
