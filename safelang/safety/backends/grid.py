"""The grid HJI solver behind :class:`~safelang.safety.backends.ValueBackend` (``brt=grid``)."""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

from torch import Tensor

from safelang.safety.backends.base import BackendBase
from safelang.safety.backends.cache import ValueCache
from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid
from solvers.hji import HJISolver, SolveResult, ValueGrid
from solvers.hji.sampled import SampledDataResult


@dataclass
class GridValue:
    """A grid update ready to publish: the solver's ``result`` (kept for the next warm start) and the
    ``values`` the filter will use — the sampled-data correction of ``result.values`` when enabled."""

    result: SolveResult
    values: Tensor
    correction: SampledDataResult | None = None

    @property
    def margin(self) -> Tensor:
        return self.result.margin

    @property
    def iterations(self) -> int:
        return self.result.iterations

    @property
    def strategy(self) -> str:
        return self.result.strategy


class GridBackend(BackendBase):
    """Warm starts and local updates of the grid HJI solver between calls.

    Args:
        dynamics: the reachability model (with the disturbance bound).
        grid: the solver grid (one node per map cell, see :meth:`safelang.maps.MapSpec.solver_grid`).
        hold: the filter's :class:`~safelang.safety.filter.HoldCheck`; with it, each solution is corrected to
            the value of the sampled-data system (:func:`solvers.hji.sampled.sampled_data_value`) for ``level``
            on the band ``(0, level + correction_band]``. ``None`` publishes the continuous-time value as it is.
        cache: a :class:`~safelang.safety.backends.cache.ValueCache` for the first (cold) solve, or ``None``.
        settings: :class:`~solvers.hji.HJISolver` keyword arguments.
    """

    name = "grid"

    def __init__(self, dynamics: ControlAffineDynamics, grid: Grid, hold=None, level: float = 0.1,
                 correction_band: float = 0.3, cache: ValueCache | None = None, **settings) -> None:
        self.dynamics, self.grid, self.dtype = dynamics, grid, grid.dtype
        self.solver = HJISolver(dynamics, grid, **settings)
        self.hold, self.level, self.correction_band = hold, float(level), float(correction_band)
        self.cache = cache
        self.result: SolveResult | None = None
        self._query: ValueGrid | None = None

    def compute(self, margin: Tensor) -> GridValue:
        """Solve (warm or local from the last valid result) and correct for the hold; raises on failure.
        The first solve is read from / written to the :attr:`cache` when there is one."""
        if self.result is None and self.cache is not None:
            return self._first(margin)
        return self._solve(margin)

    def _solve(self, margin: Tensor) -> GridValue:
        result = self.solver.solve(margin, init=self.result)
        if self.hold is None:
            return GridValue(result, result.values)
        if result.strategy == "unchanged" and self._values is not None:
            return GridValue(result, self._values)
        correction = self._correct(result.values, result.margin,
                                   init=self._values if result.strategy in ("warm", "local") else None)
        return GridValue(result, correction.values, correction)

    def _first(self, margin: Tensor) -> GridValue:
        start = time.perf_counter()
        g = self.solver.prepare_margin(margin)
        hold = None if self.hold is None else {"dt": self.hold.dt, "threshold": self.hold.threshold,
                                                "times": self.hold.times.tolist(), "corners": self.hold.corners.tolist(),
                                                "imperfections": repr(self.hold.imperfections)}
        key = self.cache.key(g, grid=[self.grid.lo, self.grid.hi, self.grid.shape, list(self.grid.periodic_dims)],
                             dynamics=repr(self.dynamics), settings=asdict(self.solver.settings), hold=hold,
                             level=self.level, band=self.correction_band, device=self.grid.device.type)
        entry = self.cache.load(key, g)
        if entry is None:
            update = self._solve(margin)
            self.cache.save(key, {"result": asdict(update.result), "values": update.values,
                                  "correction": None if update.correction is None else asdict(update.correction)})
            return update
        self.solver.warm_up()           # the later updates' compiled step, before the robot needs it
        seconds = time.perf_counter() - start
        result = SolveResult(**{**entry["result"], "seconds": seconds,
                                "note": f"read from the value cache (solved in {entry['result']['seconds']:.2f} s)"})
        correction = None if entry["correction"] is None else SampledDataResult(**entry["correction"])
        return GridValue(result, entry["values"], correction)

    def _install(self, update: GridValue) -> None:
        self.result = update.result
        self._query = ValueGrid(self.grid, update.values, self.solver.settings.scheme)

    def _capped(self, margin: Tensor) -> Tensor:
        return self.solver.prepare_margin(margin)[..., 0]

    def _raw_value(self, s: Tensor) -> Tensor:
        return self._query.value(s)

    def _raw_gradient(self, s: Tensor) -> Tensor:
        return self._query.gradient(s)

    def diagnostics(self) -> dict[str, Any]:
        r = self.result
        return {"backend": self.name, "sampled_data": self.hold is not None,
                "tau_s": None if r is None else float(r.tau), "converged": None if r is None else bool(r.converged)}
