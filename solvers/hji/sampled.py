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

import time
from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor

from solvers.grid import Grid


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


def sampled_data_value(values: Tensor, grid: Grid, hold: Callable[[Tensor, Tensor, Tensor], Tensor],
                       actions: Tensor, dt: float, corners: Tensor, contact: Callable[[Tensor, Tensor], Tensor],
                       threshold: float, level: float, band: tuple[float, float], tol: float = 1e-3,
                       max_sweeps: int = 300, init: Tensor | None = None) -> SampledDataResult:
    """Lower ``values`` to the sampled-data value (module docstring).

    Args:
        values: the continuous-time value on ``grid`` [m].
        hold: ``hold(s (..., n), a (..., m), t (J,)) -> (..., J, n)``, the exact held motion.
        actions: ``(A, m)`` the action set.
        dt: the hold [s].
        corners: ``(C, n)`` offsets of the disturbance displacement box corners over ``dt``.
        contact: ``contact(s (N, n), actions (N, A, m)) -> (N, A)``, the clearance lower bound of each hold.
        threshold, level: the filter's contact threshold and level [m].
        band: nodes with ``band[0] < V ≤ band[1]`` are corrected; the others are frozen.
        tol: stop when a sweep lowers no node by more than this [m].
        init: the correction of a value ``V_old ≥ V`` (a grown failure set): the sweeps start from
            ``min(V, init)``, which lies between the answer and ``V``, so they converge to the same answer in
            fewer sweeps.
    """
    start = time.perf_counter()
    v0 = values.reshape(-1)
    nodes = torch.nonzero((v0 > band[0]) & (v0 <= band[1])).squeeze(-1)
    w = v0.clone()
    if init is not None:
        w[nodes] = torch.minimum(w[nodes], init.reshape(-1)[nodes].to(w.dtype))
    if len(nodes) == 0:
        return SampledDataResult(values.clone(), 0, 0, 0, 0.0, True, time.perf_counter() - start)
    s = grid.states.reshape(-1, grid.ndim)[nodes]
    a = actions.to(s).expand(len(s), *actions.shape)
    succ = hold(s[:, None, :].expand(len(s), len(actions), s.shape[-1]), a, torch.tensor([dt], dtype=s.dtype, device=s.device))[..., 0, :]
    points = succ[:, :, None, :] + corners.to(s)                                         # (N, A, C, n)
    index, weight, inside = grid.stencil(points)
    cap = contact(s, a) - threshold + level                                              # (N, A)
    shape = points.shape[:-1]
    floor = float(v0.min())     # off-grid successors are failure; a finite floor keeps interpolation NaN-free
    converged, sweeps, ninf = False, 0, torch.tensor(float("-inf"), dtype=w.dtype, device=w.device)
    for sweeps in range(1, max_sweeps + 1):
        successor = torch.where(inside, (w[index] * weight).sum(-1), ninf).reshape(shape).amin(-1)
        best = torch.minimum(successor, cap).amax(-1)
        new = torch.minimum(w[nodes], best).clamp(min=floor)      # -inf (every hold leaves the grid) → floor
        decrease = float((w[nodes] - new).max())
        w[nodes] = new
        if decrease < tol:
            converged = True
            break
    lowered = v0[nodes] - w[nodes]
    return SampledDataResult(w.reshape(values.shape), sweeps, len(nodes), int((lowered > tol).sum()),
                             float(lowered.max()), converged, time.perf_counter() - start)
