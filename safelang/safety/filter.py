"""The least-restrictive safety filter as the robot runs it: sampled data, zero-order hold, any disturbance.

The paper's law (Eq. 5) is continuous-time: the nominal action while ``V(s) > ε``, else
``argmax_a min_d ∇V·f``. On a robot the action is held for a control period ``dt`` (0.1 s at 10 Hz — up to
0.11 m of motion), and ``V`` lives on a raster, so that law leaks. This filter certifies the *held* action:

(A) **contact-free hold.** The exact arc of ``a`` held for ``dt`` is sampled at ``substeps`` times ``t_j``. Any
    admissible disturbance moves the state by a vector in the box ``reach(t_j)`` (exactly, for the unicycle),
    and the exact clearance is 1-Lipschitz, so ``g(arc(t_j)) − ‖reach(t_j)‖₂ − e`` bounds the clearance of
    every possible state at ``t_j`` from below, where ``e`` is the margin's :func:`discretisation_error`.
    Requiring this to exceed the motion between samples, ``(v_max + ‖d‖) dt / (2 · substeps)``, proves that
    the robot's disc does not touch the failure set at any time of the hold.
(B) **stays called safe.** The value at the four corners of the successor's disturbance box exceeds ``level``.

The nominal action is applied when it passes (A) and (B) — the filter stays least-restrictive. Otherwise,
over a lattice of admissible actions plus the continuous optimum ``argmax_a min_d ∇V·f`` and the fallback:

* ``switch`` (the paper's law, sampled): the action passing (A) with the highest worst-case successor value;
* ``closest`` (smoother): the action nearest the nominal one that passes (A) and keeps the successor
  ``reserve`` above the level (riding the level exactly leaves no room for the value's interpolation error
  between grid nodes), else as ``switch``.

If no action passes (A) on the rim of F̂ (closer than the contact threshold), the action with the best
worst-case successor value is applied. Inside F̂ — a constraint that arrived too late — the filter takes the
fastest way out it knows (:mod:`safelang.safety.exit`: the first
action of the held-action plan that soonest brings the margin in force above the contact threshold, at the
speed that leaves fastest; the planner's own action where it leaves as soon); where nothing is finite (no value function yet, a NaN state, a state off the
grid) it applies :meth:`SafetyFilter.fallback`.

:func:`minimum_level` is the smallest ``level`` for which (A) is always satisfiable from a state the filter
calls safe (``V > level``) by the slowest straight action; configs below it are rejected at start-up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from safelang.safety.exit import ExitPlanner
from solvers.dynamics import Unicycle3D


def discretisation_error(resolution: float, radius: float) -> float:
    """How much the interpolated raster margin can overstate the exact clearance [m].

    The margin on cell-centred nodes is the distance to the nearest occupied cell centre minus half a cell
    minus the robot radius. With the conservative raster (every cell a footprint touches,
    :func:`safelang.maps.rasterize`) that exceeds the exact clearance by at most ``h(√2 − 1)/2``; bilinear
    interpolation of a distance to points at least ``ρ = r + h/2 − h/√2`` away overstates it by at most
    ``h² / (4ρ)`` (the cone's Hessian trace is ``1/ρ``). Both bounds are tight at a footprint corner.
    """
    h, r = float(resolution), float(radius)
    rho = r + h / 2 - h / math.sqrt(2)
    if rho <= 0:
        raise ValueError(f"robot radius {r} m is too small for {h} m cells: the margin's interpolation error is "
                         f"unbounded; use cells finer than {r / (1 / math.sqrt(2) - 0.5):.3f} m")
    return h * (math.sqrt(2) - 1) / 2 + h * h / (4 * rho)


def _speed_bounds(dynamics: Unicycle3D, dt: float) -> tuple[float, float, float]:
    """(slowest speed, fastest speed, disturbance displacement per period ‖reach(dt)‖₂ / dt) [m/s]."""
    slow = min(abs(dynamics.v_min), abs(dynamics.v_max)) if dynamics.v_min * dynamics.v_max > 0 else 0.0
    fast = max(abs(dynamics.v_min), abs(dynamics.v_max))
    return slow, fast, math.hypot(*dynamics.disturbance_reach(dt)) / dt


def contact_threshold(dynamics: Unicycle3D, dt: float, substeps: int, margin_error: float) -> float:
    """The bound (A) must exceed [m]: the margin error plus half the largest motion between two samples."""
    _, fast, dist = _speed_bounds(dynamics, dt)
    return margin_error + (fast + dist) * dt / (2 * substeps)


def minimum_level(dynamics: Unicycle3D, dt: float, substeps: int, margin_error: float) -> float:
    """The smallest sound ``level`` [m]: from any state with ``V > level`` (so ``g > level``) the slowest
    straight action passes (A). The interpolated margin is √2-Lipschitz, hence the √2 on the motion."""
    slow, _, dist = _speed_bounds(dynamics, dt)
    return contact_threshold(dynamics, dt, substeps, margin_error) + (math.sqrt(2) * slow + dist) * dt


class HoldCheck:
    """The two tests of a held action (module docstring), independent of where ``g`` and ``V`` come from.

    Args:
        dynamics: the model (:class:`~solvers.dynamics.Unicycle3D`: ``hold`` and ``disturbance_reach``).
        dt: the control period the action is held for [s].
        substeps: samples of each held arc for test (A).
        margin_error: the margin's :func:`discretisation_error` [m].
    """

    def __init__(self, dynamics: Unicycle3D, dt: float, substeps: int = 8, margin_error: float = 0.0) -> None:
        if not dt > 0 or substeps < 1:
            raise ValueError(f"a held action needs dt > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")
        self.dynamics, self.dt = dynamics, float(dt)
        self.threshold = contact_threshold(dynamics, dt, substeps, margin_error)
        self.minimum_level = minimum_level(dynamics, dt, substeps, margin_error)
        self.times = dt * torch.arange(1, substeps + 1, dtype=torch.float32) / substeps
        self._reach = torch.tensor([math.hypot(*dynamics.disturbance_reach(float(t))) for t in self.times])
        rx, ry, _ = dynamics.disturbance_reach(dt)
        self.corners = torch.tensor([[sx * rx, sy * ry, 0.0] for sx in (-1, 1) for sy in (-1, 1)])

    def arc(self, s: Tensor, actions: Tensor) -> Tensor:
        """The held arcs ``(B, C, J, 3)`` of actions ``(B, C, 2)`` from states ``(B, 3)`` at the sample times
        (the last one is the successor, at ``dt``)."""
        return self.dynamics.hold(s[:, None, :].expand(*actions.shape[:-1], s.shape[-1]), actions,
                                  self.times.to(s))

    def contact(self, margin, arc: Tensor) -> Tensor:
        """Test (A)'s bound ``(B, C)`` [m] on held arcs: the smallest ``g(arc(t_j)) − ‖reach(t_j)‖`` over the
        hold (compare with :attr:`threshold`); NaN is ``-inf``."""
        return _no_nan((margin(arc) - self._reach.to(arc)).amin(-1))

    def successor(self, value, arc: Tensor) -> Tensor:
        """Test (B)'s bound ``(B, C)`` [m] on held arcs: the smallest value at the corners of the successor's
        disturbance box (compare with the level); NaN is ``-inf``."""
        return _no_nan(value(arc[..., -1, None, :] + self.corners.to(arc)).amin(-1))

    def bang_bang_actions(self) -> Tensor:
        """``(6, 2)``: slowest and fastest speed × full left, straight, full right."""
        lo, hi = self.dynamics.control_lo.float(), self.dynamics.control_hi.float()
        return torch.tensor([[v, w] for v in (float(lo[0]), float(hi[0])) for w in (float(lo[1]), 0.0, float(hi[1]))])


def _no_nan(x: Tensor) -> Tensor:
    return torch.nan_to_num(x, nan=float("-inf"), neginf=float("-inf"))


@dataclass
class FilterDecision:
    action: Tensor          # (..., m) the action to apply
    active: Tensor          # (...) bool: the filter overrode the nominal action
    value: Tensor           # (...) V(s) (-inf off the grid or before any value exists)


MODES = ("switch", "closest")        # see the module docstring


class SafetyFilter:
    """Shields a nominal action with a value backend (``ready``, ``value``, ``margin``, ``gradient``).

    Args:
        backend: the value function source; ``margin(s)`` is the interpolated failure margin in force.
        dynamics: the model (:class:`~solvers.dynamics.Unicycle3D`: ``hold`` and ``disturbance_reach``).
        level: ``V`` must stay above this at every successor [m]; at least :func:`minimum_level`.
        mode: ``'switch'`` or ``'closest'`` (see the module docstring).
        dt: the control period the action is held for [s].
        margin_error: the margin's :func:`discretisation_error` [m].
        candidates: lattice values per control dimension searched when the nominal action is rejected.
        substeps: samples of each held arc for test (A).
        reserve: how far above the level ``closest`` keeps the successor when it can [m].
    """

    def __init__(self, backend, dynamics: Unicycle3D, level: float = 0.1, mode: str = "switch", dt: float = 0.1,
                 margin_error: float = 0.0, candidates: int = 11, substeps: int = 8, reserve: float = 0.02) -> None:
        if mode not in MODES:
            raise ValueError(f"filter mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.backend, self.dynamics, self.level, self.mode, self.dt = backend, dynamics, float(level), mode, float(dt)
        self.reserve = float(reserve)
        self.check = HoldCheck(dynamics, dt, substeps, margin_error)
        self.threshold, self.minimum_level = self.check.threshold, self.check.minimum_level
        if self.level < self.minimum_level:
            raise ValueError(f"filter level {self.level:.3f} m is below the sound minimum {self.minimum_level:.3f} m "
                             f"for dt={dt} s and a margin error of {margin_error:.3f} m")
        lo, hi = dynamics.control_lo.float(), dynamics.control_hi.float()
        axes = [torch.linspace(float(l), float(h), candidates) for l, h in zip(lo, hi)]
        self._lattice = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
        self.exit = ExitPlanner(dynamics, dt)

    def fallback(self) -> Tensor:
        """The most conservative action when nothing is known: the admissible action nearest zero (the
        slowest speed, forward or reverse, and no turn)."""
        lo, hi = self.dynamics.control_lo.float(), self.dynamics.control_hi.float()
        return torch.maximum(torch.minimum(torch.zeros_like(lo), hi), lo)

    def certify(self, s: Tensor, actions: Tensor) -> tuple[Tensor, Tensor]:
        """``(contact, successor)`` bounds ``(B, C)`` of holding actions ``(B, C, 2)`` from states ``(B, 3)``
        (:class:`HoldCheck`), with the backend's margin and value."""
        arc = self.check.arc(s, actions)
        return self.check.contact(self.backend.margin, arc), self.check.successor(self.backend.value, arc)

    def __call__(self, state: Tensor, nominal: Tensor) -> FilterDecision:
        s0 = torch.as_tensor(state, dtype=torch.float32)
        a0 = torch.as_tensor(nominal, dtype=torch.float32)
        batch = s0.shape[:-1]
        s, a_nom = s0.reshape(-1, s0.shape[-1]), a0.reshape(-1, a0.shape[-1])
        lo, hi = self.dynamics.control_lo.float(), self.dynamics.control_hi.float()
        a_nom = torch.maximum(torch.minimum(a_nom, hi), lo)     # what the robot will execute (NaN stays NaN)
        if not self.backend.ready:
            return FilterDecision(self.fallback().expand_as(a0).clone(), torch.ones(batch, dtype=torch.bool),
                                  torch.full(batch, float("-inf")))
        value = self.backend.value(s)
        contact, successor = self.certify(s, a_nom[:, None, :])
        rejected = ~((contact[:, 0] > self.threshold) & (successor[:, 0] > self.level))
        action = a_nom.clone()          # an admissible nominal comes back exactly as given
        if rejected.any():
            action[rejected] = self._safe_action(s[rejected], a_nom[rejected])
        return FilterDecision(action.reshape(a0.shape), rejected.reshape(batch), value.reshape(batch))

    def _safe_action(self, s: Tensor, a_nom: Tensor) -> Tensor:
        """The replacement for rejected nominal actions (module docstring), ``(R, 2)``."""
        fallback = self.fallback().expand(len(s), -1)
        # a non-finite optimum (no gradient off the grid) certifies to -inf and is never chosen
        optimal = self.dynamics.optimal_control(s, self.backend.gradient(s))
        cand = torch.cat([self._lattice.expand(len(s), -1, -1), optimal[:, None], fallback[:, None]], 1)
        contact, successor = self.certify(s, cand)
        passes = contact > self.threshold
        score = torch.where(passes, successor, torch.tensor(float("-inf")))
        # no action passes (A) on the rim of F̂ (closer than the contact threshold, not in it): the best
        # worst-case successor value; where that is not finite, the best contact bound; else the fallback
        escape = torch.where(torch.isfinite(successor).any(-1, keepdim=True), successor, contact)
        score = torch.where(passes.any(-1, keepdim=True), score, escape)
        best = torch.where(torch.isfinite(score).any(-1), score.argmax(-1), cand.shape[1] - 1)
        if self.mode == "closest":
            span = (self.dynamics.control_hi - self.dynamics.control_lo).float().clamp(min=1e-6)
            dist = (((cand - a_nom[:, None]) / span) ** 2).sum(-1)
            ok = passes & (successor > self.level + self.reserve)
            nearest = torch.where(ok, dist, torch.full_like(dist, float("inf"))).argmin(-1)
            best = torch.where(ok.any(-1), nearest, best)
        action = cand[torch.arange(len(s)), best]
        # inside the failure set in force (a constraint that came too late): the fastest way out it knows
        stuck = (~passes.any(-1)).nonzero()[:, 0]
        if len(stuck):          # a NaN state or one off the grid keeps the fallback (fail closed)
            known = torch.isfinite(s[stuck]).all(-1) & torch.isfinite(self.backend.value(s[stuck]))
            stuck = stuck[known & (self.backend.margin(s[stuck]) <= 0)]
        if len(stuck):
            action[stuck] = self.exit.first_action(s[stuck], self.backend.margin, self.threshold, a_nom[stuck],
                                                   self.backend.value)[0]
        return action
