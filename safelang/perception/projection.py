"""Depth + intrinsics + camera pose → world points → ground-plane cells (the paper's Eq. 4), batched torch."""
from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from safelang.maps import MapSpec


def backproject(depth, intrinsics, world_from_camera, mask=None, stride: int = 1) -> Tensor:
    """World points ``(N, 3)`` of the valid pixels of ``depth`` ``(H, W)`` [m along the optical axis].

    ``intrinsics`` ``(3, 3)``, ``world_from_camera`` ``(4, 4)`` (OpenCV optical frame), ``mask`` ``(H, W)``
    bool selects pixels; pixels with NaN, infinite or non-positive depth are dropped — never mapped to the
    camera origin. ``stride`` subsamples rows and columns.
    """
    d = torch.as_tensor(np.asarray(depth), dtype=torch.float32)
    K = torch.as_tensor(np.asarray(intrinsics), dtype=torch.float32)
    T = torch.as_tensor(np.asarray(world_from_camera), dtype=torch.float32)
    if d.ndim != 2 or K.shape != (3, 3) or T.shape != (4, 4):
        raise ValueError(f"need depth (H, W), intrinsics (3, 3), pose (4, 4); got {tuple(d.shape)}, "
                         f"{tuple(K.shape)}, {tuple(T.shape)}")
    valid = torch.isfinite(d) & (d > 0)
    if mask is not None:
        m = torch.as_tensor(np.asarray(mask), dtype=torch.bool)
        if m.shape != d.shape:
            raise ValueError(f"mask {tuple(m.shape)} does not match depth {tuple(d.shape)}")
        valid &= m
    if stride > 1:
        keep = torch.zeros_like(valid)
        keep[::stride, ::stride] = True
        valid &= keep
    v, u = torch.nonzero(valid, as_tuple=True)
    z = d[v, u]
    x = (u.to(torch.float32) - K[0, 2]) / K[0, 0] * z
    y = (v.to(torch.float32) - K[1, 2]) / K[1, 1] * z
    cam = torch.stack([x, y, z], -1)
    return cam @ T[:3, :3].T + T[:3, 3]


def ground_cells(points: Tensor, spec: MapSpec, robot_xy=None, max_distance: float | None = None,
                 z_range: tuple[float, float] = (-0.05, 0.3)) -> np.ndarray:
    """``(W, H)`` bool: the map cells under ``points`` ``(N, 3)`` that are within ``max_distance`` [m] of
    ``robot_xy`` in the plane (``τ_dist`` of the paper; ``None``: no limit) and whose height lies in
    ``z_range`` (near the floor)."""
    keep = (points[:, 2] >= z_range[0]) & (points[:, 2] <= z_range[1])
    if max_distance is not None and robot_xy is not None:
        r = torch.as_tensor(np.asarray(robot_xy, dtype=np.float32)[:2])
        keep &= (points[:, :2] - r).norm(dim=-1) <= max_distance
    return spec.mark(points[keep, :2]).numpy()


def box_mask(box, height: int, width: int) -> np.ndarray:
    """``(H, W)`` bool of the pixels inside an xyxy box (inclusive)."""
    x0, y0, x1, y1 = (int(round(float(v))) for v in box)
    m = np.zeros((height, width), dtype=bool)
    m[max(0, y0):min(height, y1 + 1), max(0, x0):min(width, x1 + 1)] = True
    return m
