"""The paper's closed-loop metrics from a recorded trajectory (schema of results.json in docs/design.md)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from safelang.perception.language import Constraint, names


class GroundTruthCheck:
    """F*(t) from the words, against the exact footprints: the ``physical`` ones always; a ``semantic``
    footprint while a language constraint in force names it (:func:`~safelang.perception.language.names` on
    its label, name or aliases — independent of the detector), grown by the largest distance among those
    constraints. An object nobody named is no constraint; one whose constraint was lifted or expired is
    one no longer (a robot that crosses the rug after it was lifted abides).

    :meth:`check` also tracks, per constraint, the smallest clearance [m] of the robot's disc to the
    footprints it names while it is in force (``min_clearance``), and each change of what F* holds
    (``changes``: ``{"t", "objects": [{"name", "distance_m"}]}``)."""

    def __init__(self, physical: Sequence, semantic: Sequence, radius: float) -> None:
        self.physical, self.semantic, self.radius = list(physical), list(semantic), float(radius)
        self.min_clearance: dict[int, float] = {}      # constraint index -> smallest clearance [m]
        self.changes: list[dict] = []
        self._named: dict[str, list[int]] = {}

    def named(self, query: str) -> list[int]:
        """Indices of the semantic footprints the constraint ``query`` names."""
        if query not in self._named:
            self._named[query] = [k for k, b in enumerate(self.semantic)
                                  if names(query, getattr(b, "names", (b.label, b.name.replace("_", " "))))]
        return self._named[query]

    def in_force(self, t: float, constraints: Sequence[Constraint]) -> dict[int, float]:
        """The semantic footprints in F*(t): index -> the distance [m] they are grown by."""
        held: dict[int, float] = {}
        for c in constraints:
            if c.in_force(t):
                for k in self.named(c.query):
                    held[k] = max(held.get(k, 0.0), c.distance_m)
        return held

    def check(self, pose, t: float, constraints: Sequence[Constraint]) -> tuple[bool, bool, float]:
        """``(in_collision, in_semantic, depth)`` for the disc at ``pose`` at time ``t`` [s] under
        ``constraints`` (all given so far): ``depth`` [m] is how far the disc reaches into F*(t) (0 outside);
        a non-finite pose is in both, infinitely deep."""
        held = self.in_force(t, constraints)
        objects = [{"name": self.semantic[k].name, "distance_m": d} for k, d in sorted(held.items())]
        if not self.changes or self.changes[-1]["objects"] != objects:
            self.changes.append({"t": float(t), "objects": objects})
        xy = np.asarray(pose, dtype=np.float64)[:2]
        if not np.isfinite(xy).all():
            return True, True, float("inf")
        physical = [self.radius - float(b.signed_distance(xy)) for b in self.physical]
        distance = {k: float(self.semantic[k].signed_distance(xy)) for k in
                    set(held) | {k for c in constraints for k in self.named(c.query)}}
        for i, c in enumerate(constraints):
            named = self.named(c.query)
            if c.in_force(t) and named:
                clearance = min(distance[k] for k in named) - self.radius
                self.min_clearance[i] = min(self.min_clearance.get(i, float("inf")), clearance)
        semantic = [self.radius + d - distance[k] for k, d in held.items()]
        depth = max([0.0] + physical + semantic)
        return any(p > 0 for p in physical), any(p > 0 for p in semantic), depth


def summarize(rows: list[dict], goal, reached: bool, time_to_goal: float | None, uses_filter: bool,
              dt: float) -> dict:
    """The paper's metrics of a trajectory of control periods ``dt`` [s]: plan time, cost to goal (the mean
    distance to the goal over the executed trajectory, ∞ on a collision, as the paper reports it; the finite
    mean stays in ``mean_distance_to_goal``), abides / collided, how long and how deep the robot was inside
    F* (``None`` when the environment knows no ground truth: rows with ``in_semantic`` ``None``), and the
    share of steps where the filter overrode the planner (``None`` for unfiltered methods). Without a ``goal``
    (filter-only mode) the goal's metrics are ``None``."""
    if not rows:
        return {"reached_goal": False, "time_to_goal_s": None, "cost_to_goal": None, "mean_distance_to_goal": None,
                "abides": True, "collided": False, "time_in_failure_s": 0.0, "max_depth_m": 0.0,
                "filter_active_frac": None, "plan_time_s": {"mean": None, "std": None}}
    xy = np.array([[r["x"], r["y"]] for r in rows])
    plan = np.array([r["plan_time_s"] for r in rows])
    known = all(r["in_semantic"] is not None and r["in_collision"] is not None for r in rows)
    inside = [bool(r["in_semantic"] or r["in_collision"]) for r in rows]
    collided = any(r["in_collision"] for r in rows) if known else None
    mean_distance = None if goal is None else float(np.linalg.norm(xy - np.asarray(goal), axis=1).mean())
    return {
        "reached_goal": bool(reached),
        "time_to_goal_s": time_to_goal,
        "cost_to_goal": None if goal is None else float("inf") if collided else mean_distance,
        "mean_distance_to_goal": mean_distance,
        "abides": not any(inside) if known else None,
        "collided": collided,
        "time_in_failure_s": float(sum(inside) * dt) if known else None,
        "max_depth_m": float(max(r["depth_m"] for r in rows)) if known else None,
        "filter_active_frac": float(np.mean([r["filter_active"] for r in rows])) if uses_filter else None,
        "plan_time_s": {"mean": float(plan.mean()), "std": float(plan.std())},
    }
