"""Cost-to-go over (x, y, θ) through the certified set: the time a unicycle needs to reach the goal while every
state it passes keeps the safety value above the filter's level, in metres at full speed.

The 2D cost-to-go (:mod:`solvers.geodesic`) knows positions only; in a passage the filter certifies for some
headings only (a narrow gap between a constraint and a wall), a robot that enters it facing the wrong way cannot
turn round there — every heading it would turn through is ruled out — and a position-only cost-to-go lets the
planner drive it in anyway. Over (x, y, θ) the way out is priced: entering facing west costs the detour to a
place where turning is allowed.

Solved by value iteration (Bellman updates from ``+∞``, exact for a shortest path on the lattice once every
value has settled) on the value grid's own nodes, with the motion primitives of the unicycle held for one step:
full speed straight and on a hard turn (``ω = 0, ±ω_max`` for ``τ = h / v_max``, ``h`` the cell size) and the
tightest turn at the slowest speed (``v_min``, one heading slice; on the spot when ``v_min ≤ 0``). Each
primitive's displacement depends on the heading only, so one update is a few grouped 3×3 convolutions over the
heading slices (bilinear in x, y; linear in θ between neighbouring slices) — no per-node Python.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

BIG = 1.0e9
"""The cost of a node no certified path leaves from [m] (finite, so interpolation stays finite)."""
REAL_WEIGHT = 0.5
"""A landing point counts when at least this share of its interpolation weight lies on nodes that reach the
goal; its cost is then interpolated over those nodes alone (renormalised). Requiring every corner would stop
the set growing by fractional moves through narrow passages; any share would let it leak."""


def primitives(n_theta: int, h: float, v_min: float, v_max: float, w_max: float) -> list[tuple[float, float, float, float]]:
    """``(speed, ω, duration, cost)`` of each motion primitive (module docstring); ``cost`` [m] is the duration
    at full speed."""
    tau = h / v_max
    out = [(v_max, 0.0, tau, h)]
    if w_max > 0:
        out += [(v_max, w_max, tau, h), (v_max, -w_max, tau, h)]
        turn = (2 * math.pi / n_theta) / w_max            # one heading slice at the tightest turn
        slow = max(v_min, 0.0)
        out += [(slow, w_max, turn, v_max * turn), (slow, -w_max, turn, v_max * turn)]
    return out


def _displacement(theta: Tensor, v: float, w: float, t: float) -> tuple[Tensor, Tensor]:
    """Exact unicycle displacement ``(dx, dy)`` [m] from heading ``theta`` after ``t`` at ``(v, ω)``."""
    if abs(w) < 1e-12:
        return v * t * torch.cos(theta), v * t * torch.sin(theta)
    return (v / w * (torch.sin(theta + w * t) - torch.sin(theta)),
            -v / w * (torch.cos(theta + w * t) - torch.cos(theta)))


def _shift_kernels(dx: Tensor, dy: Tensor, h: float) -> Tensor:
    """``(Θ, 1, 3, 3)`` bilinear kernels: ``conv2d(J, kernel[k], padding=1)[i, j] ≈ J(i + dx_k/h, j + dy_k/h)``
    (displacements of at most one cell)."""
    fx, fy = dx / h, dy / h
    if fx.abs().max() > 1 + 1e-6 or fy.abs().max() > 1 + 1e-6:
        raise ValueError("a primitive moves more than one cell; use a shorter step")
    kernel = torch.zeros(len(dx), 1, 3, 3, dtype=dx.dtype)
    x0, y0 = torch.floor(fx), torch.floor(fy)
    ax, ay = fx - x0, fy - y0
    for ox, wx in ((x0, 1 - ax), (x0 + 1, ax)):
        for oy, wy in ((y0, 1 - ay), (y0 + 1, ay)):
            ix, iy = (ox + 1).long().clamp(0, 2), (oy + 1).long().clamp(0, 2)
            kernel[torch.arange(len(dx)), 0, ix, iy] += wx * wy
    return kernel


def heading_cost_to_go(certified: Tensor, goal: Tensor, spacing: tuple[float, float, float], theta0: float,
                       v_min: float, v_max: float, w_max: float, max_iterations: int | None = None) -> Tensor:
    """``(W, H, Θ)`` [m]: the full-speed-equivalent time to reach a ``goal`` node from each node along nodes that
    are all ``certified``; :data:`BIG` where none reaches it.

    Args:
        certified: ``(W, H, Θ)`` bool, the nodes a path may use (the value above the filter's level).
        goal: ``(W, H)`` bool, the goal region (any heading).
        spacing: node spacing ``(h, h, 2π/Θ)`` (square cells; θ periodic).
        theta0: the heading of slice 0 [rad].
        v_min, v_max, w_max: the unicycle's speed range [m/s] and turn-rate bound [rad/s].
        max_iterations: cap on the Bellman updates (default: enough for any path on the grid).
    """
    W, H, n = certified.shape
    h = float(spacing[0])
    dtype = torch.float32
    theta = theta0 + torch.arange(n, dtype=torch.float64) * spacing[2]
    # each primitive lands at heading k + m (and k + m + 1 with weight a) shifted by slice k's displacement: a
    # "component" is one (landing-slice roll, kernel) pair; a move mixes one or two of them
    rolls, kernels, mix, costs = [], [], [], []
    for move, (v, w, t, cost) in enumerate(primitives(n, h, v_min, v_max, w_max)):
        kernel = _shift_kernels(*_displacement(theta, v, w, t), h).to(dtype)
        turn = w * t / spacing[2]                      # heading slices turned (fractional)
        m = math.floor(turn + 1e-9)
        a = turn - m
        for roll, weight in ((m, 1 - a), (m + 1, a)):
            if weight > 1e-9:
                rolls.append(roll)
                kernels.append(kernel)
                mix.append((move, len(rolls) - 1, weight))
        costs.append(cost)
    C, M = len(rolls), len(costs)
    weights = torch.cat([torch.cat([k, k]) for k in kernels])          # (C·2Θ, 1, 3, 3): cost and weight channels
    mixing = torch.zeros(M, C, dtype=dtype)
    for move, component, weight in mix:
        mixing[move, component] = weight
    step_cost = torch.tensor(costs, dtype=dtype).reshape(M, 1, 1, 1)
    ok = certified.to(torch.bool).permute(2, 0, 1).contiguous()         # (Θ, W, H)
    target = goal.to(torch.bool)[None].expand(n, W, H) & ok
    J = torch.full((n, W, H), BIG, dtype=dtype)
    J[target] = 0.0
    iterations = max_iterations or 4 * (W + H + n)
    for _ in range(iterations):
        real = (J < BIG).to(dtype)
        real_cost = J * real
        stacked = torch.cat([torch.cat([torch.roll(real_cost, -r, 0), torch.roll(real, -r, 0)]) for r in rolls])
        landed = F.conv2d(F.pad(stacked[None], (1, 1, 1, 1)), weights, groups=C * 2 * n)[0]   # zero pad: not real
        landed = torch.einsum("mc,cxkij->mxkij", mixing, landed.reshape(C, 2, n, W, H))         # (M, 2, Θ, W, H)
        total, weight = landed[:, 0], landed[:, 1]
        candidate = torch.where(weight >= REAL_WEIGHT, total / weight.clamp(min=1e-6) + step_cost, BIG)
        best = torch.minimum(J, candidate.min(0).values)
        best = torch.where(ok, best, BIG)
        best[target] = 0.0
        if torch.equal(best, J):
            break
        J = best
    return J.permute(1, 2, 0).contiguous()


class HeadingCostMap:
    """The cost-to-go ``(W, H, Θ)`` of :func:`heading_cost_to_go` on ``grid`` (θ periodic), for a planner whose
    own map may be newer than the value this was solved from.

    :meth:`excess` ``states (..., 3) -> (...)`` [m] is what the heading adds: the cost at that heading minus the
    cost at the best heading in the same place (trilinear), capped at the map's diagonal for headings no
    certified path leaves from, 0 where no heading has one (nothing to say: the planner's position-only
    cost-to-go decides). Added to that cost-to-go it keeps the planner's newest obstacles and prices facing
    the wrong way. :meth:`finite` says whether a state reaches the goal through certified states,
    :meth:`leaves` whether one leaves from near a position in some heading (the loop's stall check). ``goal``
    is what it was solved for."""

    def __init__(self, cost: Tensor, grid, goal: tuple[float, float]) -> None:
        reachable = cost < BIG
        cap = float(math.hypot(grid.hi[0] - grid.lo[0], grid.hi[1] - grid.lo[1]))
        best = torch.where(reachable, cost, torch.full_like(cost, float("inf"))).min(-1, keepdim=True).values
        some = torch.isfinite(best)
        excess = torch.where(reachable, cost - torch.where(some, best, 0.0), torch.full_like(cost, cap))
        self.excess_grid = torch.where(some, excess.clamp(max=cap), torch.zeros_like(cost))
        self.reachable = reachable.to(cost.dtype)
        self.cost, self.grid, self.goal = cost, grid, tuple(float(g) for g in goal)

    def excess(self, states: Tensor) -> Tensor:
        e = self.grid.interpolate(self.excess_grid.to(states.device, states.dtype), states[..., :3], outside=0.0)
        return torch.nan_to_num(e, nan=0.0)

    def finite(self, states: Tensor) -> Tensor:
        """``(...)`` bool: the state reaches the goal through certified nodes (most of its interpolation weight
        lies on nodes that do)."""
        r = self.grid.interpolate(self.reachable.to(states.device, states.dtype), states[..., :3], outside=0.0)
        return torch.nan_to_num(r, nan=0.0) >= REAL_WEIGHT

    def _near(self, xy, radius: float) -> Tensor:
        """``(W, H)`` bool: the nodes within ``radius`` [m] (at least 0.75 cell: the nearest node always) of ``xy``."""
        x, y = (self.grid.coordinates(d).double() for d in (0, 1))
        reach = max(float(radius), 0.75 * float(self.grid.spacing[0]))
        return torch.hypot(x[:, None] - float(xy[0]), y[None, :] - float(xy[1])) <= reach

    def leaves(self, xy, radius: float) -> bool:
        """Whether a certified path to the goal leaves from near position ``xy`` (a node within ``radius`` [m],
        in some heading): the (x, y, θ) answer to "is the goal reachable from here?"."""
        return bool((self.reachable.bool().any(-1) & self._near(xy, radius)).any())
