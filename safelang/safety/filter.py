"""The least-restrictive safety filter of the paper, Eq. (5), with a smoother variant.

``switch`` (the paper): the nominal action while ``V(s) > level``, else the optimal safe action
``argmax_a min_d ∇V·f``. ``closest`` (ours): when ``V(s) ≤ level``, the admissible action closest to the
nominal one among those that do not decrease ``V`` against the worst disturbance
(``∇V·f(s, a, d*) ≥ 0``); if none does, the optimal safe action. Fail closed: before any value function
exists, or where ``V`` is NaN or the state is off the grid (``V = -inf``), the filter intervenes.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from solvers.dynamics import ControlAffineDynamics


@dataclass
class FilterDecision:
    action: Tensor          # (..., m) the action to apply
    active: Tensor          # (...) bool: the filter overrode the nominal action
    value: Tensor           # (...) V(s) (-inf off the grid or before any value exists)


class SafetyFilter:
    """Shields a nominal action with a value backend (anything with ``value``, ``gradient``, ``ready``).

    Args:
        backend: the value function source.
        dynamics: the reachability model (its control box and disturbance bound).
        level: the super-zero level ε where the filter takes over [m].
        mode: ``'switch'`` (paper) or ``'closest'`` (smoother; see the module docstring).
        candidates: per control dimension, how many values the ``closest`` mode searches.
    """

    def __init__(self, backend, dynamics: ControlAffineDynamics, level: float = 0.1, mode: str = "switch",
                 candidates: int = 11) -> None:
        if mode not in ("switch", "closest"):
            raise ValueError(f"filter mode must be 'switch' or 'closest', got {mode!r}")
        self.backend, self.dynamics, self.level, self.mode = backend, dynamics, float(level), mode
        lo, hi = dynamics.control_lo.float(), dynamics.control_hi.float()
        axes = [torch.linspace(float(l), float(h), candidates) for l, h in zip(lo, hi)]
        self._candidates = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))

    def fallback(self) -> Tensor:
        """The most conservative action when nothing is known: slowest speed, no turn."""
        lo, hi = self.dynamics.control_lo.float(), self.dynamics.control_hi.float()
        return torch.where((lo <= 0) & (hi >= 0), torch.zeros_like(lo), lo)

    def __call__(self, state: Tensor, nominal: Tensor) -> FilterDecision:
        s = torch.as_tensor(state, dtype=torch.float32)
        a_nom = torch.as_tensor(nominal, dtype=torch.float32)
        if not self.backend.ready:
            return FilterDecision(self.fallback().expand_as(a_nom).clone(), torch.ones(s.shape[:-1], dtype=torch.bool),
                                  torch.full(s.shape[:-1], float("-inf")))
        v = self.backend.value(s)
        unsafe = ~(v > self.level)                   # NaN and -inf count as unsafe
        if not unsafe.any():
            return FilterDecision(a_nom.clone(), unsafe, v)
        p = self.backend.gradient(s)
        safe = self.dynamics.optimal_control(s, p)
        if self.mode == "closest":
            safe = self._closest(s, p, a_nom, safe)
        bad = torch.isnan(p).any(-1, keepdim=True)
        safe = torch.where(bad, self.fallback().expand_as(safe), safe)
        action = torch.where(unsafe[..., None], safe, a_nom)
        return FilterDecision(action, unsafe, v)

    def _closest(self, s: Tensor, p: Tensor, a_nom: Tensor, optimal: Tensor) -> Tensor:
        cand = self._candidates                                               # (C, m)
        d = self.dynamics.optimal_disturbance(s, p)                           # worst case per state
        S = s[..., None, :].expand(*s.shape[:-1], len(cand), s.shape[-1])
        f = self.dynamics.dynamics(S, cand.expand(*s.shape[:-1], *cand.shape), d[..., None, :].expand(*S.shape[:-1], d.shape[-1]))
        ok = (p[..., None, :] * f).sum(-1) >= 0                               # (..., C)
        span = (self.dynamics.control_hi - self.dynamics.control_lo).float().clamp(min=1e-6)
        dist = (((cand - a_nom[..., None, :]) / span) ** 2).sum(-1)
        dist = torch.where(ok, dist, torch.full_like(dist, float("inf")))
        best = cand[dist.argmin(-1)]
        return torch.where(ok.any(-1, keepdim=True), best, optimal)
