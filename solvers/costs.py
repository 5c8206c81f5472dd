"""Composable MPPI cost terms (like Nav2's critics) and their weighted sum.

Every term is a callable ``term(states (..., K, T+1, n), actions (..., K, T, m)) -> (..., K)``, the cost
contract of :class:`solvers.mppi.MPPI`; ``...`` is the robot batch. Positions are the first two state
components, in metres. Each term carries its ``weight``; :func:`build_cost` sums terms configured by name
(``{name: {params}}``, the form the configs use).
"""
from __future__ import annotations

import inspect
from typing import Callable, Mapping, Sequence

import numpy as np
import torch
from torch import Tensor

Cost = Callable[[Tensor, Tensor], Tensor]


def _goal_tensor(goal, like: Tensor) -> Tensor:
    """Goals ``(2,)`` or ``(B, 2)`` → broadcastable against ``(B, K, T, 2)`` positions."""
    g = torch.as_tensor(goal, dtype=like.dtype, device=like.device)
    if g.shape[-1] != 2:
        raise ValueError(f"a goal is an (x, y) position, got shape {tuple(g.shape)}")
    return g.reshape(*g.shape[:-1], *([1] * (like.ndim - g.ndim)), 2) if g.ndim > 1 else g


class GoalDistance:
    """``weight · Σ_{t=1..T} ‖p_t − goal‖`` — the paper's cost to goal, summed over the rollout."""

    def __init__(self, goal, weight: float = 1.0) -> None:
        self.goal, self.weight = goal, float(weight)

    def __call__(self, states: Tensor, actions: Tensor) -> Tensor:
        p = states[..., 1:, :2]
        return self.weight * (p - _goal_tensor(self.goal, p)).norm(dim=-1).sum(-1)


class TerminalGoal:
    """``weight · ‖p_T − goal‖`` — distance to the goal at the end of the rollout."""

    def __init__(self, goal, weight: float = 1.0) -> None:
        self.goal, self.weight = goal, float(weight)

    def __call__(self, states: Tensor, actions: Tensor) -> Tensor:
        p = states[..., -1:, :2]
        return self.weight * (p - _goal_tensor(self.goal, p)).norm(dim=-1).squeeze(-1)


class ControlEffort:
    """``Σ_t Σ_j weight_j a_{t,j}²`` — quadratic control effort."""

    def __init__(self, weight: float | Sequence[float] = 0.1) -> None:
        self.weight = weight

    def __call__(self, states: Tensor, actions: Tensor) -> Tensor:
        w = torch.as_tensor(self.weight, dtype=actions.dtype, device=actions.device)
        return (w * actions.square()).sum(-1).sum(-1)


def bilinear_lookup(grid: Tensor, origin: Sequence[float], resolution: float, xy: Tensor,
                    outside: float = 1.0) -> Tensor:
    """Bilinear interpolation of a cell-centred 2D map at world positions (one ``grid_sample`` kernel).

    ``grid`` is ``(W, H)`` in state order (``[ix, iy]``); cell ``(i, j)`` covers
    ``origin + [i, i+1) × [j, j+1)`` cells of ``resolution`` metres, its value sits at the cell centre.
    ``xy`` is ``(..., 2)`` metres. Beyond the map the value is ``outside`` — and within half a cell of the
    map's edge it blends towards ``outside`` — so off-map positions cost like obstacles (fail closed).
    NaN positions also get ``outside``. Returns ``(...)``.
    """
    W, H = grid.shape
    batch = xy.shape[:-1]
    flat = xy.reshape(1, 1, -1, 2)
    # grid_sample's (x, y) index (width, height) = (iy, ix); align_corners=False puts ±1 at the outer
    # cell edges, i.e. cell centres at (i + 0.5) · resolution — this map convention
    ix = (flat[..., 0] - origin[0]) / (resolution * W) * 2.0 - 1.0
    iy = (flat[..., 1] - origin[1]) / (resolution * H) * 2.0 - 1.0
    bad = torch.isnan(ix) | torch.isnan(iy)
    coords = torch.stack([iy, ix], -1).nan_to_num(nan=2.0)
    image = (grid - outside).reshape(1, 1, W, H).to(xy.dtype)          # zero padding = ``outside``
    v = torch.nn.functional.grid_sample(image, coords, mode="bilinear", padding_mode="zeros",
                                        align_corners=False).reshape(-1) + outside
    v = torch.where(bad.reshape(-1), torch.full_like(v, outside), v)
    return v.reshape(batch)


class MapCollision:
    """``weight · Σ_{t=1..T} γ_t · occ(p_t)`` with ``occ`` the bilinearly looked-up occupancy (or any cost
    map in [0, 1]) — the paper's collision term: a high penalty inside obstacles, zero outside.

    ``occupancy`` ``(W, H)`` in state order, cell-centred at ``origin`` (world position of cell (0, 0)'s
    corner) with ``resolution`` [m/cell]; ``discount`` γ weights step ``t`` by ``γ^(t-1)`` (``None``: 1).
    Off the map counts as occupied.
    """

    def __init__(self, occupancy, origin: Sequence[float], resolution: float, weight: float = 1e4,
                 discount: float | None = None) -> None:
        self.occupancy = torch.as_tensor(np.asarray(occupancy, dtype=np.float32))
        if self.occupancy.ndim != 2:
            raise ValueError(f"occupancy must be a 2D (W, H) grid, got shape {tuple(self.occupancy.shape)}")
        self.origin, self.resolution = (float(origin[0]), float(origin[1])), float(resolution)
        self.weight, self.discount = float(weight), discount

    def __call__(self, states: Tensor, actions: Tensor) -> Tensor:
        p = states[..., 1:, :2]
        occ = self.occupancy.to(device=p.device, dtype=p.dtype)
        hit = bilinear_lookup(occ, self.origin, self.resolution, p)
        if self.discount is not None:
            steps = torch.arange(hit.shape[-1], device=p.device, dtype=p.dtype)
            hit = hit * self.discount ** steps
        return self.weight * hit.sum(-1)


class CostSum:
    """The sum of cost terms (each carries its own ``weight``)."""

    def __init__(self, terms: Sequence[Cost]) -> None:
        if not terms:
            raise ValueError("a cost needs at least one term")
        self.terms = list(terms)

    def __call__(self, states: Tensor, actions: Tensor) -> Tensor:
        total = self.terms[0](states, actions)
        for term in self.terms[1:]:
            total = total + term(states, actions)
        return total


TERMS: dict[str, type] = {"goal": GoalDistance, "terminal": TerminalGoal, "control": ControlEffort,
                          "collision": MapCollision}


def build_cost(spec: Mapping[str, Mapping | None], **shared) -> CostSum:
    """A :class:`CostSum` from ``{name: {"weight": w, **params}}`` (names from :data:`TERMS`); ``shared``
    parameters (``goal=``, ``occupancy=``, ``origin=``, ``resolution=``) go to every term that takes them,
    unless the term's own parameters set them. Unknown names and parameters raise ``ValueError``."""
    terms = []
    for name, params in spec.items():
        if name not in TERMS:
            raise ValueError(f"unknown cost term {name!r}; choose from {sorted(TERMS)}")
        cls = TERMS[name]
        params = dict(params or {})
        accepted = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
        unknown = sorted(set(params) - set(accepted))
        if unknown:
            raise ValueError(f"cost term {name!r} got unknown parameters {unknown}; it takes {accepted}")
        kwargs = {k: v for k, v in shared.items() if k in accepted and k not in params}
        terms.append(cls(**kwargs, **params))
    return CostSum(terms)
