"""Cost-to-go on an occupancy grid: the length of the shortest 8-connected path to the goal through free
cells (Dijkstra on the grid graph, solved by vectorised Bellman-Ford sweeps), as Nav2's global planner
gives its controller a path that knows the walls.

The 8-connected chamfer length overestimates the Euclidean length of a straight segment by at most
``1 − 1/(√2·cos 22.5°) ≈ 8 %`` and is exact along axes and diagonals; for a cost-to-go that only ranks
rollouts this is what matters: it falls monotonically along some free path to the goal and is infinite
where no path exists.
"""
from __future__ import annotations

import math

import numpy as np

_STEPS = [(di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)]


def goal_cell(goal, origin, resolution: float, shape) -> tuple[int, int]:
    """The ``(i, j)`` cell holding the world position ``goal`` [m], clamped into the map."""
    i = int(np.clip(np.floor((goal[0] - origin[0]) / resolution), 0, shape[0] - 1))
    j = int(np.clip(np.floor((goal[1] - origin[1]) / resolution), 0, shape[1] - 1))
    return i, j


def cost_to_go(occupied: np.ndarray, goal, origin=(0.0, 0.0), resolution: float = 1.0) -> np.ndarray:
    """``(W, H)`` float32 path length [m] from each free cell to the goal's cell; ``inf`` in occupied cells
    and where no free path reaches the goal. The goal's own cell is 0 even when occupied (its free
    neighbours then start the search), so a goal on an inflated obstacle's rim still pulls."""
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"occupied must be a 2D (W, H) grid, got shape {occ.shape}")
    free = ~occ
    d = np.full(occ.shape, np.inf)
    gi, gj = goal_cell(goal, origin, resolution, occ.shape)
    d[gi, gj] = 0.0
    padded = np.full((occ.shape[0] + 2, occ.shape[1] + 2), np.inf)
    W, H = occ.shape
    while True:
        padded[1:-1, 1:-1] = d
        best = d.copy()
        for di, dj, length in _STEPS:
            np.minimum(best, padded[1 + di:1 + di + W, 1 + dj:1 + dj + H] + length * resolution, out=best)
        best = np.where(free, best, d)                # occupied cells (but the goal's) stay out of the graph
        if np.array_equal(best, d):
            return d.astype(np.float32)
        d = best


def path_length(distance: np.ndarray, xy, origin=(0.0, 0.0), resolution: float = 1.0, search: float = 0.0) -> float:
    """The smallest path length [m] of a cell within ``search`` [m] of the position ``xy`` (the robot's own
    cell may be on an inflated rim, which is outside the path graph); ``inf`` when none is finite."""
    i, j = goal_cell(xy, origin, resolution, distance.shape)
    k = int(math.ceil(search / resolution))
    window = distance[max(0, i - k):i + k + 1, max(0, j - k):j + k + 1]
    return float(window.min()) if window.size else math.inf


def reachable(distance: np.ndarray, xy, origin=(0.0, 0.0), resolution: float = 1.0, search: float = 0.0) -> bool:
    """Whether a finite-cost cell lies within ``search`` [m] of the position ``xy`` (:func:`path_length`)."""
    return math.isfinite(path_length(distance, xy, origin, resolution, search))
