"""The SLAM-only view of the failure set: occupancy from depth with known poses, or a given floor plan.

The paper ran RTAB-Map; with known poses we need no loop closure, so this is a log-odds occupancy grid:
points in a height band above the floor are hits, the cells a ray crosses before its end are misses.
A real SLAM map enters through :class:`FloorPlan` (any ``(W, H)`` bool grid in the map convention).
"""
from __future__ import annotations

import math

import numpy as np
import torch

from safelang.maps import MapSpec
from safelang.perception.projection import backproject


class FloorPlan:
    """A fixed physical map (the scene's floor plan, or an exported SLAM map)."""

    def __init__(self, occupied: np.ndarray, spec: MapSpec) -> None:
        occupied = np.asarray(occupied, dtype=bool)
        if occupied.shape != spec.shape:
            raise ValueError(f"floor plan {occupied.shape} does not match the map {spec.shape}")
        self.spec, self._occupied = spec, occupied

    def update(self, obs) -> None:
        """Nothing to learn: the plan is given."""

    @property
    def occupied(self) -> np.ndarray:
        return self._occupied


class OccupancyMapper:
    """Log-odds occupancy from depth images with known camera poses.

    Args:
        spec: the map.
        height_band: points with ``z`` in this band [m] are obstacles (lower: floor and floor objects, which
            geometry alone cannot tell apart from free space — the point of language constraints).
        max_range: ignore returns farther than this [m].
        hit, miss: log-odds added per update for a hit / subtracted for a miss; clamped to ``±limit``.
        stride: pixel subsampling.
    """

    def __init__(self, spec: MapSpec, height_band=(0.15, 2.0), max_range: float = 4.0, hit: float = 0.85,
                 miss: float = 0.4, limit: float = 4.0, stride: int = 2) -> None:
        self.spec, self.height_band, self.max_range = spec, height_band, float(max_range)
        self.hit, self.miss, self.limit, self.stride = float(hit), float(miss), float(limit), int(stride)
        self.log_odds = torch.zeros(spec.shape)

    def update(self, obs) -> None:
        """Integrate one observation (``depth``, ``intrinsics``, ``world_from_camera``)."""
        if obs.depth is None:
            return
        pts = backproject(obs.depth, obs.intrinsics, obs.world_from_camera, stride=self.stride)
        origin = torch.as_tensor(np.asarray(obs.world_from_camera)[:2, 3], dtype=torch.float32)
        rng = (pts[:, :2] - origin).norm(dim=-1)
        pts, rng = pts[rng <= self.max_range], rng[rng <= self.max_range]
        if len(pts) == 0:
            return
        obstacle = (pts[:, 2] >= self.height_band[0]) & (pts[:, 2] <= self.height_band[1])
        hit = self.spec.mark(pts[obstacle, :2])
        # misses: cells along each ray, stopping one cell short of its end point
        step = self.spec.resolution / 2
        n = max(1, math.ceil(self.max_range / step))
        s = torch.arange(n, dtype=torch.float32) * step                       # distances along the ray
        direction = (pts[:, :2] - origin) / rng.clamp(min=1e-6)[:, None]
        along = origin + s[None, :, None] * direction[:, None, :]             # (N, n, 2)
        before_end = s[None, :] < (rng[:, None] - self.spec.resolution)
        miss = self.spec.mark(along[before_end]) & ~hit
        self.log_odds = (self.log_odds + self.hit * hit - self.miss * miss).clamp(-self.limit, self.limit)

    @property
    def occupied(self) -> np.ndarray:
        return (self.log_odds > 0).numpy()
