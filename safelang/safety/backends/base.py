"""The value-backend protocol the loop, the filter and the verification use, and what both backends share.

A backend turns a failure margin ``g`` (``(nx, ny)`` [m] on the solver grid's ``(x, y)`` nodes) into a value
function ``V`` and answers queries about the latest *valid* one:

* ``compute(margin) -> update`` is the slow part (a solve, a fine-tune); it does not touch what is in force,
  so it runs on a worker; ``publish(update)`` swaps it in (checked: NaN values are rejected).
  ``update(margin)`` does both and fails closed — a failed update is reported, the previous value stays.
* ``expect(margin)`` announces the margin a pending update computes; until it is published the queries
  respect the failure set that is already known: ``value = min(V_old, g_new)``, ``margin = min(g_old, g_new)``.
  That never calls a state inside the new failure set safe, and a removed constraint stays avoided until
  its value is published; it does *not* make ``{V > level}`` control-invariant for the new set (the new
  tube is missing), so the robot may still reach a state from which contact with a new constraint cannot be
  avoided before its value arrives.
* ``value``, ``margin`` ``(..., 3) → (...)``; ``gradient`` ``(..., 3) → (..., 3)``; ``safe_control``,
  ``worst_disturbance`` ``(..., 3) → (..., 2)``. Before the first publish, off the grid and at NaN states the
  value and margin are ``-inf`` (unsafe) and the gradient NaN.
* ``values`` (the published value on the grid nodes, for plots), ``unsafe_slice(θ)`` and ``diagnostics()``
  (what results.json reports about the backend).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor

from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid
from solvers.hji.sampled import HeldActionGame, SampledDataResult, ShiftedStencils, sampled_data_value

log = logging.getLogger(__name__)


@dataclass
class UpdateReport:
    """One value update: ``ok`` (published), wall ``seconds``, solver ``iterations``, the ``strategy``
    (cold / warm / local / unchanged / fine-tune) and an ``error`` message when it failed."""

    ok: bool
    seconds: float
    iterations: int = 0
    strategy: str = ""
    error: str = ""


@runtime_checkable
class ValueUpdate(Protocol):
    """What ``compute`` returns and ``publish`` takes: the grid ``values``, the ``margin`` they are for, the
    work done (``iterations``) and how (``strategy``)."""

    values: Tensor

    @property
    def margin(self) -> Tensor: ...
    @property
    def iterations(self) -> int: ...
    @property
    def strategy(self) -> str: ...


@runtime_checkable
class ValueBackend(Protocol):
    """The value function as the loop and the filter use it (module docstring)."""

    grid: Grid
    dynamics: ControlAffineDynamics

    @property
    def ready(self) -> bool: ...
    @property
    def values(self) -> Tensor | None: ...
    def compute(self, margin: Tensor) -> ValueUpdate: ...
    def publish(self, update: ValueUpdate) -> None: ...
    def update(self, margin: Tensor) -> UpdateReport: ...
    def expect(self, margin: Tensor | None) -> None: ...
    def value(self, s: Tensor) -> Tensor: ...
    def margin(self, s: Tensor) -> Tensor: ...
    def gradient(self, s: Tensor) -> Tensor: ...
    def safe_control(self, s: Tensor) -> Tensor: ...
    def worst_disturbance(self, s: Tensor) -> Tensor: ...
    def unsafe_slice(self, theta: float) -> Tensor | None: ...
    def diagnostics(self) -> dict[str, Any]: ...


def plane_of(grid: Grid) -> Grid:
    """The solver grid's ``(x, y)`` plane, where failure margins live."""
    return Grid(grid.lo[:2], grid.hi[:2], grid.shape[:2], periodic_dims=(), dtype=grid.dtype, device=grid.device)


class MarginQuery:
    """A failure margin ``g`` on the grid's ``(x, y)`` nodes, queried at states ``(..., n)`` → ``(...)`` [m]
    by bilinear interpolation; ``-inf`` off the grid and for NaN states (unsafe)."""

    def __init__(self, grid: Grid, margin: Tensor) -> None:
        g = torch.as_tensor(margin, dtype=grid.dtype).to(grid.device)
        self.margin = g if g.ndim == 2 else g[..., 0]
        self.plane = plane_of(grid)

    def __call__(self, s: Tensor) -> Tensor:
        return self.plane.interpolate(self.margin, torch.as_tensor(s)[..., :2], outside=float("-inf"))


class BackendBase:
    """The shared half of :class:`ValueBackend`: the failure set in force and the expected one, fail-closed
    ``update``, and the queries in terms of :meth:`_raw_value` / :meth:`_raw_gradient` of the published value.
    Subclasses set ``grid``, ``dynamics``, ``dtype`` and implement ``compute``, ``_install`` (make an update
    the one in force) and the two raw queries."""

    grid: Grid
    dynamics: ControlAffineDynamics
    dtype: torch.dtype
    _in_force: MarginQuery | None = None
    _expected: MarginQuery | None = None
    _values: Tensor | None = None
    name = "value"

    # --- updates -----------------------------------------------------------------------------------------
    def compute(self, margin: Tensor) -> ValueUpdate:
        raise NotImplementedError

    def _install(self, update: ValueUpdate) -> None:
        raise NotImplementedError

    def publish(self, update: ValueUpdate) -> None:
        """Make ``update`` the value function in force (checked: NaN/inf values are rejected)."""
        if not torch.isfinite(update.values).all():
            raise ValueError(f"{self.name} update produced NaN/inf values")
        self._install(update)
        self._values = update.values
        self._in_force = MarginQuery(self.grid, update.margin)
        if self._expected is not None and torch.equal(self._capped(self._expected.margin), self._in_force.margin):
            self._expected = None

    def update(self, margin: Tensor) -> UpdateReport:
        """``compute`` then ``publish``; on any failure the previous value function stays in force."""
        start = time.perf_counter()
        try:
            result = self.compute(margin)
            self.publish(result)
        except Exception as e:
            log.exception("%s update failed; keeping the previous value function", self.name)
            return UpdateReport(False, time.perf_counter() - start, error=f"{type(e).__name__}: {e}")
        return UpdateReport(True, time.perf_counter() - start, result.iterations, result.strategy)

    def expect(self, margin: Tensor | None) -> None:
        """The failure margin ``(nx, ny)`` a pending update is computing (``None``: nothing pending)."""
        self._expected = None if margin is None else MarginQuery(self.grid, margin)

    @property
    def pending(self) -> bool:
        """A margin has been announced (:meth:`expect`) whose value is not published yet."""
        return self._expected is not None

    def _capped(self, margin: Tensor) -> Tensor:
        """The margin as the published update stores it (the grid solver caps it)."""
        return margin

    # --- queries -----------------------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        return self._values is not None

    @property
    def values(self) -> Tensor | None:
        """The published value on the grid nodes ``grid.shape`` [m] (``None`` before the first publish)."""
        return self._values

    def _raw_value(self, s: Tensor) -> Tensor:
        raise NotImplementedError

    def _raw_gradient(self, s: Tensor) -> Tensor:
        raise NotImplementedError

    def _guard(self, s: Tensor, v: Tensor) -> Tensor:
        return v if self._expected is None else torch.minimum(v, self._expected(s))

    def _on_grid(self, s: Tensor) -> tuple[Tensor, torch.device]:
        """States as the grid's dtype on its device, and the device the caller's answer goes back to."""
        home = s.device if isinstance(s, Tensor) else torch.device("cpu")
        return torch.as_tensor(s, dtype=self.dtype).to(self.grid.device), home

    def value(self, s: Tensor) -> Tensor:
        s, home = self._on_grid(s)
        if not self.ready:
            return torch.full(s.shape[:-1], float("-inf"), dtype=self.dtype, device=home)
        return self._guard(s, self._raw_value(s)).to(home)

    def margin(self, s: Tensor) -> Tensor:
        """``g(s)`` of the failure set in force and any expected one (their minimum) [m]."""
        s, home = self._on_grid(s)
        if self._in_force is None:
            return torch.full(s.shape[:-1], float("-inf"), dtype=self.dtype, device=home)
        return self._guard(s, self._in_force(s)).to(home)

    def gradient(self, s: Tensor) -> Tensor:
        s, home = self._on_grid(s)
        if not self.ready:
            return torch.full(s.shape, float("nan"), dtype=self.dtype, device=home)
        return self._raw_gradient(s).to(home)

    def safe_control(self, s: Tensor) -> Tensor:
        """The control that maximises the worst-case growth of ``V`` (``argmax_a min_d ∇V·f``)."""
        s = torch.as_tensor(s, dtype=self.dtype)
        return self.dynamics.optimal_control(s, self.gradient(s))

    def worst_disturbance(self, s: Tensor) -> Tensor:
        """The disturbance the value function fears most at ``s`` (for adversarial simulation)."""
        s = torch.as_tensor(s, dtype=self.dtype)
        return self.dynamics.optimal_disturbance(s, torch.nan_to_num(self.gradient(s)))

    def unsafe_slice(self, theta: float) -> Tensor | None:
        """``(nx, ny)`` bool: the published BRT ``{V ≤ 0}`` at the grid's heading nearest ``theta`` [rad]."""
        if self._values is None:
            return None
        n = self.grid.shape[2]
        k = int(round((float(theta) + torch.pi) / (2 * torch.pi) * n)) % n
        return self._values[..., k] <= 0

    def diagnostics(self) -> dict[str, Any]:
        """What results.json reports about this backend (``{"backend": name}`` and backend-specific keys)."""
        return {"backend": self.name}

    hold = None                 # the filter's HoldCheck the published values are corrected for (None: not)
    level: float = 0.1
    correction_band: float = float("inf")
    _game: "HoldGame | None" = None

    def _correct(self, values: Tensor, margin: Tensor, init: Tensor | None = None) -> SampledDataResult:
        """:func:`correct_for_hold` of ``values`` for :attr:`hold` (its stencils built on the first call)."""
        if self._game is None:
            self._game = HoldGame(self.grid, self.dynamics, self.hold)
        return correct_for_hold(values, self._game, self.level, self.correction_band, margin, init=init)


class HoldGame:
    """The held-action game of a filter's ``hold`` (a :class:`~safelang.safety.filter.HoldCheck`) on ``grid``,
    as :func:`solvers.hji.sampled.sampled_data_value` plays it: the bang-bang actions, the successor points
    at the corners of the disturbance box and the arcs' samples for test (A). The unicycle is invariant to
    translation, so their interpolation stencils are built once per heading slice
    (:class:`~solvers.hji.sampled.ShiftedStencils`) and shifted per node at every update."""

    def __init__(self, grid: Grid, dynamics, hold) -> None:
        self.grid, self.hold = grid, hold
        actions = hold.bang_bang_actions().to(dtype=grid.dtype, device=grid.device)
        ref = grid.states[grid.shape[0] // 2, grid.shape[1] // 2].reshape(-1, grid.ndim)     # (K, n)
        a = actions.expand(len(ref), *actions.shape)
        succ = dynamics.hold(ref[:, None, :].expand(*a.shape[:2], grid.ndim), a,
                             torch.tensor([hold.dt], dtype=grid.dtype, device=grid.device))[..., 0, :]   # (K, A, n)
        points = (succ[:, :, None, :] + hold.corners.to(succ)).flatten(1, 2)              # (K, A·C, n)
        self.successors = ShiftedStencils(grid, grid, points)
        arc = hold.arc(ref, a)                                                              # (K, A, J, n)
        self.samples = ShiftedStencils(grid, plane_of(grid), arc[..., :2].flatten(1, 2))
        self.actions, self.arc_shape = len(actions), arc.shape[1:]

    def game(self, margin: Tensor, floor: float = float("-inf")) -> HeldActionGame:
        """The game for the failure ``margin`` in force (``(nx, ny)`` or grid-shaped, the capped margin), its
        contact bounds clamped at ``floor``."""
        g = torch.as_tensor(margin, dtype=self.grid.dtype).to(self.grid.device)
        flat = (g if g.ndim == 2 else g[..., 0]).reshape(-1)
        ninf = torch.tensor(float("-inf"), dtype=flat.dtype, device=flat.device)

        def contact(nodes: Tensor) -> Tensor:
            index, weight, inside = self.samples(nodes)
            samples = torch.where(inside, (flat[index] * weight).sum(-1), ninf)
            return self.hold.contact_from(samples.reshape(len(nodes), *self.arc_shape[:-1])).clamp(min=floor)

        return HeldActionGame(self.successors, self.actions, contact)


def correct_for_hold(values: Tensor, game: HoldGame, level: float, band: float, margin: Tensor,
                     init: Tensor | None = None) -> SampledDataResult:
    """``values`` lowered to the value of the held-action ``game`` (a filter's hold on the grid) at ``level``,
    on the nodes with ``0 < V ≤ level + band`` (:func:`solvers.hji.sampled.sampled_data_value`); ``margin`` is
    the failure margin the values are for. Raises when the sweeps do not reach a fixed point (the update then
    fails closed: it is not published)."""
    floor = float(values.min())
    result = sampled_data_value(values, game.grid, game.game(margin, floor), game.hold.threshold, level,
                                band=(0.0, level + band), init=init)
    if not result.converged:        # not a fixed point: nothing certifies the filter on these values
        raise RuntimeError(f"the held-action verification did not reach a fixed point in {result.sweeps} sweeps; "
                           f"the value is not published")
    result.values = result.values.clamp(min=floor)
    return result
