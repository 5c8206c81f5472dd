"""Composable MPPI cost terms (like Nav2's critics) and their weighted sum.

Every term is a callable ``term(states (..., K, T+1, n), actions (..., K, T, m), context=None) -> (..., K)``,
the cost contract of :class:`solvers.mppi.MPPI`; ``...`` is the robot batch. Positions are the first two
state components, in metres. What changes while the robot drives — the goal, the cost map — comes with each
planning call in a :class:`PlanContext` (``MPPI.command(state, context)``), so nothing is mutated between
calls; a term's own ``goal`` / map are the defaults when the context has none. Each term carries its
``weight``; :func:`build_cost` sums terms configured by name (``{name: {params}}``, the form the configs use).
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

import numpy as np
import torch
from torch import Tensor

if TYPE_CHECKING:
    from solvers.heading_geodesic import HeadingCostMap

Cost = Callable[..., Tensor]


@dataclass(frozen=True)
class PlanContext:
    """What one planning call knows besides the rollout: the ``goal`` ``(2,)`` or ``(B, 2)`` [m], the cost
    map ``occupancy`` ``(W, H)`` in [0, 1] and the ``cost_to_go`` ``(W, H)`` [m] to the goal through free
    cells (:func:`solvers.geodesic.cost_to_go`, ``inf`` where no path exists) — both in state order, cell ``(0, 0)``'s corner at ``origin`` [m], ``resolution`` [m/cell]; ``None`` leaves a
    term's own. ``value`` is a safety value function ``V(states (..., n)) -> (...)`` [m] (the published BRT
    value a safety filter holds above ``value_level``), for :class:`SafetyValue`; ``heading_cost`` the
    cost-to-go over (x, y, θ) through the states it certifies (:class:`~solvers.heading_geodesic.HeadingCostMap`),
    whose heading excess :class:`GoalCostToGo` adds to the position-only cost-to-go."""

    goal: Tensor | Sequence[float] | None = None
    occupancy: Tensor | None = None
    cost_to_go: Tensor | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    resolution: float = 1.0
    value: Callable[[Tensor], Tensor] | None = None
    value_level: float = 0.0
    heading_cost: "HeadingCostMap | None" = None


def _goal(own, context: PlanContext | None):
    goal = own if context is None or context.goal is None else context.goal
    if goal is None:
        raise ValueError("a goal term needs a goal: give it one or plan with PlanContext(goal=...)")
    return goal


def _goal_tensor(goal, like: Tensor) -> Tensor:
    """Goals ``(2,)`` or ``(B, 2)`` → broadcastable against ``(B, K, T, 2)`` positions."""
    g = torch.as_tensor(goal, dtype=like.dtype, device=like.device)
    if g.shape[-1] != 2:
        raise ValueError(f"a goal is an (x, y) position, got shape {tuple(g.shape)}")
    return g.reshape(*g.shape[:-1], *([1] * (like.ndim - g.ndim)), 2) if g.ndim > 1 else g


def _distance(p: Tensor, goal: Tensor) -> Tensor:
    """``‖p − goal‖`` ``(...)`` for positions ``(..., 2)``, component by component (``hypot`` runs over the
    rollout's contiguous x and y planes; a norm over a last axis of 2 does not)."""
    return torch.hypot(p[..., 0] - goal[..., 0], p[..., 1] - goal[..., 1])


class GoalDistance:
    """``weight · Σ_{t=1..T} ‖p_t − goal‖`` — the paper's cost to goal, summed over the rollout."""

    def __init__(self, goal=None, weight: float = 1.0) -> None:
        self.goal, self.weight = goal, float(weight)

    def __call__(self, states: Tensor, actions: Tensor, context: PlanContext | None = None) -> Tensor:
        p = states[..., 1:, :2]
        return self.weight * _distance(p, _goal_tensor(_goal(self.goal, context), p)).sum(-1)


class TerminalGoal:
    """``weight · ‖p_T − goal‖`` — distance to the goal at the end of the rollout."""

    def __init__(self, goal=None, weight: float = 1.0) -> None:
        self.goal, self.weight = goal, float(weight)

    def __call__(self, states: Tensor, actions: Tensor, context: PlanContext | None = None) -> Tensor:
        p = states[..., -1:, :2]
        return self.weight * _distance(p, _goal_tensor(_goal(self.goal, context), p)).squeeze(-1)


def finite_cost_to_go(distance: Tensor, resolution: float) -> Tensor:
    """A cost-to-go map for interpolation: unreachable and occupied cells (``inf``) get the largest finite
    value plus the map's diagonal [m], so they rank behind every reachable cell and interpolate finitely."""
    finite = torch.isfinite(distance)
    top = distance[finite].max() if finite.any() else distance.new_zeros(())
    return torch.where(finite, distance, top + resolution * float(np.hypot(*distance.shape)))


class GoalCostToGo:
    """``weight · Σ_{t=1..T} D(p_t)`` with ``D`` the context's cost-to-go map (bilinear): the path length to
    the goal around the obstacles, so a rollout that heads for a dead end costs what the way out costs; with a
    ``heading_cost`` in the context each state also pays what its heading adds (the way out of a passage it
    faces the wrong way in). Without a map in the context it is :class:`GoalDistance` (the Euclidean distance)."""

    def __init__(self, goal=None, weight: float = 1.0) -> None:
        self.goal, self.weight = goal, float(weight)
        self._euclidean = GoalDistance(goal, weight)

    def __call__(self, states: Tensor, actions: Tensor, context: PlanContext | None = None) -> Tensor:
        if context is None or context.cost_to_go is None:
            return self._euclidean(states, actions, context)
        p = states[..., 1:, :2]
        d = finite_cost_to_go(context.cost_to_go.to(device=p.device, dtype=p.dtype), context.resolution)
        outside = float(d.max())
        flat = bilinear_lookup(d, context.origin, context.resolution, p, outside=outside).sum(-1)
        heading = context.heading_cost
        if heading is None:
            return self.weight * flat
        # plus what each state's heading adds over the best heading there (through the states the value
        # certifies): a rollout facing into a passage it cannot turn round in costs the way out
        return self.weight * (flat + heading.excess(states[..., 1:, :]).sum(-1))


class SafetyValue:
    """``weight · Σ_{t=1..T} max(0, level − V(s_t))`` [m] with the context's value function ``V`` and level: rollouts
    that run into states the safety filter would not certify cost in proportion to how far below its level
    they go, so the planner approaches a gap the filter passes only in a cone of headings already aligned
    (the map's cost-to-go knows positions, not headings). Zero without a value in the context."""

    def __init__(self, weight: float = 1.0e4) -> None:
        self.weight = float(weight)

    def __call__(self, states: Tensor, actions: Tensor, context: PlanContext | None = None) -> Tensor:
        if context is None or context.value is None:
            return states.new_zeros(states.shape[:-2])
        v = torch.nan_to_num(context.value(states[..., 1:, :]).to(states), nan=-torch.inf)
        return self.weight * (context.value_level - v).clamp(min=0.0).sum(-1)


class ControlEffort:
    """``Σ_t Σ_j weight_j a_{t,j}²`` — quadratic control effort."""

    def __init__(self, weight: float | Sequence[float] = 0.1) -> None:
        self.weight = weight

    def __call__(self, states: Tensor, actions: Tensor, context: PlanContext | None = None) -> Tensor:
        w = torch.as_tensor(self.weight, dtype=actions.dtype, device=actions.device)
        return (w * actions.square()).sum(-1).sum(-1)


def _bilinear_zeros(image: Tensor, coords: Tensor) -> Tensor:
    """``grid_sample`` of ``image`` ``(N, C, H_in, W_in)`` at ``coords`` ``(N, H, W, 2)`` in [-1, 1] → ``(N, C, H, W)``
    (bilinear, zero padding, ``align_corners=False``)."""
    return torch.nn.functional.grid_sample(image, coords, mode="bilinear", padding_mode="zeros", align_corners=False)


@torch.library.custom_op("safelang::bilinear_zeros", mutates_args=())
def _grid_sample(image: Tensor, coords: Tensor) -> Tensor:
    """:func:`_bilinear_zeros` as one opaque op under ``torch.compile``: Inductor's decomposition of
    ``grid_sample`` into gathers is 3× slower on the CPU than ATen's kernel (measured, 123 k points)."""
    return _bilinear_zeros(image, coords)


@_grid_sample.register_fake
def _(image: Tensor, coords: Tensor) -> Tensor:
    return image.new_empty(image.shape[0], image.shape[1], coords.shape[1], coords.shape[2])


def _to_unit(x: Tensor, origin: float, extent: float) -> Tensor:
    """World coordinates [m] → grid_sample's [-1, 1] over ``[origin, origin + extent]``; NaN → 2, clamped to ±2."""
    return (x * (2.0 / extent)).add_(-2.0 * origin / extent - 1.0).nan_to_num_(nan=2.0).clamp_(-2.0, 2.0)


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
    # grid_sample's (x, y) index (width, height) = (iy, ix); align_corners=False puts ±1 at the outer
    # cell edges, i.e. cell centres at (i + 0.5) · resolution — this map convention. NaN goes to 2 (beyond
    # the edge: ``outside``); ±inf and far-off positions are clamped there too (no integer overflow).
    ix = _to_unit(xy[..., 0], origin[0], resolution * W)
    iy = _to_unit(xy[..., 1], origin[1], resolution * H)
    image = (grid - outside).reshape(1, 1, W, H).to(xy.dtype)          # zero padding = ``outside``
    sample = _grid_sample if torch.compiler.is_compiling() else _bilinear_zeros
    v = sample(image, torch.stack([iy, ix], -1).reshape(1, 1, -1, 2)).reshape(-1).add_(outside)
    return v.reshape(batch)


def nearest_lookup(grid: Tensor, origin: Sequence[float], resolution: float, xy: Tensor,
                   outside: float = 1.0) -> Tensor:
    """The value of the cell containing each world position ``xy`` ``(..., 2)`` [m] (the look-up a grid user
    writes first), ``outside`` beyond the map and for NaN positions. Conventions as :func:`bilinear_lookup`."""
    W, H = grid.shape
    i = torch.floor((xy[..., 0] - origin[0]) / resolution).nan_to_num_(nan=-1.0).clamp_(-1, W)
    j = torch.floor((xy[..., 1] - origin[1]) / resolution).nan_to_num_(nan=-1.0).clamp_(-1, H)
    inside = (i >= 0) & (i < W) & (j >= 0) & (j < H)
    flat = (i.clamp(0, W - 1) * H + j.clamp(0, H - 1)).long()
    values = grid.to(xy.dtype).reshape(-1)[flat]
    return torch.where(inside, values, torch.full_like(values, outside))


LOOKUPS = {"bilinear": bilinear_lookup, "nearest": nearest_lookup}


def cost_map(occupancy) -> Tensor:
    """A ``(W, H)`` float32 cost map from an array or tensor (checked 2D)."""
    occ = torch.as_tensor(np.asarray(occupancy, dtype=np.float32))
    if occ.ndim != 2:
        raise ValueError(f"occupancy must be a 2D (W, H) grid, got shape {tuple(occ.shape)}")
    return occ


class MapCollision:
    """``weight · Σ_{t=1..T} γ_t · occ(p_t)`` with ``occ`` the bilinearly looked-up occupancy (or any cost
    map in [0, 1]) — the paper's collision term: a high penalty inside obstacles, zero outside.

    ``occupancy`` ``(W, H)`` in state order, cell-centred at ``origin`` (world position of cell (0, 0)'s
    corner) with ``resolution`` [m/cell]; ``discount`` γ weights step ``t`` by ``γ^(t-1)`` (``None``: 1).
    Off the map counts as occupied. A :class:`PlanContext` with an ``occupancy`` replaces the map for that call.
    ``lookup``: ``'bilinear'`` (default, :func:`bilinear_lookup`) or ``'nearest'`` (the containing cell).
    """

    def __init__(self, occupancy=None, origin: Sequence[float] = (0.0, 0.0), resolution: float = 1.0,
                 weight: float = 1e4, discount: float | None = None, lookup: str = "bilinear") -> None:
        if lookup not in LOOKUPS:
            raise ValueError(f"lookup must be one of {', '.join(LOOKUPS)}, got {lookup!r}")
        self.occupancy = None if occupancy is None else cost_map(occupancy)
        self.origin, self.resolution = (float(origin[0]), float(origin[1])), float(resolution)
        self.weight, self.discount, self.lookup = float(weight), discount, LOOKUPS[lookup]

    def __call__(self, states: Tensor, actions: Tensor, context: PlanContext | None = None) -> Tensor:
        p = states[..., 1:, :2]
        if context is not None and context.occupancy is not None:
            occ, origin, resolution = context.occupancy, context.origin, context.resolution
        elif self.occupancy is not None:
            occ, origin, resolution = self.occupancy, self.origin, self.resolution
        else:
            raise ValueError("the collision term needs a map: give it one or plan with PlanContext(occupancy=...)")
        hit = self.lookup(occ.to(device=p.device, dtype=p.dtype), origin, resolution, p)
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

    def __call__(self, states: Tensor, actions: Tensor, context: PlanContext | None = None) -> Tensor:
        total = self.terms[0](states, actions, context)
        for term in self.terms[1:]:
            total = total + term(states, actions, context)
        return total


TERMS: dict[str, type] = {"goal": GoalDistance, "cost_to_go": GoalCostToGo, "terminal": TerminalGoal,
                          "control": ControlEffort, "collision": MapCollision, "value": SafetyValue}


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
