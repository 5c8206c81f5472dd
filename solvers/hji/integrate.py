"""Time integration of the HJI variational inequality on a (sub-)grid window.

The backward avoid problem is integrated forward in ``τ = −t``:
``V ← min(g, V + Δτ · (H(s, p̄) + Σ α_i (p⁺_i − p⁻_i)/2))`` with TVD Runge-Kutta of order 1, 2 or 3 and the
``min`` with the margin applied once per full step (as hj_reachability does). A :class:`Window` is an index
box of the grid; cells outside it are frozen and act as ghost cells for the stencils, so a local update is
the same arithmetic as a full solve, restricted to the box.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import torch
from torch import Tensor

from solvers.compiled import compile_releasing_gil
from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid
from solvers.hji.derivatives import pad_extrapolate, pad_periodic, scheme as get_scheme
from solvers.hji.hamiltonian import lax_friedrichs_rate

log = logging.getLogger(__name__)

Bounds = tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class Window:
    """An index box ``[lo_d, hi_d)`` per grid dimension; periodic dimensions are always whole."""

    bounds: Bounds

    @staticmethod
    def full(grid: Grid) -> "Window":
        return Window(tuple((0, n) for n in grid.shape))

    def slices(self) -> tuple[slice, ...]:
        return tuple(slice(a, b) for a, b in self.bounds)

    @property
    def cells(self) -> int:
        return math.prod(b - a for a, b in self.bounds)

    def is_full(self, grid: Grid) -> bool:
        return all(a == 0 and b == n for (a, b), n in zip(self.bounds, grid.shape))


def make_window(grid: Grid, bounds: Sequence[tuple[int, int]], ghost: int, bucket: int = 1) -> Window:
    """Clip ``bounds`` to the grid, make periodic dimensions whole, snap any face closer than ``ghost``
    cells to the grid boundary onto it (so every interior face has ``ghost`` real neighbour cells), and
    widen each extent to a multiple of ``bucket`` cells where the grid has room (fewer distinct shapes for
    a compiled step)."""
    out = []
    for d, ((a, b), n) in enumerate(zip(bounds, grid.shape)):
        if grid.is_periodic(d):
            out.append((0, n))
            continue
        a, b = max(0, int(a)), min(n, int(b))
        extra = -(b - a) % bucket
        grow_hi = min(extra - extra // 2, n - b)
        a, b = max(0, a - (extra - grow_hi)), min(n, b + grow_hi)
        if a < ghost:
            a = 0
        if b > n - ghost:
            b = n
        out.append((a, b))
    return Window(tuple(out))


class WindowIntegrator:
    """Computes ``dV/dτ`` and RK steps on one window of a grid.

    Built once per (dynamics, grid, window, scheme); :meth:`step` advances a working tensor that holds the
    window plus its ghost cells. All arithmetic is batched over the window's cells.
    """

    def __init__(self, dynamics: ControlAffineDynamics, grid: Grid, window: Window, scheme: str,
                 time_order: int, compile: bool = False) -> None:
        if time_order not in (1, 2, 3):
            raise ValueError(f"time_order must be 1, 2 or 3, got {time_order}")
        self.grid, self.window, self.time_order = grid, window, time_order
        self.derivative, self.ghost = get_scheme(scheme)
        w = self.ghost
        ext, inner = [], []
        for d, (a, b) in enumerate(window.bounds):
            lo = a - w if (a > 0 and not grid.is_periodic(d)) else a
            hi = b + w if (b < grid.shape[d] and not grid.is_periodic(d)) else b
            ext.append(slice(lo, hi))
            inner.append(slice(a - lo, a - lo + (b - a)))
        self.extended = tuple(ext)       # the window plus its real ghost cells, in grid indices
        self.inner = tuple(inner)        # the window inside the working tensor
        states = grid.states[window.slices()]
        self.hamiltonian = dynamics.hamiltonian_on(states)
        self.alpha = dynamics.dissipation_bound(states).unbind(-1)
        # A compiled step fuses the stencil arithmetic into a few loops (≈4× on CPU); it specialises on the
        # window's shape and on dt, so the solver buckets window shapes and calls it with one fixed dt.
        self.fused_step = self.step
        if compile:
            # every integrator's ``step`` is one code object to dynamo, so its recompile limit (8 by default)
            # counts all window shapes together; raise it so later windows do not silently fall back to eager
            dynamo = torch._dynamo.config
            dynamo.recompile_limit = max(dynamo.recompile_limit, 256)
            dynamo.accumulated_recompile_limit = max(dynamo.accumulated_recompile_limit, 4096)
            # its kernels release the GIL, as eager ops do: the loop's thread runs beside an update's
            self.fused_step = _eager_on_failure(compile_releasing_gil(self.step, dynamic=False), self.step)

    def rate(self, work: Tensor) -> Tensor:
        """``dV/dτ`` on the window ``(*window_shape)`` from the working tensor (window + ghost cells)."""
        w, grid = self.ghost, self.grid
        lefts, rights = [], []
        for d in range(grid.ndim):
            index = list(self.inner)
            index[d] = slice(None)
            line = work[tuple(index)]
            a, b = self.window.bounds[d]
            if grid.is_periodic(d):
                line = pad_periodic(line, d, w)
            else:
                line = pad_extrapolate(line, d, w if a == 0 else 0, w if b == grid.shape[d] else 0)
            left, right = self.derivative(line, d, grid.spacing[d])
            lefts.append(left)
            rights.append(right)
        return lax_friedrichs_rate(self.hamiltonian, lefts, rights, self.alpha)

    def step(self, work: Tensor, margin: Tensor, dt: float) -> Tensor:
        """One TVD-RK step of length ``dt`` [s of τ]; returns the new window values ``min(g, V⁺)``.

        For a window smaller than ``work`` the Runge-Kutta stages are written into ``work``'s window in
        place (the ghost cells around it stay frozen), so ``work`` holds the last stage afterwards: store
        the returned values back into it.
        """
        full = work.shape == margin.shape
        v0 = work if full else work[self.inner].clone()

        def stage(values: Tensor) -> Tensor:
            if full:
                return values
            work[self.inner] = values
            return work

        v1 = v0 + dt * self.rate(work)
        if self.time_order == 1:
            new = v1
        elif self.time_order == 2:
            v2 = v1 + dt * self.rate(stage(v1))
            new = 0.5 * (v0 + v2)
        else:
            v2 = v1 + dt * self.rate(stage(v1))
            vh = 0.75 * v0 + 0.25 * v2
            v3 = vh + dt * self.rate(stage(vh))
            new = v0 / 3.0 + (2.0 / 3.0) * v3
        return torch.minimum(new, margin)


def _eager_on_failure(compiled: Callable, eager: Callable) -> Callable:
    """``compiled`` until it fails to compile (no C++ compiler, an unsupported platform): then, with one
    warning, ``eager`` — the same arithmetic, slower."""
    state = {"step": compiled}

    def step(*args):
        try:
            return state["step"](*args)
        except Exception as e:          # inductor's errors have no common base class below Exception
            if state["step"] is eager:
                raise
            log.warning("torch.compile of the HJI step failed (%s: %s); using the eager step", type(e).__name__, e)
            state["step"] = eager
            return eager(*args)

    return step


def stable_time_step(dynamics: ControlAffineDynamics, grid: Grid, cfl: float) -> float:
    """``Δτ = cfl / max_s Σ_i α_i(s)/Δx_i`` over the whole grid (so every window uses the same step)."""
    alpha = dynamics.dissipation_bound(grid.states)
    rate = (alpha / torch.tensor(grid.spacing, dtype=alpha.dtype, device=alpha.device)).sum(-1).max()
    rate = float(rate)
    if rate <= 0:
        raise ValueError("the dynamics have zero dissipation bound everywhere: nothing moves")
    return cfl / rate


ConvergenceTest = Callable[[Tensor, Tensor], bool]


def convergence_test(mode: str, tol: float, band: float) -> ConvergenceTest:
    """``test(previous, current) -> bool`` for values one check interval apart.

    ``band``: max |ΔV| < tol over cells with ``min(|V_prev|, |V_now|) < band`` and no cell changed sign
    (the safety-relevant part; the interior far from the zero level set may keep drifting under the
    scheme's dissipation without changing the tube). ``global``: max |ΔV| < tol everywhere.
    """
    if mode == "global":
        return lambda prev, now: bool((now - prev).abs().max() < tol)
    if mode == "band":
        def test(prev: Tensor, now: Tensor) -> bool:
            if ((prev <= 0) != (now <= 0)).any():
                return False
            near = torch.minimum(prev.abs(), now.abs()) < band
            if not near.any():
                return True
            return bool((now - prev).abs()[near].max() < tol)
        return test
    raise ValueError(f"unknown convergence mode {mode!r}; choose 'band' or 'global'")
