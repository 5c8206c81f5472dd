"""What the nominal planner plans with, from maps and values alone (no config): the collision map and the
cost-to-go to a goal (:func:`plan_context`), the cells the published value rules out (:func:`value_blocked`), the
value the planner's ``value`` term reads (:func:`planner_value`), and where to wait when no safe path reaches the
goal (:func:`nearest_reachable`, :func:`loiter_place`). :mod:`safelang.experiments` builds them from a config;
:class:`~safelang.runtime.loop.Episode` calls them as the episode runs."""
from __future__ import annotations

import cv2
import numpy as np
import torch

from safelang.maps import MapSpec
from safelang.safety.backends import ValueBackend
from safelang.safety.filter import HoldCheck
from solvers.costs import PlanContext, cost_map
from solvers.geodesic import cost_to_go, path_length as geodesic_path_length, reachable


def inflated(occupied: np.ndarray, spec: MapSpec, radius: float) -> np.ndarray:
    """Cells within ``radius`` of an occupied cell (float32 0/1): the planner's collision map for a disc robot."""
    k = int(np.ceil(radius / spec.resolution))
    disk = (np.hypot(*np.mgrid[-k:k + 1, -k:k + 1]) <= radius / spec.resolution + 0.5).astype(np.uint8)
    return cv2.dilate(occupied.astype(np.uint8), disk).astype(np.float32)


def plan_context(goal, occupied: np.ndarray, spec: MapSpec, radius: float,
                 blocked: np.ndarray | None = None) -> PlanContext:
    """What the planner avoids and aims for: the ``occupied`` map ``(W, H)`` inflated by ``radius`` [m]
    (plus the robot-centre cells ``blocked``, not inflated: :func:`value_blocked`), and the path length to the
    goal through its free cells (``inf`` where none reaches it)."""
    occupancy = inflated(occupied, spec, radius)
    if blocked is not None:
        occupancy = np.maximum(occupancy, np.asarray(blocked, dtype=np.float32))
    goal = tuple(float(g) for g in goal)
    distance = cost_to_go(occupancy > 0, goal, spec.origin, spec.resolution)
    return PlanContext(goal=goal, occupancy=cost_map(occupancy), cost_to_go=torch.from_numpy(distance),
                       origin=spec.origin, resolution=spec.resolution)


def spread_values(check: HoldCheck, grid, values: torch.Tensor | None) -> torch.Tensor | None:
    """The published ``values`` ``(W, H, Θ)`` [m] at their worst over the corners the base's imperfections add to
    test (B)'s box about each node (:meth:`~safelang.safety.filter.HoldCheck.spread_offsets`): what the planner
    keeps above the filter's level so that the filter will move the robot where it plans. Each corner is one
    shift of the whole grid (:meth:`~solvers.grid.Grid.shifted`; off the grid in x or y is ``-inf``). ``None``
    for the ideal robot (no spread: the values themselves) or before any value."""
    offsets = check.spread_offsets()
    if values is None or not offsets.abs().any():
        return None
    worst = torch.full_like(values, float("inf"))
    for offset in offsets.tolist():
        worst = torch.minimum(worst, grid.shifted(values, offset))
    return worst


def planner_value(backend: ValueBackend, spread: torch.Tensor | None):
    """The value the planner's ``value`` term reads ``V(states (..., 3)) -> (...)`` [m]: the backend's (with any
    pending constraint), no higher than :func:`spread_values` ``spread`` interpolated there (``None``: the
    backend's alone)."""
    if spread is None:
        return backend.value

    def value(s: torch.Tensor) -> torch.Tensor:
        v = backend.value(s)
        worst = backend.grid.interpolate(spread, torch.as_tensor(s).to(spread.device), outside=float("-inf"))
        return torch.minimum(v, worst.to(v))

    return value


BLOCKED_BELOW = 0.5
"""A cell with fewer than this fraction of safe headings is blocked for the planner (:func:`value_blocked`)."""


def safe_headings(values: torch.Tensor, level: float) -> np.ndarray:
    """``(W, H)`` the fraction of each cell's headings whose value is above ``level`` [m]; ``values`` is the
    published ``(W, H, Θ)`` node grid (one node per map cell; NaN counts as unsafe)."""
    safe = torch.nan_to_num(values, nan=-torch.inf) > level
    return safe.float().mean(dim=-1).cpu().numpy()


def value_blocked(values: torch.Tensor, level: float, safe_fraction: float = BLOCKED_BELOW) -> np.ndarray:
    """``(W, H)`` bool: the cells where fewer than ``safe_fraction`` of the headings have a value above
    ``level`` [m] (:func:`safe_headings`) — the filter lets the robot through them, if at all, only in a narrow
    cone of headings, so a planner that aims through them loops in front of them."""
    return safe_headings(values, level) < safe_fraction


MAX_DETOUR = 1.0
"""[m] The planner plans around the value-blocked cells (:func:`value_blocked`) only while that path is at most
this much longer than the path the filter allows in some heading: further, it would turn away from a passage
the filter lets it through aligned (the ``value`` cost term aligns it) and drive back the way it came."""


def path_length(context: PlanContext, pose, radius: float) -> float:
    """The path length [m] to the goal from ``pose`` in the context's map (``inf``: no path)."""
    return geodesic_path_length(context.cost_to_go.numpy(), pose[:2], context.origin, context.resolution, search=radius)


def nearest_reachable(context: PlanContext, occupied: np.ndarray, spec: MapSpec, radius: float, pose,
                      blocked: np.ndarray | None = None) -> tuple[float, float] | None:
    """Where to wait when no safe path reaches the goal: the centre of the cell reachable from ``pose``
    (through the same map as :func:`plan_context`) nearest the goal — the robot's own cell when it is boxed in."""
    occupancy = inflated(occupied, spec, radius)
    if blocked is not None:
        occupancy = np.maximum(occupancy, np.asarray(blocked, dtype=np.float32))
    from_robot = cost_to_go(occupancy > 0, tuple(float(p) for p in pose[:2]), spec.origin, spec.resolution)
    ok = np.isfinite(from_robot)
    if not ok.any():
        return None
    centres = spec.cell_centers()
    gap = np.where(ok, np.hypot(centres[..., 0] - context.goal[0], centres[..., 1] - context.goal[1]), np.inf)
    i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
    return float(centres[i, j, 0]), float(centres[i, j, 1])


def free_at(context: PlanContext, xy) -> bool:
    """Whether position ``xy`` [m] lies in a free cell of the context's map (inside it, occupancy 0: not in the
    inflated F̂ or a value-blocked cell)."""
    ij = np.floor((np.asarray(xy[:2], dtype=float) - np.asarray(context.origin)) / context.resolution).astype(int)
    W, H = context.occupancy.shape
    return bool(0 <= ij[0] < W and 0 <= ij[1] < H and float(context.occupancy[ij[0], ij[1]]) == 0.0)


LOITER_ROOM_M = 0.5
"""[m] Where the robot waits after a stall, the value certifies every heading this far around (:func:`loiter_place`)."""


def loiter_place(context: PlanContext, shares: np.ndarray) -> tuple[float, float] | None:
    """Where to wait after a stall: the centre of the cell with the shortest path to the context's goal (its
    cost-to-go) among those with every heading certified within :data:`LOITER_ROOM_M` around (``shares``,
    :func:`safe_headings`) — room to hold (:func:`hold_action`) without the filter stepping in and its planner's
    samples reaching the tube; ``None`` where no such cell has a path."""
    k = int(np.ceil(LOITER_ROOM_M / context.resolution))
    disk = (np.hypot(*np.mgrid[-k:k + 1, -k:k + 1]) <= k).astype(np.uint8)
    room = cv2.erode((shares >= 1.0).astype(np.uint8), disk, borderValue=0).astype(bool)
    cost = np.where(room, context.cost_to_go.numpy(), np.inf)
    if not np.isfinite(cost).any():
        return None
    i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
    return (float(context.origin[0] + (i + 0.5) * context.resolution),
            float(context.origin[1] + (j + 0.5) * context.resolution))


def goal_reachable(context: PlanContext, pose, radius: float) -> bool:
    """Whether a safe path to the goal exists from ``pose`` in the context's map: a cell with a finite
    cost-to-go within ``radius`` [m] (the robot's own cell may lie on an inflated rim)."""
    return reachable(context.cost_to_go.numpy(), pose[:2], context.origin, context.resolution, search=radius)
