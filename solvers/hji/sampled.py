"""The value of the sampled-data system: a Bellman correction of a continuous-time value for zero-order hold.

A grid solution ``V`` of the continuous-time HJI VI is a good but imperfect guide for a filter that holds each
action for ``dt``: on a 0.1 m / 10° grid it can be optimistic by several centimetres where the robot must turn
tightly (a turning radius ``v_min/ω_max`` below a cell), and a filter that keeps the held successor above a
level while following it can slide down such a pocket step by step. This module computes the largest
``W ≤ V`` that is consistent with the held-action game on the nodes,

    W(s) = min(V(s), max_a min( min_c W(hold(s, a, dt) + c), contact(s, a) − threshold + level )),

where ``a`` ranges over a small action set (the bang-bang corners of the control box and straight driving), ``c``
over the corners of the box the disturbance can displace the state by within ``dt`` (the worst case of a
piecewise-linear ``W``), and ``contact(s, a)`` is a lower bound on the clearance during the hold (the caller's
test (A), see ``safelang.safety.filter``). At a fixed point every node with ``W > level`` has an action whose
hold is contact-free and whose successor box stays above ``level`` — the recursive feasibility the filter
needs. It is a monotone value iteration from ``V`` (each sweep can only lower values), run on the nodes whose
value lies in a band around the level (the rest are frozen: far from the level they do not change what the
filter does), with the interpolation stencils of the successors computed once. A successor off the grid is
failure; a node all of whose holds leave the grid gets the lowest value on the grid (finite, so that
interpolating next to it stays finite). After a failure set grows, the previous
correction warm-starts the sweeps (``init``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor

from solvers.grid import Grid

PROPAGATE = 0.5
"""A lowered node is passed on to the nodes it is a successor of once it has dropped by more than this times
``tol`` since it was last passed on (sampled_data_value)."""


@dataclass
class SampledDataResult:
    """``values`` (the corrected ``W`` on the grid), sweeps, nodes in the band, how many were lowered,
    the largest decrease [m], whether the sweeps reached ``tol`` and the wall time."""

    values: Tensor
    sweeps: int
    band_nodes: int
    lowered: int
    max_decrease: float
    converged: bool
    seconds: float


class ShiftedStencils:
    """Interpolation stencils on ``target`` of points at fixed offsets from solver-grid nodes, for dynamics
    that are invariant to translation in ``(x, y)``: the points of node ``(i, j, k)`` are those of a reference
    node ``(i₀, j₀, k)`` shifted by ``(i − i₀, j − j₀)`` cells, so their stencils are computed once per class
    ``k`` (the node's index in the grid's remaining dimensions) and shifted by a flat offset per node. Rows whose
    points come within a cell of ``target``'s ``(x, y)`` edges are computed directly (edge clamping and the
    inside test do not shift).

    Args:
        grid: the solver grid whose nodes the points start from (``(x, y)`` first).
        target: the grid interpolated on (``grid`` itself, or its ``(x, y)`` plane), same ``(x, y)`` nodes.
        pattern: ``(K, Q, target.ndim)`` the points of the reference node of each class ``k``, ``K`` =
            ``prod(grid.shape[2:])``.
    """

    def __init__(self, grid: Grid, target: Grid, pattern: Tensor) -> None:
        self.grid, self.target = grid, target
        self.classes = math.prod(grid.shape[2:])
        self.ref = (grid.shape[0] // 2, grid.shape[1] // 2)
        self.pattern = pattern
        index, weight, inside = target.stencil(pattern)
        k, q = pattern.shape[:2]
        self.index, self.weight = index.reshape(k, q, -1), weight.reshape(k, q, -1)
        self.inside = inside.reshape(k, q)
        position = target.position(pattern)
        self.pos = position[..., :2]                                              # (K, Q, 2) fractional cells
        n = torch.tensor(target.shape[:2], dtype=self.pos.dtype, device=self.pos.device)
        # the reference stencils are valid to shift only where they were not clamped at an edge
        self.usable = ((self.pos >= 0) & (self.pos < n - 1)).all(-1).all(-1)        # (K,)
        self.strides = (math.prod(target.shape[1:]), math.prod(target.shape[2:]))
        # per dimension of ``target``, how many nodes from its node a stencil node lies at most
        own = grid.states[self.ref].reshape(-1, 1, grid.ndim)[..., :target.ndim]          # (K, 1, d)
        offset = (position - target.position(own.expand_as(pattern))).abs()
        for d in target.periodic_dims:
            offset[..., d] = torch.minimum(offset[..., d], target.shape[d] - offset[..., d])
        self.reach = [int(x) + 1 for x in offset.flatten(0, 1).amax(0).floor().tolist()]

    def __call__(self, nodes: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``(index (N, Q, 2^d), weight (N, Q, 2^d), inside (N, Q))`` for flat solver-grid node indices ``nodes``."""
        per_x = math.prod(self.grid.shape[1:])
        ix, rest = nodes // per_x, nodes % per_x
        iy, k = rest // self.classes, rest % self.classes
        di, dj = ix - self.ref[0], iy - self.ref[1]
        index = self.index[k] + (di * self.strides[0] + dj * self.strides[1])[:, None, None]
        weight = self.weight[k]
        pos = self.pos[k] + torch.stack([di, dj], -1)[:, None, :].to(self.pos)      # (N, Q, 2)
        n = torch.tensor(self.target.shape[:2], dtype=pos.dtype, device=pos.device)
        inside = self.inside[k] & ((pos >= 0) & (pos <= n - 1)).all(-1)
        edge = ~(self.usable[k] & ((pos >= 0) & (pos < n - 1)).all(-1).all(-1))
        if edge.any():
            rows = torch.nonzero(edge).squeeze(-1)
            shift = torch.zeros(len(rows), 1, self.target.ndim, dtype=self.pattern.dtype, device=self.pattern.device)
            shift[..., 0, 0] = di[rows].to(shift) * self.grid.spacing[0]
            shift[..., 0, 1] = dj[rows].to(shift) * self.grid.spacing[1]
            i, w, ok = self.target.stencil(self.pattern[k[rows]] + shift)
            index[rows] = i.reshape(len(rows), *index.shape[1:])
            weight[rows] = w.reshape(len(rows), *weight.shape[1:])
            inside[rows] = ok.reshape(len(rows), -1)
        return index, weight, inside


@dataclass
class HeldActionGame:
    """What the correction needs of the held-action game on the grid: ``successors`` — the stencils of each
    node's ``actions × corners`` successor points (:class:`ShiftedStencils`, action-major) — and ``contact``:
    ``contact(nodes (N,)) -> (N, actions)``, the clearance lower bound of each hold (test (A))."""

    successors: ShiftedStencils
    actions: int
    contact: Callable[[Tensor], Tensor]


def sampled_data_value(values: Tensor, grid: Grid, game: HeldActionGame, threshold: float, level: float,
                       band: tuple[float, float], tol: float = 1e-3, max_sweeps: int = 300,
                       init: Tensor | None = None) -> SampledDataResult:
    """Lower ``values`` to the sampled-data value (module docstring).

    Args:
        values: the continuous-time value on ``grid`` [m].
        game: the held actions' successor stencils and contact bounds (:class:`HeldActionGame`).
        threshold, level: the filter's contact threshold and level [m].
        band: nodes with ``band[0] < V ≤ band[1]`` are corrected; the others are frozen.
        tol: stop when a sweep lowers no node by more than this [m].
        init: the correction of a value ``V_old ≥ V`` (a grown failure set): the sweeps start from
            ``min(V, init)``, which lies between the answer and ``V``, so they converge to the same answer in
            fewer sweeps.

    Each sweep after the first recomputes only the nodes one of whose successor stencils holds a node that
    has dropped by more than ``PROPAGATE · tol`` since it was last passed on: every other node's inputs moved
    by less than that (interpolation weights are convex), so at the end every node is consistent with its
    successors to within ``(1 + PROPAGATE) · tol`` — the Jacobi iteration on far fewer rows.
    """
    start = time.perf_counter()
    v0 = values.reshape(-1)
    nodes = torch.nonzero((v0 > band[0]) & (v0 <= band[1])).squeeze(-1)
    w = v0.clone()
    if init is not None:
        w[nodes] = torch.minimum(w[nodes], init.reshape(-1)[nodes].to(w.dtype))
    if len(nodes) == 0:
        return SampledDataResult(values.clone(), 0, 0, 0, 0.0, True, time.perf_counter() - start)
    index, weight, inside = game.successors(nodes)                                     # (N, A·C, 2^n)
    cap = game.contact(nodes) - threshold + level                                        # (N, A)
    reach = game.successors.reach
    floor = float(v0.min())     # off-grid successors are failure; a finite floor keeps interpolation NaN-free
    converged, sweeps, ninf = False, 0, torch.tensor(float("-inf"), dtype=w.dtype, device=w.device)
    rows = torch.arange(len(nodes), device=w.device)
    sent = w.clone()
    for sweeps in range(1, max_sweeps + 1):
        every = len(rows) == len(nodes)
        pick = (lambda x: x) if every else (lambda x: x.index_select(0, rows))
        at = pick(nodes)
        successor = torch.where(pick(inside), (w.take(pick(index)) * pick(weight)).sum(-1), ninf)
        best = torch.minimum(successor.reshape(len(rows), game.actions, -1).amin(-1), pick(cap)).amax(-1)
        old = w[at]
        new = torch.minimum(old, best).clamp(min=floor)      # -inf (every hold leaves the grid) → floor
        decrease = float((old - new).max()) if len(rows) else 0.0
        w[at] = new
        if decrease < tol:
            converged = True
            break
        lowered = torch.zeros(v0.shape, dtype=torch.bool, device=w.device)
        moved = sent[at] - new > PROPAGATE * tol
        lowered[at[moved]] = True
        sent[at[moved]] = new[moved]
        rows = torch.nonzero(_dilate(lowered.reshape(grid.shape), reach, grid.periodic_dims).reshape(-1)[nodes]).squeeze(-1)

    lowered = v0[nodes] - w[nodes]
    return SampledDataResult(w.reshape(values.shape), sweeps, len(nodes), int((lowered > tol).sum()),
                             float(lowered.max()), converged, time.perf_counter() - start)


def _dilate(mask: Tensor, reach: list[int], periodic: tuple[int, ...]) -> Tensor:
    """``mask`` (bool, grid-shaped) grown by ``reach[d]`` nodes along each dimension (wrapping periodic ones)."""
    out = mask
    for d, r in enumerate(reach):
        n = out.shape[d]
        grown = out.clone()
        for k in range(1, min(r, n - 1) + 1):
            if d in periodic:
                grown |= out.roll(k, d) | out.roll(-k, d)
            else:
                grown.narrow(d, k, n - k).logical_or_(out.narrow(d, 0, n - k))
                grown.narrow(d, 0, n - k).logical_or_(out.narrow(d, k, n - k))
        out = grown
    return out
