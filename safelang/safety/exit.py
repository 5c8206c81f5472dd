"""The best-effort exit: the fastest way out of the failure set the filter knows, when the robot is already in it.

A constraint that came too late (or a lift that was wrong) can leave the robot inside F̂, where no held action
passes the contact test and the value function gives no direction worth following (inside F̂, ``V ≈ g``
and a one-period greedy step picks the slowest turn). "As fast as possible" here means, for the sampled-data
filter: the first action of the held-action sequence (zero-order hold at the control period ``dt``,
disturbance-free) that soonest brings the margin ``g`` above the contact threshold (measured at the period
ends), from where the filter can certify held actions again — the margin in force,
which while an update is pending is already ``min(g_old, g_new)``, so the new constraint's own margin
counts before its value arrives. Re-planned every period, so the executed exit is never slower than the
first plan (up to the plan family).

The plans are the time-optimal shapes for leaving a region with a unicycle: a turn at full rate (left or
right, at the slowest, a middle or the fastest speed — slow turns tight, fast turns make ground) for ``k``
periods, then straight at the fastest speed (or reversing at ``v_min < 0``), ``k = 0 … ⌈π / (ω_max dt)⌉``.
Among plans that get out equally soon, the one furthest out at the horizon wins — unless starting with the
planner's own action gets out as soon: then that is kept (least restrictive among the fastest).
"""
from __future__ import annotations

import math

import torch
from torch import Tensor

from solvers.dynamics import Unicycle3D


class ExitPlanner:
    """Plans of held actions ``(P, H, 2)`` and the first action of the fastest exit from each state.

    Args:
        dynamics: the unicycle (its speed and turn-rate bounds).
        dt: the control period the actions are held for [s].
        horizon: how far ahead the plans reach [s].
    """

    def __init__(self, dynamics: Unicycle3D, dt: float, horizon: float = 6.0) -> None:
        self.dynamics, self.dt = dynamics, float(dt)
        lo, hi = dynamics.control_lo.float(), dynamics.control_hi.float()
        v_lo, v_hi, w = float(lo[0]), float(hi[0]), float(hi[1])
        steps = max(1, int(math.ceil(horizon / self.dt)))
        turn_speeds = sorted({v_lo, v_hi, (v_lo + v_hi) / 2, *([0.0] if v_lo < 0 < v_hi else [])})
        straight = [v_hi] + ([v_lo] if v_lo < 0 else [])
        turns = min(steps, int(math.ceil(math.pi / max(w * self.dt, 1e-9))) + 1) if w > 0 else 0
        plans = []
        for v_out in straight:
            plans.append([(v_out, 0.0)] * steps)
            for v_turn in turn_speeds:
                for rate in (-w, w) if w > 0 else ():
                    for k in range(1, turns + 1):
                        plans.append([(v_turn, rate)] * k + [(v_out, 0.0)] * (steps - k))
        self.plans = torch.tensor(plans, dtype=torch.float32)                 # (P, H, 2)
        self._t = torch.tensor([self.dt])

    def rollout(self, s: Tensor, first: Tensor | None = None) -> Tensor:
        """States ``(R, P, H + 1, 3)`` of every plan from states ``(R, 3)`` (exact held arcs); ``first``
        ``(R, 2)`` replaces every plan's first action."""
        R, (P, H, _) = len(s), self.plans.shape
        x = s[:, None, :].expand(R, P, 3)
        out = [x]
        plans = self.plans.to(s)[None].expand(R, P, H, 2)
        for h in range(H):
            a = first[:, None, :].expand(R, P, 2) if h == 0 and first is not None else plans[:, :, h]
            x = self.dynamics.hold(x, a, self._t.to(s))[..., 0, :]
            out.append(x)
        return torch.stack(out, 2)

    def _exit_steps(self, states: Tensor, margin, threshold: float, value) -> tuple[Tensor, Tensor]:
        """Per plan the first period end with ``margin > threshold`` (``H + 1``: never) and its score."""
        g = torch.nan_to_num(margin(states), nan=float("-inf"))               # (R, P, H + 1)
        out = g > threshold
        steps = g.shape[-1]
        first = torch.where(out.any(-1), out.float().argmax(-1), torch.full(out.shape[:-1], steps))
        # soonest out first; among equals the furthest out at the horizon (by ``value``, a finite tie-break)
        end = g[..., -1] if value is None else torch.nan_to_num(value(states[..., -1, :]), nan=-1e2, neginf=-1e2)
        return first, first.to(g.dtype) * 1e3 - end.clamp(-1e2, 1e2)

    def first_action(self, s: Tensor, margin, threshold: float, preferred: Tensor | None = None,
                     value=None) -> tuple[Tensor, Tensor]:
        """``(actions (R, 2), exit_s (R,))``: the first action of the plan that soonest brings ``margin``
        above ``threshold`` from each state ``(R, 3)``, and that plan's exit time [s] (``inf``: none gets out
        within the horizon — then the plan that ends highest in ``value``, default ``margin``). ``preferred``
        ``(R, 2)`` (the nominal action) is kept where starting with it gets out as soon: least restrictive
        among the fastest."""
        first, score = self._exit_steps(self.rollout(s), margin, threshold, value)
        best = score.argmin(-1)
        rows = torch.arange(len(s))
        exit_steps = first[rows, best]
        action = self.plans.to(s)[best, 0]
        if preferred is not None:
            own = self._exit_steps(self.rollout(s, preferred), margin, threshold, value)[0].amin(-1)
            keep = (own <= exit_steps) & (own < self.plans.shape[1] + 1)
            action = torch.where(keep[:, None], preferred, action)
            exit_steps = torch.where(keep, own, exit_steps)
        steps = self.plans.shape[1] + 1
        exit_s = torch.where(exit_steps < steps, exit_steps.to(s.dtype) * self.dt, torch.tensor(float("inf")))
        return action, exit_s
