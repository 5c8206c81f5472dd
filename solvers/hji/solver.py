"""The grid HJI solver: cold solves, warm starts and exact local updates of the avoid BRT.

``HJISolver(dynamics, grid, **settings).solve(margin, init=None)`` integrates the HJI variational inequality
of the paper's Eq. (1) backward in time until the tube stops growing. ``init`` warm-starts:

* ``init`` a previous :class:`SolveResult` (the normal online use): the solver compares the new margin with
  the one that result was solved for. If the failure set only *grew* (``g_new ≤ g_old``), the previous
  values are an upper bound of the new solution, so ``min(V_old, g_new)`` converges to the same tube as a
  cold solve; with ``local=True`` only a window around the changed cells is recomputed — it grows where
  values still change at its faces, and cells outside stay frozen. If the failure set *shrank* anywhere, a
  warm start would converge to an over-conservative fixed point, so the solver re-solves cold (reported as
  ``strategy='cold'`` with a note). An unchanged margin returns the previous values at no cost.
* ``init`` a plain tensor: a full-grid warm start from ``min(init, g)``; correct only if the failure set
  grew since ``init`` was computed (the caller's responsibility).

Margin capping (``margin_cap=c``): the avoid value is ``V = max_a min_d min_t g(s(t))``, and ``min(·, c)``
commutes with all three, so solving with ``min(g, c)`` gives exactly ``min(V, c)``: the tube and every level
set below ``c`` (where the safety filter works) are unchanged, but the far interior is flat, stops eroding
under dissipation, and a new obstacle changes the margin only within ``c`` of it. ``None`` disables it.
Numerically the kink at ``c`` is smeared over a stencil, so keep ``c`` several cells above the levels you
use (differences on the band ``|V| < 0.2`` were ≤ 0.13 Δx with ``c = 2.5 Δx``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import torch
from torch import Tensor

from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid, broadcast_margin
from solvers.hji.derivatives import scheme
from solvers.hji.integrate import (Bounds, Window, WindowIntegrator, convergence_test, make_window,
                                   stable_time_step)


@dataclass
class SolveResult:
    """Outcome of :meth:`HJISolver.solve`.

    Attributes:
        values: the value function on the grid, ``grid.shape`` [m]; the BRT is ``values <= 0``.
        iterations: RK steps taken (over all windows of a local update).
        tau: time horizon integrated [s] (summed over the passes of a local update).
        converged: whether the convergence test passed (always ``True`` for ``strategy='unchanged'``).
        seconds: wall-clock time of the solve.
        margin: the (capped) margin ``g`` the values solve for, ``grid.shape`` — pass the result back as
            ``init`` and the next solve knows what changed.
        strategy: ``'cold'``, ``'warm'`` (full grid from ``min(init, g)``), ``'local'`` or ``'unchanged'``.
        window: index box ``((lo, hi), ...)`` recomputed by a local update, else ``None``.
        note: why this strategy was taken.
    """

    values: Tensor
    iterations: int
    tau: float
    converged: bool
    seconds: float
    margin: Tensor
    strategy: str = "cold"
    window: Bounds | None = None
    note: str = ""


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings of :class:`HJISolver` (see its docstring for each)."""

    scheme: str = "weno3"
    time_order: int = 3
    cfl: float = 0.75
    tol: float = 1e-3
    convergence: str = "band"
    band: float = 0.2
    check_every: float = 0.5
    max_tau: float = 30.0
    envelope: float = 2.0
    margin_cap: float | None = None
    local: bool | str = True
    local_halo: float = 0.2
    edge_tol: float | None = None
    grow_fraction: float = 0.25
    compile: bool = False
    change_tol: float = 1e-6

    def __post_init__(self) -> None:
        if not 0 < self.cfl <= 1:
            raise ValueError(f"cfl must be in (0, 1], got {self.cfl}")
        for name in ("tol", "band", "check_every", "max_tau"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not self.envelope >= 0:
            raise ValueError(f"envelope must be >= 0, got {self.envelope}")
        scheme(self.scheme)                      # raises on an unknown name
        if self.time_order not in (1, 2, 3):
            raise ValueError(f"time_order must be 1, 2 or 3, got {self.time_order}")
        if self.local not in (True, False, "auto"):
            raise ValueError(f"local must be true, false or 'auto', got {self.local!r}")
        if self.margin_cap is not None and not self.margin_cap > 0:
            raise ValueError(f"margin_cap must be positive or None, got {self.margin_cap}")


class HJISolver:
    """Finite-difference HJI solver for the avoid BRT of ``dynamics`` on ``grid``.

    Settings (keyword arguments, all optional):
        scheme: one-sided derivative scheme, ``'upwind1' | 'eno2' | 'weno3' | 'weno5'``.
        time_order: TVD Runge-Kutta order 1, 2 or 3.
        cfl: Courant number; ``Δτ = cfl / max Σ α_i/Δx_i``.
        tol, convergence, band, check_every: stop when the values ``check_every`` seconds of τ apart differ
            by less than ``tol`` — over the whole grid (``'global'``) or on the band ``|V| < band`` with no
            sign change (``'band'``, the default: the far interior may keep eroding under the scheme's
            dissipation for tens of seconds without changing the tube, so a global test mostly measures that).
        max_tau: give up (``converged=False``) after this horizon [s].
        envelope: an unconverged solve returns, per node, the lowest value of its last ``envelope`` seconds of
            τ (every step), not the last step's: where the scheme limit-cycles instead of settling (on the
            hallway with the rug, ±5 mm with a period near 1 s on ~800 band nodes close to the filter's level)
            the published value is the conservative side of the cycle. 0 returns the last step.
        margin_cap: solve with ``min(g, margin_cap)`` (exact for all levels below the cap; module docstring).
        local: let warm starts after a growing failure set recompute only a window around the change;
            ``'auto'``: windows for the eager step, the whole grid for a compiled one (one shape, compiled
            once, instead of one per window size).
        local_halo: initial window margin around the changed cells [m].
        edge_tol: a window face moves outward while values within a stencil width of it (on the band, with
            ``convergence='band'``) changed by more than
            this (default ``10 * tol``), by ``grow_fraction`` of the window's size (at least two rims).
        change_tol: margin differences below this [m] count as no change.
        compile: fuse the RK step with ``torch.compile`` (static shapes; local windows are bucketed to
            multiples of 8 cells). Each new shape compiles once per process (seconds; cached on disk by
            inductor); worth it for repeated solves on one grid, not for a single small one.

    The boundary of the non-periodic dimensions uses ghost cells extrapolated away from zero (hj_reachability's
    default); whether the region outside the grid is failure is decided by the margin
    (:func:`solvers.grid.signed_distance` with ``outside_is_failure=True``).
    """

    def __init__(self, dynamics: ControlAffineDynamics, grid: Grid, **settings) -> None:
        if dynamics.state_dim != grid.ndim:
            raise ValueError(f"{dynamics!r} has {dynamics.state_dim} states but the grid has {grid.ndim} dimensions")
        self.dynamics, self.grid = dynamics, grid
        self.settings = SolverSettings(**settings)
        self.dt = stable_time_step(dynamics, grid, self.settings.cfl)
        self._converged = convergence_test(self.settings.convergence, self.settings.tol, self.settings.band)
        self._integrators: dict[Window, WindowIntegrator] = {}

    # --- public ------------------------------------------------------------------------------------------
    def prepare_margin(self, margin) -> Tensor:
        """The margin as the solver uses it: on the grid's device and dtype, broadcast to ``grid.shape``
        (a ``(nx, ny)`` margin is repeated over θ) and capped at ``margin_cap``."""
        g = torch.as_tensor(margin, dtype=self.grid.dtype, device=self.grid.device)
        g = broadcast_margin(g, self.grid)
        if not torch.isfinite(g).all():
            raise ValueError("the margin has NaN or infinite entries; mark unknown cells as failure instead")
        if self.settings.margin_cap is not None:
            g = g.clamp(max=self.settings.margin_cap)
        return g.contiguous()

    def solve(self, margin, init: SolveResult | Tensor | None = None, horizon: float | None = None) -> SolveResult:
        """Solve for the BRT of the failure set ``{margin <= 0}``.

        Args:
            margin: ``g`` on the grid, ``grid.shape`` or its leading ``(nx, ny)`` [m].
            init: ``None`` (cold), a previous :class:`SolveResult` (warm or local update, see the module
                docstring), or a value tensor to warm-start from.
            horizon: integrate exactly this τ [s] instead of to convergence (finite-horizon tube).
        """
        start = time.perf_counter()
        g = self.prepare_margin(margin)
        full = Window.full(self.grid)
        window, strategy, note = full, "cold", ""
        if init is None:
            values = g.clone()
        elif isinstance(init, SolveResult):
            values, g, window, strategy, note = self._plan_update(init, g)
            if strategy == "unchanged":
                return replace(init, iterations=0, tau=0.0, converged=True, seconds=time.perf_counter() - start,
                               strategy="unchanged", window=None, note=note)
        else:
            prev = broadcast_margin(torch.as_tensor(init, dtype=g.dtype, device=g.device), self.grid)
            values, strategy = torch.minimum(prev, g), "warm"
        reference = values.clone() if strategy == "local" else None
        iterations, tau, converged = 0, 0.0, False
        while True:
            values, its, t, converged, grown = self._integrate(values, g, window, horizon, reference)
            iterations, tau = iterations + its, tau + t
            if grown is None:
                break
            window = grown
        if values.is_cuda:
            torch.cuda.synchronize(values.device)
        return SolveResult(values=values, iterations=iterations, tau=tau, converged=converged,
                           seconds=time.perf_counter() - start, margin=g, strategy=strategy,
                           window=window.bounds if strategy == "local" else None, note=note)

    def warm_up(self) -> None:
        """With ``compile``: compile the whole grid's step now (seconds; once per shape and machine, cached on
        disk by inductor), so that the first solve that needs it does not pay for it."""
        if self.settings.compile:
            g = torch.zeros(self.grid.shape, dtype=self.grid.dtype, device=self.grid.device)
            self._integrator(Window.full(self.grid)).fused_step(g.clone(), g, self.dt)

    # --- internals ---------------------------------------------------------------------------------------
    def _plan_update(self, init: SolveResult, g: Tensor):
        if tuple(init.values.shape) != self.grid.shape:
            raise ValueError(f"init values of shape {tuple(init.values.shape)} do not match the grid {self.grid.shape}")
        old = init.margin.to(device=g.device, dtype=g.dtype)
        diff = g - old
        tol = self.settings.change_tol
        full = Window.full(self.grid)
        if (diff > tol).any():
            return g.clone(), g, full, "cold", "the failure set shrank, so a warm start could be over-conservative: cold re-solve"
        grew = diff < -tol
        if not grew.any():
            return init.values, old, full, "unchanged", "the margin did not change"
        g = torch.where(grew, g, old)      # sub-tolerance differences (distance-transform rounding) are no change
        values = torch.minimum(init.values.to(g), g)
        local = self.settings.local
        if not local or (local == "auto" and self.settings.compile):
            return values, g, full, "warm", "the failure set grew: warm start from min(V_old, g_new)"
        window = self._bounding_window(grew)
        return values, g, window, "local", "the failure set grew: local update around the changed cells"

    def _bounding_window(self, mask: Tensor) -> Window:
        halo = [0 if self.grid.is_periodic(d) else math.ceil(self.settings.local_halo / self.grid.spacing[d])
                for d in range(self.grid.ndim)]
        bounds = []
        for d in range(self.grid.ndim):
            other = tuple(i for i in range(self.grid.ndim) if i != d)
            hit = mask.any(dim=other) if other else mask
            idx = torch.nonzero(hit).flatten()
            bounds.append((int(idx.min()) - halo[d], int(idx.max()) + 1 + halo[d]))
        return make_window(self.grid, bounds, self._ghost, self._bucket)

    @property
    def _bucket(self) -> int:
        return 8 if self.settings.compile else 1

    @property
    def _ghost(self) -> int:
        return self._integrator(Window.full(self.grid)).ghost

    def _integrator(self, window: Window) -> WindowIntegrator:
        integ = self._integrators.get(window)
        if integ is None:
            if len(self._integrators) > 32:
                self._integrators.clear()
            integ = WindowIntegrator(self.dynamics, self.grid, window, self.settings.scheme, self.settings.time_order,
                                     compile=self.settings.compile)
            self._integrators[window] = integ
        return integ

    def _integrate(self, values: Tensor, g: Tensor, window: Window, horizon: float | None,
                   reference: Tensor | None):
        """Advance ``values`` on ``window`` to convergence (or ``horizon``).

        With a ``reference`` (a local update), every convergence check also looks at the window's faces:
        if values near a face moved away from the reference, integration stops early and the grown window
        is returned so the caller continues on it. Returns (values, iterations, τ, converged, grown | None).
        """
        s = self.settings
        integ = self._integrator(window)
        full = window.is_full(self.grid)
        work = values if full else values[integ.extended].clone()
        g_window = g if full else g[window.slices()]
        limit = horizon if horizon is not None else s.max_tau
        tau, its, converged, grown = 0.0, 0, False, None
        snapshot = work if full else work[integ.inner].clone()
        next_check = s.check_every
        lowest = None                  # the lower envelope of the last ``envelope`` s before max_tau
        cycles = horizon is None and s.envelope > 0
        span, previous_span, span_end = None, None, s.envelope   # lower envelopes of successive spans of τ
        cycled = False
        while tau < limit - 1e-9:
            h = min(self.dt, limit - tau)
            new = integ.fused_step(work, g_window, self.dt) if h == self.dt else integ.step(work, g_window, h)
            if full:
                work = new
            else:
                work[integ.inner] = new
            tau, its = tau + h, its + 1
            if horizon is None and s.envelope and tau > limit - s.envelope - 1e-9:
                lowest = new.clone() if lowest is None else torch.minimum(lowest, new)
            if cycles:
                span = new.clone() if span is None else torch.minimum(span, new)
                if tau >= span_end - 1e-9:
                    # a limit cycle has settled when its lower envelope no longer moves from span to span
                    if previous_span is not None and self._converged(previous_span, span):
                        converged = cycled = True
                        break
                    previous_span, span, span_end = span, None, span_end + s.envelope
            if tau >= next_check - 1e-9 or tau >= limit - 1e-9:
                next_check += s.check_every
                if reference is not None and not full:
                    candidate = self._grow(window, new, reference[window.slices()])
                    if candidate != window:
                        grown = candidate
                        break
                converged = self._converged(snapshot, new)
                snapshot = new
                if converged and horizon is None:
                    break
        envelope = span if cycled else lowest if (lowest is not None and not converged and grown is None) else None
        if envelope is not None:        # a settled limit cycle, or given up at max_tau: the conservative side
            if full:
                work = envelope
            else:
                work[integ.inner] = envelope
        if full:
            return work, its, tau, converged, None
        out = values.clone()
        out[window.slices()] = work[integ.inner]
        return out, its, tau, converged, grown

    def _grow(self, window: Window, inner_values: Tensor, inner_reference: Tensor) -> Window:
        """``window`` with every face moved outward whose nearby values changed by more than ``edge_tol``
        from the reference (values of the window's cells, ``window`` shaped)."""
        s = self.settings
        edge_tol = s.edge_tol if s.edge_tol is not None else 10 * s.tol
        rim = self._ghost + 1
        changed = (inner_values - inner_reference).abs() > edge_tol
        if s.convergence == "band":     # the same cells the convergence test watches
            changed &= torch.minimum(inner_values.abs(), inner_reference.abs()) < s.band
        bounds = [list(b) for b in window.bounds]
        for d, (a, b) in enumerate(window.bounds):
            if self.grid.is_periodic(d):
                continue
            step = max(2 * rim, math.ceil(s.grow_fraction * (b - a)))
            index = [slice(None)] * self.grid.ndim
            if a > 0:
                index[d] = slice(0, rim)
                if changed[tuple(index)].any():
                    bounds[d][0] = a - step
            if b < self.grid.shape[d]:
                index[d] = slice(b - a - rim, b - a)
                if changed[tuple(index)].any():
                    bounds[d][1] = b + step
        return make_window(self.grid, bounds, self._ghost, self._bucket)
