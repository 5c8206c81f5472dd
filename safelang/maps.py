"""2D map grids of the ground plane: cell-centred rasters in state order, and the bridge to solver grids.

Convention (docs/design.md): a map is ``(W, H)`` indexed ``[ix, iy]``; ``origin`` is the world position of the
corner of cell (0, 0) and ``resolution`` is metres per cell, so cell ``(i, j)`` covers
``origin + resolution · ([i, i+1) × [j, j+1))`` and its centre is at ``origin + resolution · (i+½, j+½)``.
The solver's node-based :class:`solvers.grid.Grid` built by :meth:`MapSpec.solver_grid` puts one node on
each cell centre, so a map raster *is* the solver's occupancy input, cell for cell.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import torch

from solvers.grid import Grid


@dataclass(frozen=True)
class MapSpec:
    """Geometry of a 2D map: ``origin`` (x, y) [m], ``resolution`` [m/cell], ``shape`` (W, H) cells."""

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not self.resolution > 0 or min(self.shape) < 2:
            raise ValueError(f"a map needs resolution > 0 and at least 2×2 cells, got {self.resolution}, {self.shape}")

    @staticmethod
    def covering(lo: Sequence[float], hi: Sequence[float], resolution: float) -> "MapSpec":
        """The map of ``resolution`` cells whose cells exactly tile ``[lo, hi]`` (rounded up to whole cells)."""
        shape = tuple(int(math.ceil((h - l) / resolution - 1e-6)) for l, h in zip(lo, hi))   # 1e-6: w·res round-off
        return MapSpec((float(lo[0]), float(lo[1])), float(resolution), shape)

    def refined(self, subcells: int) -> "MapSpec":
        """The same area on cells ``subcells`` times finer a side (``subcells`` odd, so each cell's centre is
        the centre of its middle sub-cell; 1: this map)."""
        k = int(subcells)
        if k < 1 or k % 2 == 0:
            raise ValueError(f"subcells must be an odd number >= 1, got {subcells!r}")
        return self if k == 1 else MapSpec(self.origin, self.resolution / k, (self.shape[0] * k, self.shape[1] * k))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` [m] of the covered area."""
        x0, y0 = self.origin
        return x0, x0 + self.shape[0] * self.resolution, y0, y0 + self.shape[1] * self.resolution

    def cell_centers(self) -> np.ndarray:
        """World positions of all cell centres, ``(W, H, 2)``."""
        x = self.origin[0] + (np.arange(self.shape[0]) + 0.5) * self.resolution
        y = self.origin[1] + (np.arange(self.shape[1]) + 0.5) * self.resolution
        return np.stack(np.meshgrid(x, y, indexing="ij"), -1)

    def world_to_cell(self, xy: torch.Tensor) -> torch.Tensor:
        """Integer cell index ``(..., 2)`` containing each world point ``(..., 2)`` (may lie off the map)."""
        origin = torch.tensor(self.origin, dtype=xy.dtype, device=xy.device)
        return torch.floor((xy - origin) / self.resolution).long()

    def inside(self, ij: torch.Tensor) -> torch.Tensor:
        """``(...)`` bool: cell indices ``(..., 2)`` on the map."""
        return (ij[..., 0] >= 0) & (ij[..., 0] < self.shape[0]) & (ij[..., 1] >= 0) & (ij[..., 1] < self.shape[1])

    def mark(self, xy: torch.Tensor) -> torch.Tensor:
        """``(W, H)`` bool: the cells containing world points ``(N, 2)`` (points off the map are ignored)."""
        ij = self.world_to_cell(xy)
        ij = ij[self.inside(ij)]
        out = torch.zeros(self.shape, dtype=torch.bool)
        out[ij[:, 0], ij[:, 1]] = True
        return out

    def solver_grid(self, theta_cells: int, dtype: torch.dtype = torch.float32, device=None) -> Grid:
        """A :class:`~solvers.grid.Grid` over ``(x, y, θ)`` with one node per cell centre."""
        h = self.resolution
        lo = [self.origin[0] + h / 2, self.origin[1] + h / 2, -math.pi]
        hi = [self.origin[0] + (self.shape[0] - 0.5) * h, self.origin[1] + (self.shape[1] - 0.5) * h, math.pi]
        return Grid(lo, hi, (*self.shape, theta_cells), periodic_dims=(2,), dtype=dtype, device=device)


def coarsen(fine: np.ndarray, subcells: int) -> np.ndarray:
    """``(W, H)`` bool: the cells of which any of the ``subcells × subcells`` sub-cells of ``fine``
    ``(k·W, k·H)`` is set (:meth:`MapSpec.refined`)."""
    k = int(subcells)
    W, H = fine.shape[0] // k, fine.shape[1] // k
    if fine.shape != (W * k, H * k):
        raise ValueError(f"a raster of shape {fine.shape} is not cut into {k}x{k} sub-cells")
    return np.asarray(fine, dtype=bool).reshape(W, k, H, k).any(axis=(1, 3))


def refine(cells: np.ndarray, subcells: int) -> np.ndarray:
    """``(k·W, k·H)`` bool: each cell of ``cells`` ``(W, H)`` as its ``k × k`` sub-cells (the same area)."""
    k = int(subcells)
    return np.repeat(np.repeat(np.asarray(cells, dtype=bool), k, axis=0), k, axis=1)


def iou(a: np.ndarray, b: np.ndarray) -> float | None:
    """Intersection over union of two boolean maps (``None`` when both are empty)."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else None


def area_ratio(inferred: np.ndarray, truth: np.ndarray) -> float | None:
    """``|inferred| / |truth|`` — > 1 over-conservative, < 1 under-conservative (``None`` if truth is empty)."""
    n = truth.sum()
    return float(inferred.sum() / n) if n else None


def rasterize(footprints: Iterable, spec: MapSpec) -> np.ndarray:
    """``(W, H)`` bool: every cell whose square overlaps a footprint (a :class:`~safelang.sim.scenes.Box`).

    Conservative by construction — each point of a footprint lies in a marked (closed) cell — so the
    failure margin built from this raster never calls a point of a footprint free (see
    :func:`safelang.safety.filter.discretisation_error`). Cells that only share an edge or a corner with a
    footprint are not marked. Exact for rectangles: the separating-axis test on the four edge normals.
    """
    centers = spec.cell_centers()
    half = spec.resolution / 2
    out = np.zeros(spec.shape, dtype=bool)
    tol = 1e-9 * max(1.0, spec.resolution)
    for fp in footprints:
        c, s = abs(math.cos(fp.yaw)), abs(math.sin(fp.yaw))
        a, b = fp.size[0] / 2, fp.size[1] / 2
        local = np.abs(fp._local(centers))                     # the cell centre in the footprint's frame
        world = np.abs(centers - np.asarray(fp.center))
        out |= ((local[..., 0] < a + half * (c + s) - tol) & (local[..., 1] < b + half * (c + s) - tol)
                & (world[..., 0] < half + a * c + b * s - tol) & (world[..., 1] < half + a * s + b * c - tol))
    return out
