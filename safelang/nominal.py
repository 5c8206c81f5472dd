"""Filter-only mode (``planner=external``): the nominal action comes from outside — a robot's own planner (Nav2's
controller on ``cmd_vel_nav``), a person's joystick or :mod:`safelang.ros.teleop` — and safelang is the safety
layer between it and the base, least-restrictive: where the value is above the filter's level the nominal passes
unchanged.

:class:`ExternalPlanner` stands where the MPPI stands in the loop (``command(state, context) -> (v, ω)``). It
reads the latest nominal from the environment (:meth:`safelang.env.Env.nominal`) and refuses what a base's
firmware refuses: a nominal older than ``max_age_s`` (or none yet, or a non-finite one) is the stop; one outside
the configured velocity box is clipped into it. Both are counted (:meth:`ExternalPlanner.report`, results.json
``external_nominal``).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch


class ExternalPlanner:
    """The nominal of ``source`` (a call giving the latest ``(v, ω)`` and its age [s], or ``None``).

    Args:
        source: the environment's :meth:`~safelang.env.Env.nominal`.
        v_bounds: ``(v_min, v_max)`` [m/s]; ``w_max`` [rad/s]: the velocity box nominals are clipped into.
        max_age_s: a nominal older than this [s] is a stop.
        topic: where the nominal comes from (for the report).
    """

    needs_goal = False

    def __init__(self, source: Callable[[], tuple[np.ndarray, float] | None], v_bounds: tuple[float, float],
                 w_max: float, max_age_s: float = 0.5, topic: str = "") -> None:
        if not max_age_s > 0:
            raise ValueError(f"planner.max_age_s={max_age_s!r}: must be > 0 [s]")
        self.source, self.topic, self.max_age_s = source, topic, float(max_age_s)
        self.v_bounds, self.w_max = (float(v_bounds[0]), float(v_bounds[1])), float(w_max)
        self.stop = torch.tensor([float(np.clip(0.0, *self.v_bounds)), 0.0])
        self.steps = self.stale = self.clipped = self.non_finite = 0
        self.max_clip = 0.0                       # the largest |nominal − clipped| [m/s or rad/s]
        self.oldest_used_s = 0.0                  # the age of the oldest nominal passed on [s]

    def command(self, state: torch.Tensor, context=None) -> torch.Tensor:
        """The nominal action ``(2,)`` for this step: the latest one from outside, clipped, or the stop."""
        self.steps += 1
        got = self.source()
        if got is None or got[1] > self.max_age_s:
            self.stale += 1
            return self.stop.clone()
        action, age = got
        if not all(math.isfinite(float(a)) for a in action):
            self.non_finite += 1
            return self.stop.clone()
        v = float(np.clip(action[0], *self.v_bounds))
        w = float(np.clip(action[1], -self.w_max, self.w_max))
        off = max(abs(v - float(action[0])), abs(w - float(action[1])))
        if off > 0:
            self.clipped += 1
            self.max_clip = max(self.max_clip, off)
        self.oldest_used_s = max(self.oldest_used_s, float(age))
        return torch.tensor([v, w])

    def report(self) -> dict:
        """What results.json says of the nominals (``external_nominal``)."""
        return {"topic": self.topic, "max_age_s": self.max_age_s, "steps": self.steps, "stale_steps": self.stale,
                "clipped_steps": self.clipped, "non_finite_steps": self.non_finite, "max_clip": self.max_clip,
                "oldest_used_s": self.oldest_used_s}


def filter_changes(rows: list[dict]) -> dict | None:
    """How often and how much the filter changed the nominal: the steps where the executed ``(v, ω)`` differs
    from ``(v_nom, ω_nom)``, their share and the mean / largest change of each [m/s, rad/s] (``None`` without
    rows)."""
    if not rows:
        return None
    nominal = np.array([[r["v_nom"], r["w_nom"]] for r in rows], dtype=float)
    executed = np.array([[r["v"], r["w"]] for r in rows], dtype=float)
    delta = np.abs(executed - nominal)
    changed = delta.max(1) > 1e-9
    return {"steps": len(rows), "changed_steps": int(changed.sum()), "changed_frac": float(changed.mean()),
            "mean_change": {"v": float(delta[changed, 0].mean()) if changed.any() else 0.0,
                            "w": float(delta[changed, 1].mean()) if changed.any() else 0.0},
            "max_change": {"v": float(delta[:, 0].max()), "w": float(delta[:, 1].max())}}
