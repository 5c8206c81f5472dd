"""Adversarial closed-loop rollouts of a safety filter, judged against the exact geometry (docs/design.md,
"Safety contract"): the filter acts at its own control period with a zero-order hold, the robot moves on the
exact unicycle arc under an admissible disturbance, and contact is the robot's disc overlapping a footprint.

Nominal adversaries (what the planner asks for): ``straight`` (full speed ahead), ``random`` (uniform in the
control box, new each step), ``toward`` (full speed, steering at the nearest footprint).
Disturbances (|d_i| ≤ d_max): ``value`` (the value function's own worst case ``argmin_d ∇V·f``, re-evaluated
every sub-step), ``push`` (constant over each hold, toward the nearest footprint), ``corners`` (a random corner
of the box per hold), ``lookahead`` (the strongest: knowing the filter's action, the one of eight constant
disturbances — corners and edge midpoints of the box — that minimises the exact clearance during the hold and
the value at its end).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from solvers.dynamics import Unicycle3D, wrap_angle

NOMINALS = ("straight", "random", "toward")
DISTURBANCES = ("value", "push", "corners", "lookahead")


def clearance(xy: np.ndarray, footprints: Sequence, radius: float) -> np.ndarray:
    """Exact clearance ``(...)`` [m] of a disc of ``radius`` at ``xy`` ``(..., 2)`` to the footprints
    (objects with ``distance``); negative when the disc overlaps one."""
    return np.min(np.stack([fp.distance(xy) for fp in footprints]), 0) - radius


def nearest_point(xy: np.ndarray, footprints: Sequence) -> np.ndarray:
    """The nearest footprint point ``(..., 2)`` to each of ``xy`` ``(..., 2)`` (objects with ``nearest``)."""
    points = np.stack([fp.nearest(xy) for fp in footprints])              # (F, ..., 2)
    dist = np.linalg.norm(points - xy, axis=-1)
    return np.take_along_axis(points, dist.argmin(0)[None, ..., None], 0)[0]


@dataclass
class RolloutStats:
    """One case: how many ``rollouts``, how many ``entries`` into the failure set, the ``worst_clearance`` [m]
    over all of them (negative = depth of the deepest entry) and the filter-active share of all steps."""

    rollouts: int
    entries: int
    worst_clearance: float
    active_share: float


def safe_starts(filter_, footprints: Sequence, radius: float, lo: Sequence[float], hi: Sequence[float], n: int,
                seed: int = 0) -> Tensor:
    """``n`` states ``(n, 3)`` drawn uniformly in ``[lo, hi]`` (x, y) × headings that the filter calls safe
    (``V > level``) and whose disc is clear of every footprint."""
    rng = np.random.default_rng(seed)
    found: list[np.ndarray] = []
    for _ in range(200):
        s = rng.uniform([lo[0], lo[1], -math.pi], [hi[0], hi[1], math.pi], size=(max(256, 4 * n), 3))
        v = filter_.backend.value(torch.tensor(s, dtype=torch.float32)).numpy()
        found.extend(s[(v > filter_.level) & (clearance(s[:, :2], footprints, radius) > 0)])
        if len(found) >= n:
            return torch.tensor(np.array(found[:n]), dtype=torch.float64)
    raise ValueError(f"found only {len(found)} of {n} states the filter calls safe in {lo}..{hi}")


class Adversary:
    """Rolls a filter out from ``starts`` against one nominal policy and one disturbance (module docstring).

    Args:
        filter_: a :class:`~safelang.safety.filter.SafetyFilter` (its ``dt`` is the hold).
        footprints: the exact failure set F* (objects with ``distance`` and ``nearest``).
        radius: the robot radius [m].
        substeps: integration sub-steps per hold at which clearance is measured.
    """

    def __init__(self, filter_, footprints: Sequence, radius: float, substeps: int = 10, seed: int = 0) -> None:
        self.filter, self.footprints, self.radius, self.substeps = filter_, list(footprints), float(radius), substeps
        self.dyn: Unicycle3D = filter_.dynamics
        self.dt = filter_.dt
        self.rng = np.random.default_rng(seed)
        d = self.dyn.d_max
        self._pushes = torch.tensor([[sx * d, sy * d] for sx in (-1, 0, 1) for sy in (-1, 0, 1) if sx or sy],
                                    dtype=torch.float64)

    def nominal(self, kind: str, pose: Tensor) -> Tensor:
        lo, hi = self.dyn.control_lo, self.dyn.control_hi
        n = len(pose)
        if kind == "straight":
            return torch.stack([hi[0].expand(n), torch.zeros(n, dtype=torch.float64)], -1)
        if kind == "random":
            return lo + (hi - lo) * torch.as_tensor(self.rng.uniform(size=(n, 2)))
        if kind == "toward":
            q = nearest_point(pose[:, :2].numpy(), self.footprints)
            heading = torch.as_tensor(np.arctan2(q[:, 1] - pose[:, 1].numpy(), q[:, 0] - pose[:, 0].numpy()))
            w = (2.0 * wrap_angle(heading - pose[:, 2])).clamp(lo[1], hi[1])
            return torch.stack([hi[0].expand(n), w], -1)
        raise ValueError(f"nominal adversary {kind!r}: choose from {NOMINALS}")

    def _toward(self, pose: Tensor) -> Tensor:
        u = torch.as_tensor(nearest_point(pose[:, :2].numpy(), self.footprints)) - pose[:, :2]
        scale = u.abs().amax(-1, keepdim=True).clamp(min=1e-12)
        return self.dyn.d_max * u / scale

    def _advance(self, pose: Tensor, action: Tensor, d: Tensor | None) -> tuple[Tensor, np.ndarray]:
        """Integrate one hold exactly in sub-steps under the constant disturbance ``d`` (``None``: the value's
        worst case, re-evaluated every sub-step); returns the end pose and the minimum clearance."""
        h = self.dt / self.substeps
        worst = np.full(len(pose), np.inf)
        step = torch.tensor([h], dtype=torch.float64)
        feedback = d is None
        for _ in range(self.substeps):
            if feedback:
                p = torch.nan_to_num(self.filter.backend.gradient(pose.float())).double()
                d = self.dyn.optimal_disturbance(pose, p)
            pose = self.dyn.hold(pose, action, step)[:, 0]
            pose = torch.cat([pose[:, :2] + h * d, pose[:, 2:]], -1)
            worst = np.minimum(worst, clearance(pose[:, :2].numpy(), self.footprints, self.radius))
        return pose, worst

    def _lookahead(self, pose: Tensor, action: Tensor) -> Tensor:
        """The constant disturbance (of eight) that hurts most over this hold."""
        n, k = len(pose), len(self._pushes)
        rep = pose.repeat_interleave(k, 0)
        d = self._pushes.repeat(n, 1)
        end, worst = self._advance(rep, action.repeat_interleave(k, 0), d)
        v = self.filter.backend.value(end.float()).double().numpy()
        score = np.minimum(worst, np.nan_to_num(v, nan=-np.inf)).reshape(n, k)
        return self._pushes[score.argmin(1)]

    def run(self, starts: Tensor, nominal: str, disturbance: str, steps: int) -> RolloutStats:
        """``steps`` holds from each of ``starts`` ``(B, 3)``."""
        if disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance {disturbance!r}: choose from {DISTURBANCES}")
        pose = starts.double().clone()
        lo, hi = self.dyn.control_lo, self.dyn.control_hi
        worst = clearance(pose[:, :2].numpy(), self.footprints, self.radius)
        active = 0
        for _ in range(steps):
            decision = self.filter(pose.float(), self.nominal(nominal, pose).float())
            action = torch.maximum(torch.minimum(decision.action.double(), hi), lo)
            active += int(decision.active.sum())
            d = None
            if disturbance == "push":
                d = self._toward(pose)
            elif disturbance == "corners":
                d = self.dyn.d_max * torch.as_tensor(self.rng.choice([-1.0, 1.0], size=(len(pose), 2)))
            elif disturbance == "lookahead":
                d = self._lookahead(pose, action)
            pose, w = self._advance(pose, action, d)
            worst = np.minimum(worst, w)
        return RolloutStats(len(starts), int((worst < 0).sum()), float(worst.min()), active / (steps * len(starts)))
