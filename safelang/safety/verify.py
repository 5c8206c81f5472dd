"""Adversarial closed-loop rollouts of a safety filter, judged against the exact geometry (docs/design.md,
"Safety contract"): the filter acts at its own control period with a zero-order hold, the robot moves on the
exact unicycle arc under an admissible disturbance, and contact is the robot's disc overlapping a footprint.

Nominal adversaries (what the planner asks for): ``straight`` (full speed ahead), ``random`` (uniform in the
control box, new each step), ``toward`` (full speed, steering at the nearest footprint), ``swerve`` (full speed,
full turn one way then the other, period by period: what a ramp and a delay hurt most).
Disturbances (|d_i| ≤ d_max): ``value`` (the value function's own worst case ``argmin_d ∇V·f``, re-evaluated
every sub-step), ``push`` (constant over each hold, toward the nearest footprint), ``corners`` (a random corner
of the box per hold), ``lookahead`` (the strongest: knowing the filter's action, the one of eight constant
disturbances — corners and edge midpoints of the box — that minimises the exact clearance during the hold and
the value at its end), ``delayed`` (the same, knowing the commands in the pipe too: over everything until the
filter's action has acted — the delay and the hold — from the true state and velocity).

On an imperfect base (:class:`~safelang.safety.imperfections.Imperfections`, ``world``) the robots' commands act
after the delay through the ramp (:class:`~safelang.safety.imperfections.SimulatedBase`), and the filter is
handed a pose off by the whole bound: for half the robots of each case (even rows) a bias, shifted away from the
nearest footprint and turned away from it (the filter lets the robot closer than it is); for the other half
that on even ticks and, on odd ones, moved toward the footprint by the whole step the world's error may take
between ticks (its jitter bound; twice the bound, the opposite error, for fresh noise): what test (B)'s box
must hold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import Tensor

from safelang.safety.imperfections import Imperfections, SimulatedBase, drive, next_period
from solvers.dynamics import Unicycle3D, wrap_angle

NOMINALS = ("straight", "random", "toward", "swerve")
DISTURBANCES = ("value", "push", "corners", "lookahead", "delayed")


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
    """Rolls a filter out from ``starts`` against nominal policies and disturbances (module docstring).

    Args:
        filter_: a :class:`~safelang.safety.filter.SafetyFilter` (its ``dt`` is the hold).
        footprints: the exact failure set F* (objects with ``distance`` and ``nearest``).
        radius: the robot radius [m].
        substeps: integration sub-steps per hold at which clearance is measured.
        world: the base the robots really have (default: what the filter assumes, else the ideal robot).
    """

    def __init__(self, filter_, footprints: Sequence, radius: float, substeps: int = 10, seed: int = 0,
                 world: Imperfections | None = None) -> None:
        self.filter, self.footprints, self.radius, self.substeps = filter_, list(footprints), float(radius), substeps
        self.dyn: Unicycle3D = filter_.dynamics
        self.dt = filter_.dt
        self.world = getattr(filter_, "imperfections", Imperfections()) if world is None else world
        self.base = SimulatedBase(self.world, self.dt, (self.dyn.v_min, self.dyn.v_max), self.dyn.w_max, substeps=1)
        self.rng = np.random.default_rng(seed)
        self._times = [self.dt * (j + 1) / substeps for j in range(substeps)]
        d = self.dyn.d_max
        self._pushes = torch.tensor([[sx * d, sy * d] for sx in (-1, 0, 1) for sy in (-1, 0, 1) if sx or sy],
                                    dtype=torch.float64)

    def nominal(self, kind: str, pose: Tensor, step: int = 0) -> Tensor:
        lo, hi = self.dyn.control_lo, self.dyn.control_hi
        n = len(pose)
        if kind == "straight":
            return torch.stack([hi[0].expand(n), torch.zeros(n, dtype=torch.float64)], -1)
        if kind == "random":
            return lo + (hi - lo) * torch.as_tensor(self.rng.uniform(size=(n, 2)))
        if kind == "toward":
            heading = self._bearing(pose)
            w = (2.0 * wrap_angle(heading - pose[:, 2])).clamp(lo[1], hi[1])
            return torch.stack([hi[0].expand(n), w], -1)
        if kind == "swerve":
            return torch.stack([hi[0].expand(n), (hi[1] if step % 2 else lo[1]).expand(n)], -1)
        _known(kind, NOMINALS, "nominal adversary")

    def _bearing(self, pose: Tensor) -> Tensor:
        """The direction [rad] from each pose to its nearest footprint point."""
        q = nearest_point(pose[:, :2].numpy(), self.footprints)
        return torch.as_tensor(np.arctan2(q[:, 1] - pose[:, 1].numpy(), q[:, 0] - pose[:, 0].numpy()))

    def measured(self, pose: Tensor, step: int = 0) -> Tensor:
        """The pose the filter is handed at tick ``step``: the true one off by the world's pose error bound —
        away from the nearest footprint and turned away from it, on odd rows toward it on odd ticks (module
        docstring)."""
        w = self.world
        p, q = w.pose_error_m, w.heading_error_rad
        if p == 0 and q == 0:
            return pose
        bearing = self._bearing(pose)
        sign = torch.ones(len(pose), dtype=pose.dtype)
        if step % 2:
            sign[1::2] = -1.0
        # the alternating rows swing by the whole step the world allows between ticks, about a bias that keeps
        # the error within its bound (no bias for fresh noise: ±p)
        shift = (p - w.pose_step / 2) + sign * w.pose_step / 2                   # [m] away from the footprint
        turn = (q - w.heading_step / 2) + sign * w.heading_step / 2              # [rad] away from facing it
        away = -shift[:, None] * torch.stack([torch.cos(bearing), torch.sin(bearing)], -1)
        heading = pose[:, 2] - turn * torch.sign(wrap_angle(bearing - pose[:, 2]))
        return torch.cat([pose[:, :2] + away, wrap_angle(heading[:, None])], -1)

    def _toward(self, pose: Tensor) -> Tensor:
        u = torch.as_tensor(nearest_point(pose[:, :2].numpy(), self.footprints)) - pose[:, :2]
        scale = u.abs().amax(-1, keepdim=True).clamp(min=1e-12)
        return self.dyn.d_max * u / scale

    def _clearance(self, xy: Tensor) -> np.ndarray:
        return clearance(xy.numpy(), self.footprints, self.radius)

    def _advance(self, pose: Tensor, action: Tensor, d: Tensor | None, feedback: Tensor | None = None
                 ) -> tuple[Tensor, np.ndarray]:
        """Drive one hold (through the world's pipe and ramp) in sub-steps under the constant disturbance ``d``
        ``(B, 2)``; the robots in ``feedback`` (bool ``(B,)``; all when ``d`` is ``None``) get the value's
        worst case instead, re-evaluated every sub-step. Returns the end poses and the minimum clearances."""
        if self.base.velocity.shape[0] != len(pose):
            self.base.reset(len(pose))
        kin = self.base.advance(pose, action, self._times)                     # (B, J, 3), no disturbance
        if d is None:
            d, feedback = torch.zeros(len(pose), 2, dtype=torch.float64), torch.ones(len(pose), dtype=torch.bool)
        h = self.dt / self.substeps
        pushed = torch.zeros(len(pose), 2, dtype=torch.float64)                # ∫d so far
        worst = np.full(len(pose), np.inf)
        before = torch.cat([pose[:, None], kin[:, :-1]], 1)                      # each sub-step's start
        for j in range(self.substeps):
            step = d.clone()
            if feedback is not None and feedback.any():
                now = before[feedback, j].clone()
                now[:, :2] += pushed[feedback]
                grad = torch.nan_to_num(self.filter.backend.gradient(now.float())).double()
                step[feedback] = self.dyn.optimal_disturbance(now, grad)
            pushed = pushed + h * step
            worst = np.minimum(worst, self._clearance(kin[:, j, :2] + pushed))
        end = torch.cat([kin[:, -1, :2] + pushed, kin[:, -1, 2:]], -1)
        return end, worst

    def _lookahead(self, pose: Tensor, action: Tensor, delayed: bool = False, rows: Tensor | None = None) -> Tensor:
        """The constant disturbance (of eight) that hurts most — over this hold, or (``delayed``) over the
        delay and the hold, until ``action`` has acted: the lowest of the exact clearance on the way and the
        value at the end. ``rows``: which robots of the world's batch ``pose`` are (default: all of them)."""
        if rows is None and self.base.velocity.shape[0] != len(pose):
            self.base.reset(len(pose))
        pending, velocity = (self.base.pending, self.base.velocity) if rows is None else \
            (self.base.pending[rows], self.base.velocity[rows])
        m, first = self.base.pipe
        queue = torch.cat([pending, action.to(pose)[:, None, :]], 1)                          # (B, m + 1, 2)
        spans = [first] + [self.dt] * m if delayed and m else next_period(self.base.pipe, self.dt)
        times = [sum(spans) * (j + 1) / self.substeps for j in range(self.substeps)]
        kin = drive(pose, velocity, queue[:, :len(spans)], spans, times, self.world.accel(pose))[0]
        t = torch.tensor(times, dtype=torch.float64)
        n, k = len(pose), len(self._pushes)
        xy = kin[:, None, :, :2] + t[None, None, :, None] * self._pushes[None, :, None, :]      # (B, 8, J, 2)
        worst = self._clearance(xy).min(-1)                                                   # (B, 8)
        end = torch.cat([xy[:, :, -1], kin[:, None, -1, 2:].expand(n, k, 1)], -1)
        v = self.filter.backend.value(end.float()).double().numpy()
        score = np.minimum(worst, np.nan_to_num(v, nan=-np.inf))
        return self._pushes[score.argmin(1)]

    def run(self, starts: Tensor, nominal: str, disturbance: str, steps: int) -> RolloutStats:
        """``steps`` holds from each of ``starts`` ``(B, 3)`` against one nominal and one disturbance."""
        return self.run_cases(starts, [nominal], [disturbance], steps)[(nominal, disturbance)]

    def run_cases(self, starts: Tensor, nominals: Sequence[str], disturbances: Sequence[str], steps: int
                  ) -> dict[tuple[str, str], RolloutStats]:
        """Every (nominal, disturbance) case from each of ``starts`` ``(R, 3)``, ``steps`` holds each, as one
        batch of robots (one filter call per period); the filter's command history is reset first."""
        for kind in disturbances:
            _known(kind, DISTURBANCES, "disturbance")
        for kind in nominals:
            _known(kind, NOMINALS, "nominal adversary")
        cases = [(nk, dk) for nk in nominals for dk in disturbances]
        r = len(starts)
        pose = starts.double().repeat(len(cases), 1)
        group = torch.arange(len(cases)).repeat_interleave(r)
        lo, hi = self.dyn.control_lo, self.dyn.control_hi
        worst = self._clearance(pose[:, :2])
        active = np.zeros(len(pose))
        if hasattr(self.filter, "reset"):
            self.filter.reset()
        self.base.reset(len(pose))
        for step in range(steps):
            a_nom = torch.zeros(len(pose), 2, dtype=torch.float64)
            for kind in nominals:
                rows = torch.cat([(group == c).nonzero()[:, 0] for c, case in enumerate(cases) if case[0] == kind])
                a_nom[rows] = self.nominal(kind, pose[rows], step)
            decision = self.filter(self.measured(pose, step).float(), a_nom.float())
            action = torch.maximum(torch.minimum(decision.action.double(), hi), lo)
            active += decision.active.numpy().astype(float)
            d = torch.zeros(len(pose), 2, dtype=torch.float64)
            feedback = torch.zeros(len(pose), dtype=torch.bool)
            for c, (_, kind) in enumerate(cases):
                rows = (group == c).nonzero()[:, 0]
                if kind == "value":
                    feedback[rows] = True
                elif kind == "push":
                    d[rows] = self._toward(pose[rows])
                elif kind == "corners":
                    d[rows] = self.dyn.d_max * torch.as_tensor(self.rng.choice([-1.0, 1.0], size=(len(rows), 2)))
                else:
                    d[rows] = self._lookahead(pose[rows], action[rows], kind == "delayed", rows)
            pose, w = self._advance(pose, action, d, feedback)
            worst = np.minimum(worst, w)
        out = {}
        for c, case in enumerate(cases):
            rows = (group == c).numpy()
            out[case] = RolloutStats(r, int((worst[rows] < 0).sum()), float(worst[rows].min()),
                                     float(active[rows].sum()) / (steps * r))
        return out


@dataclass
class WitnessStats:
    """How the brake fared as the derived level's witness (:func:`brake_witness`)."""

    states: int              # sampled states with V just above the level
    hold_fails: int          # states whose brake fails (A) on its hold (the derived level rules this out)
    tail_fails: int          # ... on its hold or its brake tail (a base with acceleration limits)
    worst_slack: float       # m: the smallest (A) bound of the brake, hold and tail, less the threshold


def brake_witness(filter_, samples: int, band: float, generator: torch.Generator | None = None,
                  under: float = 0.0, speed: float | None = None) -> WitnessStats:
    """Sample the claim the sound level is derived for (:func:`~safelang.safety.filter.brake_level`): where the
    prediction of the state at which the next command acts has ``V`` above the level for its executed velocity,
    the brake passes (A) there.

    Predicted states uniform on the filter's value grid, the executed velocity at ``speed`` [m/s] (default: the
    top speed) with a uniform turn rate, ``V`` in ``(level − under, level − under + band)`` [m] (``under > 0``:
    below the derived level, where the claim may fail); the measured pose where the delay drove from, the brake
    the filter's fallback command. (That test (B) holds every place the prediction can land is
    :meth:`~safelang.safety.filter.HoldCheck.successor_box`'s claim, tested on its own.)"""
    backend, check, dyn, imp = filter_.backend, filter_.check, filter_.dynamics, filter_.imperfections
    grid = backend.grid
    lo, hi = torch.tensor(grid.lo, dtype=torch.float32), torch.tensor(grid.hi, dtype=torch.float32)
    s = lo + (hi - lo) * torch.rand(samples, 3, generator=generator)
    w = torch.stack([torch.full((samples,), dyn.v_max if speed is None else speed), dyn.w_max * (2 * torch.rand(samples, generator=generator) - 1)], -1)
    level = torch.full((samples,), filter_.level)
    if check.ramped:
        level = torch.maximum(level, check.level_at(w))
    v = backend.value(s) - level + under
    keep = (v > 0) & (v < band)
    predicted, w = s[keep], w[keep]
    n = len(predicted)
    brake = filter_.fallback().expand(n, 1, 2)
    origin = predicted.clone()          # the measured pose the delay drove from
    origin[:, :2] -= imp.delay_s * w[:, 0:1] * torch.stack([torch.cos(predicted[:, 2]), torch.sin(predicted[:, 2])], -1)
    arc = check.arc(predicted, brake, w)
    hold = check.contact(backend.margin, arc, origin)[:, 0]
    contact = hold          # the brake the level is derived for: straight, its own tail (not the turning ones)
    if check.tail_periods:
        contact = torch.minimum(hold, check.brake_tail(backend.margin, arc, brake, w, origin, check.brakes()[:1])[:, 0])
    worst = float((contact - filter_.threshold).min()) if n else math.inf
    return WitnessStats(n, int((hold <= filter_.threshold).sum()), int((contact <= filter_.threshold).sum()), worst)


def _known(kind: str, options: Sequence[str], what: str) -> None:
    if kind not in options:
        raise ValueError(f"{what} {kind!r}: choose from {options}")
