"""Node-based Cartesian state grids, multilinear interpolation and signed-distance failure margins.

Layout (the same as hj_reachability, so results compare node for node): along a non-periodic dimension the
``n`` nodes are ``linspace(lo, hi, n)`` — both ends are nodes and ``spacing = (hi − lo)/(n − 1)``; along a
periodic dimension the nodes are ``lo + k (hi − lo)/n`` for ``k = 0..n−1`` — ``hi`` is ``lo`` again and
``spacing = (hi − lo)/n``. Arrays on the grid are indexed ``[ix, iy, iθ, ...]`` in state order.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import Tensor


class Grid:
    """A uniform grid over the box ``[lo, hi]`` with ``shape`` nodes; ``periodic_dims`` wrap around.

    Args:
        lo, hi: domain bounds per dimension (metres / radians).
        shape: number of nodes per dimension.
        periodic_dims: dimensions that wrap (the unicycle's heading, by default dimension 2).
        dtype, device: of :attr:`states` and of the tensors the grid makes.
    """

    def __init__(self, lo: Sequence[float], hi: Sequence[float], shape: Sequence[int],
                 periodic_dims: Sequence[int] = (2,), dtype: torch.dtype = torch.float32,
                 device: torch.device | str | None = None) -> None:
        lo, hi, shape = [float(v) for v in lo], [float(v) for v in hi], [int(n) for n in shape]
        if not (len(lo) == len(hi) == len(shape)):
            raise ValueError(f"lo, hi and shape need one entry per dimension, got {len(lo)}, {len(hi)}, {len(shape)}")
        periodic_dims = tuple(sorted(int(d) for d in periodic_dims if d < len(shape)))
        for d, (l, h, n) in enumerate(zip(lo, hi, shape)):
            if not h > l:
                raise ValueError(f"dimension {d}: need hi > lo, got lo={l}, hi={h}")
            if n < (1 if d in periodic_dims else 2):
                raise ValueError(f"dimension {d}: need at least 2 nodes, got {n}")
        self.lo, self.hi, self.shape = tuple(lo), tuple(hi), tuple(shape)
        self.periodic_dims = periodic_dims
        self.ndim = len(shape)
        self.spacing = tuple((h - l) / (n if d in periodic_dims else n - 1)
                             for d, (l, h, n) in enumerate(zip(lo, hi, shape)))
        self.dtype, self.device = dtype, torch.device(device) if device is not None else torch.device("cpu")

    def __repr__(self) -> str:
        return f"Grid(lo={self.lo}, hi={self.hi}, shape={self.shape}, periodic_dims={self.periodic_dims})"

    def to(self, device=None, dtype: torch.dtype | None = None) -> "Grid":
        return Grid(self.lo, self.hi, self.shape, self.periodic_dims, dtype or self.dtype, device or self.device)

    def is_periodic(self, dim: int) -> bool:
        return dim in self.periodic_dims

    def coordinates(self, dim: int) -> Tensor:
        """Node coordinates along ``dim``, ``(shape[dim],)``."""
        idx = torch.arange(self.shape[dim], dtype=torch.float64, device=self.device)
        return (self.lo[dim] + idx * self.spacing[dim]).to(self.dtype)

    @property
    def states(self) -> Tensor:
        """All node states, ``(*shape, ndim)``."""
        axes = torch.meshgrid(*[self.coordinates(d) for d in range(self.ndim)], indexing="ij")
        return torch.stack(axes, -1)

    def _tensor(self, values: Sequence[float], like: Tensor) -> Tensor:
        return torch.tensor(values, dtype=like.dtype, device=like.device)

    def position(self, s: Tensor) -> Tensor:
        """Fractional node index of states ``(..., ndim)`` (periodic dims wrapped into ``[0, n)``)."""
        pos = (s - self._tensor(self.lo, s)) / self._tensor(self.spacing, s)
        for d in self.periodic_dims:
            pos[..., d] = torch.remainder(pos[..., d], self.shape[d])
        return pos

    def contains(self, s: Tensor) -> Tensor:
        """``(...)`` bool: finite and inside ``[lo, hi]`` in every non-periodic dimension."""
        ok = torch.isfinite(s).all(-1)
        for d in range(self.ndim):
            if d not in self.periodic_dims:
                ok &= (s[..., d] >= self.lo[d]) & (s[..., d] <= self.hi[d])
        return ok

    def nearest_index(self, s: Tensor) -> Tensor:
        """Index of the nearest node ``(..., ndim)`` long, clamped into the grid."""
        pos = torch.round(self.position(torch.nan_to_num(s)))
        out = []
        for d in range(self.ndim):
            p = pos[..., d].long()
            out.append(torch.remainder(p, self.shape[d]) if d in self.periodic_dims else p.clamp(0, self.shape[d] - 1))
        return torch.stack(out, -1)

    def snap(self, s: Tensor) -> Tensor:
        """States ``(..., ndim)`` clamped into the domain (periodic dims wrapped) — for best-effort queries."""
        out = s.clone()
        for d in range(self.ndim):
            if d in self.periodic_dims:
                period = self.hi[d] - self.lo[d]
                out[..., d] = self.lo[d] + torch.remainder(s[..., d] - self.lo[d], period)
            else:
                out[..., d] = s[..., d].clamp(self.lo[d], self.hi[d])
        return out

    def stencil(self, s: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Multilinear interpolation stencils of states ``(..., ndim)``: flat node indices ``(P, 2^ndim)``,
        weights ``(P, 2^ndim)`` and ``inside`` ``(P,)`` (``P`` = the batch size). ``values.reshape(-1)[index]``
        times the weights, summed, interpolates; reusing a stencil makes repeated lookups at fixed states cheap."""
        flat_s = s.reshape(-1, self.ndim)
        inside = self.contains(flat_s)
        pos = self.position(torch.nan_to_num(flat_s))
        index = weight = None
        for d in range(self.ndim):          # corner bit d of the flat corner number selects lower/upper in dim d
            i0 = torch.floor(pos[:, d])
            if d not in self.periodic_dims:
                i0 = i0.clamp(0, self.shape[d] - 2)
            frac = (pos[:, d] - i0).clamp(0.0, 1.0)
            pair = torch.stack([i0.long(), i0.long() + 1], -1)                       # (P, 2)
            if d in self.periodic_dims:
                pair = torch.remainder(pair, self.shape[d])
            pair = pair * math.prod(self.shape[d + 1:])
            w = torch.stack([1.0 - frac, frac], -1)
            if index is None:
                index, weight = pair, w
            else:
                index = (pair[:, :, None] + index[:, None, :]).flatten(1)
                weight = (w[:, :, None] * weight[:, None, :]).flatten(1)
        return index, weight, inside

    def interpolate(self, values: Tensor, s: Tensor, outside: float = float("nan")) -> Tensor:
        """Multilinear interpolation of grid ``values`` ``(*shape, *extra)`` at states ``(..., ndim)``.

        Returns ``(..., *extra)``. Periodic dimensions wrap; states outside ``[lo, hi]`` in a non-periodic
        dimension, or with a NaN component, get ``outside``.
        """
        if tuple(values.shape[:self.ndim]) != self.shape:
            raise ValueError(f"values of shape {tuple(values.shape)} do not start with the grid shape {self.shape}")
        s = s.to(values.dtype)
        batch, extra = s.shape[:-1], values.shape[self.ndim:]
        if self.ndim in (2, 3) and values.is_floating_point() and not torch.compiler.is_compiling():
            return self._sampled(values, s, outside).reshape(tuple(batch) + tuple(extra))
        index, weight, inside = self.stencil(s)
        table = values.reshape(-1, *extra)
        pad = (1,) * len(extra)
        out = (table[index] * weight.reshape(*weight.shape, *pad)).sum(1)
        out = torch.where(inside.reshape(-1, *pad), out, torch.full_like(out, outside))
        return out.reshape(tuple(batch) + tuple(extra))

    def _sampled(self, values: Tensor, s: Tensor, outside: float) -> Tensor:
        """:meth:`interpolate` on a 2D or 3D grid as one ``grid_sample`` kernel over every extra channel
        (the stencil's index and weight tensors cost 5× the look-up on the CPU): returns ``(P, *extra)``. A
        periodic dimension gets its first node appended as the ``n + 1``-th, so the kernel wraps as the
        stencil does."""
        flat = s.reshape(-1, self.ndim)
        inside = self.contains(flat)
        pos = self.position(torch.nan_to_num(flat))
        table = values.reshape(*self.shape, -1).movedim(-1, 0)             # (C, *shape)
        unit = []
        for d, n in enumerate(self.shape):
            if d in self.periodic_dims:
                table = torch.cat([table, table.narrow(d + 1, 0, 1)], d + 1)
                span = n
            else:
                span = n - 1
            unit.append(pos[:, d] * (2.0 / span) - 1.0)
        # grid_sample's last coordinate indexes the table's last dimension; NaN (an infinite state) goes to a node
        coords = torch.stack(unit[::-1], -1).nan_to_num_(0.0).clamp_(-1.0, 1.0)
        coords = coords.reshape(1, *(1,) * (self.ndim - 1), -1, self.ndim)
        out = torch.nn.functional.grid_sample(table[None], coords, mode="bilinear", padding_mode="border",
                                              align_corners=True).reshape(table.shape[0], -1).T    # (P, C)
        out = torch.where(inside[:, None], out, torch.full_like(out, outside))
        return out.reshape(-1, *values.shape[self.ndim:])

    def shifted(self, values: Tensor, offset: Sequence[float], outside: float = float("-inf")) -> Tensor:
        """Grid ``values`` ``shape`` interpolated (multilinear) at every node moved by the same ``offset``
        ``(ndim,)`` [state units]: :meth:`interpolate` at ``states + offset``, as one weighted sum of ``2^ndim``
        shifted copies (no per-node stencil). Periodic dimensions wrap; past the last node of another, ``outside``."""
        if tuple(values.shape) != self.shape:
            raise ValueError(f"values of shape {tuple(values.shape)} are not on the grid {self.shape}")
        cells = [float(o) / h for o, h in zip(offset, self.spacing)]
        out = None
        for corner in range(2 ** self.ndim):
            part, weight = values, 1.0
            for d, c in enumerate(cells):
                upper = corner >> d & 1
                w = c - math.floor(c) if upper else 1.0 - (c - math.floor(c))
                if w == 0.0:
                    break
                part, weight = self._roll(part, math.floor(c) + upper, d, outside), weight * w
            else:
                out = part * weight if out is None else out + part * weight
        return out

    def _roll(self, values: Tensor, n: int, dim: int, outside: float) -> Tensor:
        """``values`` read ``n`` nodes further along ``dim`` (``out[i] = values[i + n]``): wrapped in a periodic
        dimension, ``outside`` past the end in another."""
        if dim in self.periodic_dims:
            return torch.roll(values, -n, dim)
        size = values.shape[dim]
        if n == 0:
            return values
        if abs(n) >= size:
            return torch.full_like(values, outside)
        fill = torch.full_like(values.narrow(dim, 0, abs(n)), outside)
        kept = values.narrow(dim, n, size - n) if n > 0 else values.narrow(dim, 0, size + n)
        return torch.cat([kept, fill] if n > 0 else [fill, kept], dim)


def signed_distance(occupied: np.ndarray | Tensor, grid: Grid, robot_radius: float = 0.0,
                    outside_is_failure: bool = True, subcells: int = 1) -> Tensor:
    """Failure margin ``g`` [m] on the grid's first two dimensions from a boolean occupancy grid.

    ``occupied`` is ``(nx, ny)`` in state order (``[ix, iy]``), one value per grid node. The margin is the
    exact Euclidean signed distance to the boundary of the occupied set — which lies half a cell from an
    occupied node towards its free neighbour — positive outside, negative inside, minus ``robot_radius``
    (so ``g ≤ 0`` where the robot's disc would touch an obstacle). With ``outside_is_failure`` the region
    beyond the grid's ``[lo, hi]`` box counts as occupied too. With ``subcells`` ``k`` (odd) ``occupied`` is
    ``(k·nx, k·ny)``: each node's cell cut into ``k × k`` sub-cells, the node at the centre of the middle one,
    and the occupied set is the union of the occupied sub-cells' squares. Returns ``(nx, ny)`` in the grid's
    dtype.
    """
    import cv2  # imported here: only margins need it

    occ = occupied.detach().cpu().numpy() if isinstance(occupied, Tensor) else np.asarray(occupied)
    occ = occ.astype(bool)
    k = int(subcells)
    if k < 1 or k % 2 == 0:
        raise ValueError(f"subcells must be an odd number >= 1, got {subcells!r}")
    if occ.shape != (grid.shape[0] * k, grid.shape[1] * k):
        raise ValueError(f"occupancy of shape {occ.shape} does not match the grid's {grid.shape[:2]}"
                         + (f" cut into {k}x{k} sub-cells" if k > 1 else ""))
    hx, hy = grid.spacing[:2]
    if not math.isclose(hx, hy, rel_tol=1e-6):
        raise ValueError(f"signed_distance needs square cells, got spacing {hx} x {hy}")
    hx = hx / k
    free = (~occ).astype(np.uint8)
    big = float(np.hypot(*occ.shape)) * hx
    ipp = cv2.ipp.useIPP()
    cv2.ipp.setUseIPP(False)        # IPP's transform depends on the buffer's alignment in the last bit
    try:
        dist_to_occ = (cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64) * hx
                       if occ.any() else np.full(occ.shape, big))
        dist_to_free = (cv2.distanceTransform(occ.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
                        .astype(np.float64) * hx if (~occ).any() else np.full(occ.shape, big))
    finally:
        cv2.ipp.setUseIPP(ipp)
    sd = np.where(occ, -(dist_to_free - 0.5 * hx), dist_to_occ - 0.5 * hx)[k // 2::k, k // 2::k]
    if outside_is_failure:
        x = np.linspace(grid.lo[0], grid.hi[0], grid.shape[0])[:, None]
        y = np.linspace(grid.lo[1], grid.hi[1], grid.shape[1])[None, :]
        to_edge = np.minimum(np.minimum(x - grid.lo[0], grid.hi[0] - x), np.minimum(y - grid.lo[1], grid.hi[1] - y))
        sd = np.minimum(sd, to_edge)
    return torch.as_tensor(sd - robot_radius, dtype=grid.dtype, device=grid.device)


def broadcast_margin(margin: Tensor, grid: Grid) -> Tensor:
    """A margin given on the first ``k`` grid dimensions, ``(n_0, .., n_{k-1})``, repeated over the rest."""
    if tuple(margin.shape) == grid.shape:
        return margin
    k = margin.ndim
    if tuple(margin.shape) != grid.shape[:k]:
        raise ValueError(f"margin of shape {tuple(margin.shape)} fits neither the grid {grid.shape} nor its "
                         f"leading dimensions")
    return margin.reshape(*margin.shape, *([1] * (grid.ndim - k))).expand(grid.shape)
